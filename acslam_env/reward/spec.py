"""The reward's settings: one frozen ``RewardSpec``, and the public code's constants it defaults to.

References:
    J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying
    Graph Structure", IROS 2021, and its public code (``aslam_rosbot/scripts/controller_graphD.py``:
    ``ODOM_COV_``, ``PLAN_POINT_TH_``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from acslam_env.errors import ConfigError

__all__ = [
    "DEFAULT_SPEC",
    "INFO_RADIUS_M",
    "ODOM_COV",
    "PATH_POINTS_PER_NODE",
    "REWARD_VARIANTS",
    "RewardSpec",
]

REWARD_VARIANTS = ("placed", "entropy")
# The public code's odometry covariance of a hallucinated edge (x [m²], y [m²], yaw [rad²]).
ODOM_COV = np.array([[0.04, 0.001, 0.0], [0.001, 0.04, 0.0], [0.0, 0.0, 0.008]])
ODOM_COV.setflags(write=False)
PATH_POINTS_PER_NODE = 100  # one hallucinated node per this many path points (PLAN_POINT_TH_)
INFO_RADIUS_M = 1.5  # radius of the unknown fraction around a hallucinated node [m]


@dataclass(frozen=True, eq=False)
class RewardSpec:
    """How the reward of a goal is computed (``reward_matrix`` and the functions under it).

    Attributes:
        variant: ``"placed"`` (the D-optimality of the hallucinated graph) or ``"entropy"``
            (the multi-robot code's sum with a ray-entropy and a distance term).
        info_radius_m: radius of the unknown (and occupied) fraction around a hallucinated
            node [m].
        node_spacing_m: one intermediate hallucinated node per this much path [m]; None: one
            per ``path_points_per_node`` path points (``path_node_indices``).
        path_points_per_node: >= 1, path points per intermediate node when ``node_spacing_m``
            is None.
        loop_closures: hallucinate Placed's loop closures too (``hallucinated_loop_closures``).
        odom_cov: (3, 3) covariance of a hallucinated chain edge; its information is
            (1 + u) · odom_cov⁻¹ / 2.

    Raises:
        ConfigError: an unknown variant, a radius that is not positive, or a covariance that is
            not 3 x 3.
    """

    variant: str = "placed"
    info_radius_m: float = INFO_RADIUS_M
    node_spacing_m: float | None = None
    path_points_per_node: int = PATH_POINTS_PER_NODE
    loop_closures: bool = False
    odom_cov: np.ndarray = field(default_factory=lambda: ODOM_COV)

    def __post_init__(self) -> None:
        if self.variant not in REWARD_VARIANTS:
            raise ConfigError(
                f"reward variant {self.variant!r} is unknown; valid: {', '.join(REWARD_VARIANTS)}"
            )
        if not self.info_radius_m > 0:
            raise ConfigError(f"info_radius_m must be > 0, got {self.info_radius_m}")
        shape = np.shape(self.odom_cov)
        if shape != (3, 3):
            raise ConfigError(f"odom_cov must have shape (3, 3), got {shape}")

    def chain_information(self) -> np.ndarray:
        """(3, 3) odom_cov⁻¹ / 2, the information of a hallucinated edge before its 1 + u
        scaling (the public code's ``ODOM_FIM_``)."""
        return np.linalg.inv(np.asarray(self.odom_cov, dtype=np.float64)) / 2.0


DEFAULT_SPEC = RewardSpec()  # the public code's: the "placed" variant, its constants
