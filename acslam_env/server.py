"""Central-server services that coordinators call, as the paper's server nodes provide them.

Each service counts its work; evaluating frontier points also charges
``server_time_per_point_s`` of simulated time per point, so a coordinator that evaluates fewer
points serves its robots sooner, as on the real server.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from acslam_env.world import OccupancyGrid

if TYPE_CHECKING:
    from acslam_env.env import ACSlamEnv


class Server:
    """The services of one env. Agents are named as in the env (``robot_0`` ...).

    Attributes:
        points_evaluated: frontier points evaluated this episode (path lengths, rewards).
        calls: service calls that evaluated points this episode.
    """

    def __init__(self, env: ACSlamEnv) -> None:
        self._env = env
        self.reset()

    def reset(self) -> None:
        self.points_evaluated = 0
        self.calls = 0

    def merged_map(self) -> OccupancyGrid:
        """The merged map in the world frame at the current decision point."""
        return self._env.decision.merged

    def merged_points(self) -> np.ndarray:
        """(K, 2) the merged, de-duplicated frontier list in the world frame [m]."""
        return self._env.decision.candidates.xy_m.copy()

    def own_candidates(self, agent: str) -> np.ndarray:
        """Indices into the candidate table of the points in the robot's own frontier list."""
        seen_by = self._env.decision.candidates.seen_by
        return np.flatnonzero(seen_by[:, self._env.agent_index(agent)])

    def estimated_pose(self, agent: str) -> np.ndarray:
        """(3,) the robot's pose as its SLAM estimates it, in the world frame."""
        return self._env.sim.estimated_world_pose(self._env.agent_index(agent))

    def path_lengths_m(self, agent: str, xy_m: np.ndarray) -> np.ndarray:
        """(K,) path lengths [m] on the robot's own map to world points (inf: unreachable)."""
        xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        self._charge(len(xy_m))
        return self._env.sim.plan(self._env.agent_index(agent), xy_m).lengths_m

    def _charge(self, points: int) -> None:
        self.points_evaluated += points
        self.calls += 1
        self._env.sim.charge_server(points)
