"""``nearest``: every idle robot to the nearest candidate of the merged table, no coordination.

The plainest driver of an episode (the demo's, the SLAM figures', the env tests'): each idle
robot takes, among every candidate its action mask allows, the one with the shortest path on
its own map (observation column ``CandidateColumn.PATH_M``). Ties go to the lower candidate
index; a robot with no allowed candidate WAITs. It calls no server service (no points
evaluated, no server time charged) and does not spread the robots: two may get the same goal.
In async mode the server serves the first ``server_capacity`` in priority order, as for every
coordinator.

How it differs from ``frontier`` (Yamauchi 1997, the paper's Frontier baseline): ``frontier``
chooses among the frontiers of the robot's *own* map (``server.own_candidates``), as each robot
runs it alone; ``nearest`` chooses among the whole candidate table, every robot's frontiers
merged, so a robot may head for a frontier only another robot's map has.

``nearest_candidate(obs)`` is the rule on one observation, for loops that step an env by hand.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from acslam_env.frontiers.columns import CandidateColumn
from policies.base import IndependentCoordinator, wait_action

__all__ = ["NearestCoordinator", "nearest_candidate"]


def nearest_candidate(obs: Mapping[str, np.ndarray]) -> int:
    """The allowed candidate of ``obs`` with the shortest path, else WAIT (the last action)."""
    allowed = np.asarray(obs["action_mask"])[:-1].astype(bool)
    if not allowed.any():
        return wait_action(obs)
    lengths = np.where(allowed, np.asarray(obs["candidates"])[:, CandidateColumn.PATH_M], np.inf)
    return int(np.argmin(lengths))


class NearestCoordinator(IndependentCoordinator):
    """Nearest allowed candidate of the merged table by path length. No parameters."""

    name = "nearest"

    def _pick(self, agent: str, obs: Mapping[str, np.ndarray], allowed: np.ndarray) -> int | None:
        return nearest_candidate(obs)
