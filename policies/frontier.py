"""``frontier``: greedy nearest-frontier exploration, each robot on its own map.

B. Yamauchi, "A Frontier-Based Approach for Autonomous Exploration", CIRA 1997; as the ROS
``frontier_exploration`` package runs it on each robot, the "Frontier" baseline of Ahmed et al.
(MFI 2024): no SLAM uncertainty, no sharing of frontiers, no coordination.

Each idle robot takes, among the frontiers of *its own* map (``server.own_candidates``) that it
can reach (the action mask), the one with the shortest path on its own map (observation column
``CandidateColumn.PATH_M``). Ties go to the lower candidate index. A robot whose own map has no
reachable frontier WAITs.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from acslam_env.frontiers.columns import CandidateColumn
from policies.base import IndependentCoordinator

__all__ = ["FrontierCoordinator"]


class FrontierCoordinator(IndependentCoordinator):
    """Nearest own frontier by path length (Yamauchi 1997). No parameters."""

    name = "frontier"

    def _pick(self, agent: str, obs: Mapping[str, np.ndarray], allowed: np.ndarray) -> int | None:
        own = np.intersect1d(self.env.server.own_candidates(agent), allowed)
        if len(own) == 0:
            return None
        lengths = np.asarray(obs["candidates"])[own, CandidateColumn.PATH_M]
        return int(own[int(np.argmin(lengths))])
