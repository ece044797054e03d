"""Each robot's SLAM front end: keyframes, odometry edges with their covariance, loop closures
from a simulated scan matcher, and the pose graph behind them.

Three modes share it, so that every robot always has a pose graph (the D-optimality reward of
Placed & Castellanos is computed on it) and a keyframe trajectory (for the ATE):

- ``pose_graph``: dead reckoning between keyframes; loop closures as Placed's system finds them
  (an older keyframe more than ``loop_closure_min_node_gap`` nodes back, within
  ``loop_closure_radius_m`` of the new one, whose sensor footprint overlaps it); the measured
  relative pose is the true one plus Gaussian noise (the scan matcher); the graph is optimised
  when a closure is added, and the keyframe scans that moved are moved in the robot's map
  (``Simulation._correct_map``).
- ``odometry``: the same graph without loop closures: pure dead reckoning, drift unbounded.
- ``perfect``: the estimate is the true pose; closures are still added (the graph's structure
  is what the reward measures), but never move the poses.

The edge between consecutive keyframes (``keyframe_edges``) is, in every mode:

- ``odometry``: dead reckoning, the odometry accumulated since the last keyframe with its
  propagated covariance (below).
- ``scan_match``: Open Karto's sequential scan matcher (``acslam_env.slam.scan_matching``): the
  true relative pose of the two keyframes plus noise drawn from the env's generator, of
  covariance (Ω_odo + H_scan)⁻¹ plus the search grid's rounding, H_scan the point-to-line ICP
  information of the new scan's true geometry; the edge's information is that covariance's
  inverse, and the new keyframe's estimate is the previous keyframe's estimate composed with
  the measurement (in ``perfect`` mode the estimate stays the true pose, and the edge carries
  the same measurement and information, which is what the reward reads). Under
  ``slam="odometry"`` this is Karto's matcher without loop closures: the drift is the
  matcher's. Between keyframes the estimate is still dead reckoning from the last keyframe.

Odometry edge covariance: each tick's odometry covariance follows from the noise model of
``acslam_env.robot`` (variances of δrot1, δtrans, δrot2 mapped to x, y, yaw by the Jacobian of
u = (δtrans cos δrot1, δtrans sin δrot1, δrot1 + δrot2)), and is propagated along the
composition of the ticks since the last keyframe: Σ ← J_a Σ J_aᵀ + J_u Σ_u J_uᵀ.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from acslam_env.geometry import compose, relative, wrap_angle
from acslam_env.sensors.lidar import LidarSpec
from acslam_env.slam.pose_graph import PoseGraph
from acslam_env.slam.scan_matching import draw_scan_match, scan_information, scan_match_covariance

if TYPE_CHECKING:
    from acslam_env.config import EnvConfig
    from acslam_env.sensors import Lidar

# Floor on an edge's covariance, so a robot standing still does not add an infinitely certain
# edge: (1 mm)² in x and y, (0.5 mrad)² in yaw.
COVARIANCE_FLOOR = np.diag([1e-6, 1e-6, 2.5e-7])
# Stop optimising when a step lowers χ² by less than this share, or moves no pose by more than
# this [m or rad]: 0.1 mm is far below a map cell, and it saves half the iterations of 1e-6.
OPTIMIZE_TOLERANCE = 1e-4


@dataclass(frozen=True)
class SlamSpec:
    """Parameters of the SLAM front end (see EnvConfig for their meaning, units and defaults)."""

    mode: str
    keyframe_edges: str
    keyframe_distance_m: float
    keyframe_rotation_rad: float
    loop_closure_radius_m: float
    loop_closure_min_node_gap: int
    loop_closure_probability: float
    loop_closure_separation: int
    scan_match_std_xy_m: float
    scan_match_std_yaw_rad: float
    pose_graph_solver: str
    odometry_alphas: tuple[float, float, float, float]
    lidar_beams: int
    lidar_fov_rad: float
    lidar_noise_std_m: float

    @classmethod
    def from_config(cls, config: EnvConfig, **overrides) -> SlamSpec:
        """The spec of ``config``'s settings; ``overrides`` replace some (tests, benchmarks)."""
        values = {
            name: getattr(config, "slam" if name == "mode" else name)
            for name in cls.__dataclass_fields__
        }
        values["odometry_alphas"] = tuple(values["odometry_alphas"])
        return cls(**{**values, **overrides})


class ScanOverlap:
    """Whether two true poses of one robot (its frame) see a common area: the simulated scan
    matcher converges when they are within ``max_m`` of each other (half the lidar range) with
    a clear line of sight between them.

    A small object rather than a closure over the simulation: it pickles with the env, and
    holds no reference back to the simulation (a cycle would keep finished episodes alive).
    """

    def __init__(self, world_from_local: np.ndarray, max_m: float, lidar: Lidar) -> None:
        self.world_from_local, self.max_m, self.lidar = world_from_local, max_m, lidar

    def __call__(self, a: np.ndarray, b: np.ndarray) -> bool:
        pa, pb = compose(self.world_from_local, a), compose(self.world_from_local, b)
        if np.hypot(pb[0] - pa[0], pb[1] - pa[1]) > self.max_m:
            return False
        return self.lidar.line_of_sight(pa[:2], pb[:2])


