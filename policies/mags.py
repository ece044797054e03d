"""``mags``: Placed & Castellanos' D-optimality exploration run on each robot (MAGS).

J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying Graph
Structure", IROS 2021, run independently on every robot: the "MAGS" baseline of Ahmed et al.
(MFI 2024). Each idle robot scores the frontiers of *its own* map (``server.own_candidates``,
reachable ones only) with its reward matrix R = [reward, x, y] (``server.reward_matrix``, the
D-optimality of its pose graph with the path to each point hallucinated) and takes the best. No
frontier management, no spread: two robots may pick the same point. Ties go to the lower
candidate index; a robot without a finite reward WAITs.

``candidates="merged"``: MAGS as the paper's public code ran it (``MAGS`` branch;
``reference/ahmed2024-real-system.md``, Baselines): each robot scores the *merged* list of all
robots (every candidate it can reach), no management (points before = points after), served
one at a time through the same server, paying the same cost per request and per point. The
reference does not say that MAGS's merge-points requests timed out (the logged timeouts are the
managed method's), and a merge without management is the cheaper one, so this mode does not go
through ``server.apply_merge_timeout`` and never times out.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from acslam_env.reward import REWARD_VARIANTS
from policies.base import IndependentCoordinator, check_choice

__all__ = ["MAGSCoordinator", "best_finite"]


def best_finite(rewards: np.ndarray) -> int | None:
    """Index of the largest finite reward (the first of ties), or None when none is finite."""
    rewards = np.asarray(rewards, dtype=np.float64)
    finite = np.isfinite(rewards)
    if not finite.any():
        return None
    return int(np.argmax(np.where(finite, rewards, -np.inf)))


class MAGSCoordinator(IndependentCoordinator):
    """Best D-optimality reward among each robot's own frontiers (Placed & Castellanos 2021).

    Args:
        reward_variant: the ``variant`` passed to ``server.reward_matrix`` ("placed": Placed's
            reward).
        candidates: which points a robot scores: "own" (its own frontier list) or "merged"
            (the merged list of all robots, as the paper's runs; see the module docstring).
    """

    name = "mags"
    CANDIDATES = ("own", "merged")

    def __init__(self, reward_variant: str = "placed", candidates: str = "own") -> None:
        super().__init__()
        check_choice(self.name, "reward_variant", reward_variant, REWARD_VARIANTS)
        check_choice(self.name, "candidates", candidates, self.CANDIDATES)
        self.reward_variant = reward_variant
        self.candidates = candidates

    def _pick(self, agent: str, obs: Mapping[str, np.ndarray], allowed: np.ndarray) -> int | None:
        own = (
            allowed
            if self.candidates == "merged"
            else np.intersect1d(self.env.server.own_candidates(agent), allowed)
        )
        if len(own) == 0:
            return None
        R = self.env.server.reward_matrix(
            agent, self.candidates_xy_m()[own], variant=self.reward_variant
        )
        best = best_finite(np.asarray(R)[:, 0])
        return None if best is None else int(own[best])
