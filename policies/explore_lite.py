"""``explore_lite``: m-explore's explore_lite on each robot, the paper's Frontier baseline as run.

The ``explore_lite`` package of m-explore (J. Hörner, ROS), which the public code of Ahmed et
al. (MFI 2024) runs on each robot as its "Frontier" baseline
(``reference/ahmed2024-real-system.md``, Baselines). Each robot alone, on *its own* map
(``server.own_candidates``), calling no server service (so it pays no server time), takes the
frontier of least cost

    cost = potential_scale · d - gain_scale · size,

d the straight-line distance [m] from its estimated position to the frontier point (explore_lite
uses the distance to the frontier's nearest cell, not a path), size the frontier's extent [m];
frontiers smaller than ``min_frontier_size_m`` are left out, and so are goals on its blacklist:
a goal that ended without being reached (no progress for the env's ``stuck_timeout_s``, the
move_base abort explore_lite's ``progress_timeout`` of 30 s stands for, or the goal timeout)
is blacklisted, with explore_lite's tolerance of 5 costmap cells. Ties go to the lower candidate
index; a robot with no frontier left WAITs (explore_lite stops).

explore_lite re-plans every 1 / ``planner_frequency`` = 3 s (0.33 Hz) and may send a travelling
robot to a new frontier. The coordinator declares ``env_settings = {"retarget_period_s": 3.0}``
(the sweep applies it unless a job sets the setting itself), so the env adds a retarget point
every 3 s at which busy robots are askable too; there every robot chooses as above, and a busy
robot whose choice is its current goal (the same frontier: within explore_lite's tolerance of 5
costmap cells of the goal it last sent, per axis) WAITs and goes on, timers running; another
choice replaces its goal (the env's ``goal_retargeted``; the goal's timers restart, as
explore_lite's progress timer does for a new goal). With ``retarget_period_s`` = 0 it chooses
only when a robot asks for a goal, as before.

Where the env differs from explore_lite:

- explore_lite compares the new target with the previous one exactly and re-sends a goal that
  moved at all (move_base then goes on towards the moved point); here a target within the
  5-cell tolerance is the same goal, so a frontier point that drifts a little as the map grows
  does not restart the goal's timers every 3 s.
- The retarget points are the env's server cycles (``server_period_s``, 1 s in both profiles):
  exactly every 3 s. In async mode a retarget is served within ``server_capacity`` like a goal
  (one per cycle by default, robots in priority order), though explore_lite runs on each robot
  independently; it calls no server service, so it is never charged server time.
- explore_lite blacklists its target after ``progress_timeout`` = 30 s in which the robot got no
  closer to it, and a goal move_base aborts. Here a goal is blacklisted when the env ends it
  unreached: ``goal_aborted`` after ``stuck_timeout_s`` (15 s by default, ahmed2024 too) without
  moving 0.1 m, or a path that became unreachable, which stand in for both; or
  ``goal_timed_out`` (``goal_timeout_s``). A robot that moves without getting closer is not
  blacklisted; explore_lite's own distance-based timer is not modelled.
- A frontier's size is 2 x the enclosing radius of its OpenCV contour (a straight frontier of
  length L has an enclosing radius of L / 2); explore_lite counts the frontier's cells. An RRT
  point has no contour (size 0) and so is left out, as explore_lite has no RRT detector.
- The no-progress timer is the env's ``stuck_timeout_s``; set it to 30 s for explore_lite's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from acslam_env.robot import GoalOutcome
from policies.base import IndependentCoordinator, Infos, Observations, check_number, is_idle

__all__ = ["ExploreLiteCoordinator"]

# explore_lite's blacklist tolerance: 5 cells of the costmap (explore.cpp, goalOnBlacklist).
BLACKLIST_TOLERANCE_CELLS = 5
_FAILED = (GoalOutcome.ABORTED.value, GoalOutcome.TIMED_OUT.value)


class ExploreLiteCoordinator(IndependentCoordinator):
    """m-explore's explore_lite on each robot (see the module docstring).

    Args:
        potential_scale: weight of the distance [1/m] (explore_lite's default 3.0).
        gain_scale: weight of the frontier size [1/m] (1.0).
        min_frontier_size_m: frontiers smaller than this are left out [m] (0.5).

    Attributes:
        blacklist: agent -> world (x, y) [m] of its goals that ended without being reached.
    """

    name = "explore_lite"
    # explore_lite's planner_frequency, 0.33 Hz (reference/ahmed2024-real-system.md,
    # "Baselines as the paper ran them": retarget every 3 s).
    env_settings: ClassVar[dict[str, Any]] = {"retarget_period_s": 3.0}
    retargets = True

    def __init__(
        self,
        potential_scale: float = 3.0,
        gain_scale: float = 1.0,
        min_frontier_size_m: float = 0.5,
    ) -> None:
        super().__init__()
        check_number(self.name, "potential_scale", potential_scale, 0.0)
        check_number(self.name, "gain_scale", gain_scale, 0.0)
        check_number(self.name, "min_frontier_size_m", min_frontier_size_m, 0.0)
        self.potential_scale = float(potential_scale)
        self.gain_scale = float(gain_scale)
        self.min_frontier_size_m = float(min_frontier_size_m)
        self.blacklist: dict[str, list[np.ndarray]] = {}

    def _on_reset(self) -> None:
        self.blacklist = {}

    def act(self, observations: Observations, infos: Infos) -> dict[str, int]:
        # The goals that ended unreached, at every step (a robot's failure may come at a point
        # where no robot is idle).
        for agent, info in infos.items():
            for event in info.get("events", ()):
                if event.get("kind") in _FAILED:
                    self.blacklist.setdefault(agent, []).append(
                        np.asarray(event["goal_xy_m"], dtype=np.float64)
                    )
        return super().act(observations, infos)

    def _pick(self, agent: str, obs: Mapping[str, Any], allowed: np.ndarray) -> int | None:
        env = self.env
        own = np.intersect1d(env.server.own_candidates(agent), allowed)
        if len(own) == 0:
            return None
        tolerance = BLACKLIST_TOLERANCE_CELLS * env.sim.world.resolution_m
        xy = self.candidates_xy_m()[own]
        size_m = 2.0 * env.decision.candidates.radius_px[own] * env.sim.world.resolution_m
        keep = size_m >= self.min_frontier_size_m
        if self.blacklist.get(agent):
            black = np.asarray(self.blacklist[agent])
            near = (np.abs(xy[:, None, :] - black[None]) < tolerance).all(axis=2).any(axis=1)
            keep &= ~near
        if not keep.any():
            return None
        position = env.server.estimated_pose(agent)[:2]
        distance_m = np.hypot(*(xy - position).T)
        cost = np.where(keep, self.potential_scale * distance_m - self.gain_scale * size_m, np.inf)
        best = int(np.argmin(cost))
        goal = self.current_goals.get(agent)
        if (
            not is_idle(obs)
            and goal is not None
            and bool((np.abs(xy[best] - goal) < tolerance).all())
        ):
            return None  # the same frontier: keep going
        return int(own[best])