@njit(cache=True)
def _odometry_covariance(odometry, alphas):  # pragma: no cover - compiled
    dx, dy, dth = odometry[0], odometry[1], odometry[2]
    trans = np.hypot(dx, dy)
    rot1 = np.arctan2(dy, dx) if trans > 1e-6 else 0.0
    rot2 = (dth - rot1 + np.pi) % (2.0 * np.pi) - np.pi
    a1, a2, a3, a4 = alphas[0], alphas[1], alphas[2], alphas[3]
    var = np.zeros((3, 3))
    var[0, 0] = a1 * rot1**2 + a2 * trans**2
    var[1, 1] = a3 * trans**2 + a4 * (rot1**2 + rot2**2)
    var[2, 2] = a1 * rot2**2 + a2 * trans**2
    c, s = np.cos(rot1), np.sin(rot1)
    # d(x, y, yaw) / d(rot1, trans, rot2)
    jac = np.array([[-trans * s, c, 0.0], [trans * c, s, 0.0], [1.0, 0.0, 1.0]])
    return jac @ var @ jac.T


@njit(cache=True)
def _accumulate(since, since_cov, odometry, alphas):  # pragma: no cover - compiled
    """since ⊕ odometry and its covariance J_a Σ J_aᵀ + J_u C J_uᵀ (first-order propagation)."""
    c, s = np.cos(since[2]), np.sin(since[2])
    j_a = np.array(
        [
            [1.0, 0.0, -s * odometry[0] - c * odometry[1]],
            [0.0, 1.0, c * odometry[0] - s * odometry[1]],
            [0.0, 0.0, 1.0],
        ]
    )
    j_u = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    cov = j_a @ since_cov @ j_a.T + j_u @ _odometry_covariance(odometry, alphas) @ j_u.T
    out = np.empty(3)
    out[0] = since[0] + c * odometry[0] - s * odometry[1]
    out[1] = since[1] + s * odometry[0] + c * odometry[1]
    out[2] = (since[2] + odometry[2] + np.pi) % (2.0 * np.pi) - np.pi
    return out, cov


def odometry_covariance(
    odometry: np.ndarray, alphas: tuple[float, float, float, float]
) -> np.ndarray:
    """3x3 covariance of one odometry reading (x, y, yaw) under the odometry noise model."""
    return _odometry_covariance(
        np.asarray(odometry, dtype=np.float64), np.asarray(alphas, dtype=np.float64)
    )


class GraphSLAM:
    """One robot's SLAM in its own frame (its start pose is the origin).

    Attributes:
        graph: the pose graph of keyframes (node 0 = the start).
        pose: the current estimated pose (3,) in the robot's frame.
        keyframe_true_poses: (N, 3) true poses of the keyframes in the robot's frame.
        keyframe_scans: per keyframe, (ranges_m, hits) as taken there.
        keyframe_pose: the estimated pose of the last keyframe as it was added, before any
            optimisation (where its scan goes into the map).
        optimizations: how many times the graph was optimised.
        last_correction_m: the largest keyframe displacement of the last optimisation [m].
    """

    def __init__(self, spec: SlamSpec, start_pose_world: np.ndarray) -> None:
        self.spec = spec
        self._start = np.asarray(start_pose_world, dtype=np.float64)
        self._alphas = np.asarray(spec.odometry_alphas, dtype=np.float64)
        self.graph = PoseGraph()
        self.graph.add_node(np.zeros(3))
        self.pose = np.zeros(3)
        self._true_pose = np.zeros(3)
        self._since = np.zeros(3)  # odometry since the last keyframe
        self._since_cov = np.zeros((3, 3))
        self._true_kf: list[np.ndarray] = [np.zeros(3)]
        self.keyframe_scans: list[tuple[np.ndarray, np.ndarray]] = []
        self.keyframe_pose = np.zeros(3)
        # Beam angles [rad] of the scans, for the scan matcher's geometry.
        self._beam_angles = LidarSpec(spec.lidar_beams, spec.lidar_fov_rad).beam_angles_rad()
        self._last_closure_node = -np.inf
        self._keyframe_requested = False
        self.optimizations = 0
        self.last_correction_m = 0.0  # largest keyframe shift of the last optimisation

    @property
    def keyframe_true_poses(self) -> np.ndarray:
        return np.asarray(self._true_kf)

    def update(self, odometry: np.ndarray, true_pose_world: np.ndarray) -> np.ndarray:
        """Fold one tick's odometry in; returns the new estimated pose."""
        self._true_pose = relative(self._start, true_pose_world)
        self._since, self._since_cov = _accumulate(
            self._since, self._since_cov, np.asarray(odometry, dtype=np.float64), self._alphas
        )
        if self.spec.mode == "perfect":
            self.pose = self._true_pose
        else:
            self.pose = compose(self.graph.poses[-1], self._since)
        return self.pose

    @property
    def keyframe_due(self) -> bool:
        """Whether the next scan is a keyframe: the robot moved enough since the last one, or
        has none yet, or one was requested."""
        spec = self.spec
        return (
            not self.keyframe_scans
            or self._keyframe_requested
            or np.hypot(self._since[0], self._since[1]) >= spec.keyframe_distance_m
            or abs(self._since[2]) >= spec.keyframe_rotation_rad
        )

    def request_keyframe(self) -> None:
        """Make the next scan a keyframe whatever the motion (a robot that stops at its goal
        maps what it sees there, or the frontier it came for would stay in its map)."""
        self._keyframe_requested = True

    def add_scan(
        self,
        ranges_m: np.ndarray,
        hits: np.ndarray,
        rng: np.random.Generator,
        footprints_overlap: Callable[[np.ndarray, np.ndarray], bool],
        true_ranges_m: np.ndarray | None = None,
    ) -> bool:
        """Offer the scan just taken; keeps it when the robot moved enough for a keyframe.

        Args:
            ranges_m, hits: (B,) the scan's ranges [m] and hit flags, beams as ``LidarSpec``'s.
            footprints_overlap: whether two true poses (robot frame) see a common area (the
                simulated scan matcher converges only then).
            true_ranges_m: (B,) the scan's noise-free ranges [m], its true geometry, from which
                ``keyframe_edges="scan_match"`` takes the walls' normals; None: ``ranges_m``.

        Returns:
            True when the graph was optimised, so the keyframe scans must move in the map.
        """
        if not self.keyframe_due:
            return False
        self._keyframe_requested = False
        first = not self.keyframe_scans
        scan = (np.asarray(ranges_m, dtype=np.float32).copy(), np.asarray(hits).copy())
        if first:  # node 0, the start, gets the first scan
            self.keyframe_scans.append(scan)
            self.keyframe_pose = self.pose.copy()
            return False
        prev = self.graph.num_nodes - 1
        if self.spec.keyframe_edges == "scan_match":
            z, info = self._scan_match(
                ranges_m if true_ranges_m is None else true_ranges_m, hits, rng
            )
            if self.spec.mode != "perfect":
                self.pose = compose(self.graph.poses[prev], z)
        else:
            z, info = self._since.copy(), np.linalg.inv(self._since_cov + COVARIANCE_FLOOR)
        node = self.graph.add_node(self.pose)
        self.graph.add_edge(prev, node, z, info, "odometry")  # the sequential edge
        self.keyframe_pose = self.pose.copy()
        self._true_kf.append(self._true_pose.copy())
        self.keyframe_scans.append(scan)
        self._since = np.zeros(3)
        self._since_cov = np.zeros((3, 3))
        if self.spec.mode == "odometry":
            return False
        return self._close_loop(node, rng, footprints_overlap)

    def _scan_match(
        self, ranges_m: np.ndarray, hits: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """The sequential scan match of the new keyframe against the last: (z, Ω)."""
        true_z = relative(self._true_kf[-1], self._true_pose)
        scan_info = scan_information(self._beam_angles, ranges_m, hits, self.spec.lidar_noise_std_m)
        cov = scan_match_covariance(scan_info, self._since_cov + COVARIANCE_FLOOR, true_z[2])
        return draw_scan_match(true_z, cov, rng), np.linalg.inv(cov)

    def _close_loop(
        self,
        node: int,
        rng: np.random.Generator,
        footprints_overlap: Callable[[np.ndarray, np.ndarray], bool],
    ) -> bool:
        spec = self.spec
        if node - self._last_closure_node < spec.loop_closure_separation:
            return False
        older = node - spec.loop_closure_min_node_gap
        if older <= 0:
            return False
        poses = self.graph.poses
        d = np.hypot(*(poses[:older, :2] - poses[node, :2]).T)
        true_kf = self._true_kf
        for k in np.argsort(d, kind="stable"):
            if d[k] > spec.loop_closure_radius_m:
                return False
            if not footprints_overlap(true_kf[k], true_kf[node]):
                continue
            if rng.random() >= spec.loop_closure_probability:
                return False
            break
        else:
            return False
        sigma = np.array(
            [spec.scan_match_std_xy_m, spec.scan_match_std_xy_m, spec.scan_match_std_yaw_rad]
        )
        z = relative(true_kf[k], true_kf[node]) + rng.normal(0.0, sigma)
        z[2] = wrap_angle(z[2])
        self.graph.add_edge(int(k), node, z, np.diag(1.0 / sigma**2), "loop")
        self._last_closure_node = node
        if spec.mode == "perfect":
            return False
        before = self.graph.poses[:, :2].copy()
        self.graph.optimize(tolerance=OPTIMIZE_TOLERANCE, solver=self.spec.pose_graph_solver)
        self.optimizations += 1
        self.last_correction_m = float(np.hypot(*(self.graph.poses[:, :2] - before).T).max())
        self.pose = self.graph.poses[-1].copy()  # no odometry since this keyframe yet
        return True

    def trajectory_error_m(self) -> np.ndarray:
        """(N,) position error [m] of every keyframe, estimate against truth."""
        est = self.graph.poses[: len(self._true_kf)]
        return np.hypot(*(est[:, :2] - self.keyframe_true_poses[:, :2]).T)
