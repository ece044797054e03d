"""move_base's handling of a goal it cannot plan: the planner's patience, the recovery
behaviours, the abort (the ``ahmed2024`` profile's robots; off by default).

ROS navigation's move_base (ros-planning/navigation, ``move_base/src/move_base.cpp``) plans a
goal with navfn, whose ``default_tolerance`` is 0: the plan must end on the goal's own cell, and
navfn refuses cells that are inflated (the costmap's inscribed and lethal values) or unknown
(``allow_unknown: false``). A frontier goal often lies on such a cell. What move_base does then,
as its code runs with its defaults:

1. PLANNING: the robot stands (``publishZeroVelocity``) while the planner retries, until
   ``planner_patience`` (5 s) has passed since the goal arrived (``last_valid_plan_``);
2. CLEARING: the next recovery behaviour of its list runs (defaults: a conservative costmap
   reset, a rotation in place, an aggressive reset, a rotation in place), and the planner tries
   again; the patience has run out, so a failure goes straight on to the next behaviour;
3. after the last behaviour, the goal is aborted ("Failed to find a valid plan. Even after
   executing recovery behaviors."); a plan found on the way resets the list.

Here (``navfn_goal_tolerance_m``, ``planner_patience_s``, ``recovery_behaviors``): a costmap
reset clears move_base's obstacle layer, but a robot here plans on its SLAM map alone, which a
reset leaves as it was: it takes no time and changes no plan. A rotation
(``rotate_recovery.cpp``, ``acslam_env.robot.rotate_recovery_rate``) turns the robot in place
counter-clockwise, within ``max_turn_rate_radps`` and ``max_turn_accel_radps2``, until it has
turned a full turn less ``ROTATE_RECOVERY_TOLERANCE_RAD``; the robot scans as it turns
(``keyframe_rotation_rad``), so its map may come to show the goal's cell, and the plan after it
may succeed. A goal that no plan reaches is aborted after the patience and the
behaviours' times: with no turn-acceleration limit, ``planner_patience_s + 2 (2 pi - 0.15) /
max_turn_rate_radps`` after its release.

The same rule applies when a path that new walls block cannot be replanned: move_base, whose
local planner then finds no valid command, returns to PLANNING with a fresh patience.
"""

from __future__ import annotations

import numpy as np

from acslam_env.config import EnvConfig
from acslam_env.geometry import wrap_angle
from acslam_env.navigation import Navigator, Plan
from acslam_env.robot import GoalOutcome, NavState, Robot

# rotate_recovery stops within its tolerance of a full turn: the yaw_goal_tolerance it reads
# from the local planner's namespace, 0.15 rad in the paper's trajectory_planner.yaml (MAGS
# branch of MF-Ahmed/ACSLAM_Karto; rotate_recovery.cpp's own default is 0.10).
ROTATE_RECOVERY_TOLERANCE_RAD = 0.15


def rotation_finished(start_yaw: float, yaw: float, past_half: bool) -> tuple[bool, bool]:
    """rotate_recovery's end test: (past_half, finished) for a turn that started at
    ``start_yaw`` and stands at ``yaw`` [rad], turning counter-clockwise.

    Its angle turned is the signed angle from the start in (-pi, pi]: it rises to pi, flips to
    -pi and rises again; once it has been negative (past 180 degrees) the turn ends when it is
    back within ``ROTATE_RECOVERY_TOLERANCE_RAD`` of 0.
    """
    turned = float(wrap_angle(yaw - start_yaw))
    past_half = past_half or turned < 0.0
    return past_half, past_half and turned >= -ROTATE_RECOVERY_TOLERANCE_RAD


class MoveBase:
    """Sends goals through move_base's rules with one env's settings; holds no state (each
    robot's record keeps its ``nav_state`` and timers).

    With ``navfn_goal_tolerance_m`` None every goal is sent as the navigator plans it (the
    default: a plan is never refused, and an unreachable goal is aborted at once)."""

    def __init__(self, config: EnvConfig, navigator: Navigator) -> None:
        self.config = config
        self.navigator = navigator
        self.enabled = config.navfn_goal_tolerance_m is not None

    def send(
        self, robot: Robot, plan: Plan, k: int, goal_world_xy: np.ndarray, released_s: float
    ) -> bool:
        """``robot`` gets candidate ``k`` of ``plan`` as its goal from ``released_s`` on; False
        when the candidate is unreachable (``plan`` applies navfn's goal rule). A goal sent with
        no path waits in PLANNING until ``planner_patience_s`` after its release."""
        if not self.navigator.assign(robot, plan, k, goal_world_xy, released_s):
            return False
        if self.enabled and len(robot.waypoints) == 0:
            self._start_planning(robot, released_s)
        return True

    def path_failed(self, robot: Robot, now_s: float) -> None:
        """``robot``'s path is blocked and the replan found none: back to PLANNING, its patience
        counted from now."""
        self._start_planning(robot, now_s)

    def step(self, robot: Robot, now_s: float) -> GoalOutcome | None:
        """Advance ``robot``'s move_base by one tick at ``now_s``: ABORTED when its last
        recovery behaviour left no plan, else None."""
        if robot.nav_state is NavState.RECOVERING:
            robot.recovery_past_half, done = rotation_finished(
                robot.recovery_start_yaw, float(robot.est_pose[2]), robot.recovery_past_half
            )
            if not done:
                return None
            robot.nav_state = NavState.PLANNING
            if self._try_plan(robot, now_s):
                return None
        elif robot.nav_state is NavState.PLANNING:
            if now_s < max(robot.nav_until_s, robot.released_s):
                return None
        else:
            return None
        # The patience is over: the next behaviours, each followed by a plan, until one
        # rotates (and takes time), a plan is found, or the list is done.
        behaviors = self.config.recovery_behaviors
        while robot.recovery_index < len(behaviors):
            behavior = behaviors[robot.recovery_index]
            robot.recovery_index += 1
            if behavior == "rotate":
                robot.nav_state = NavState.RECOVERING
                robot.recovery_start_yaw = float(robot.est_pose[2])
                robot.recovery_past_half = False
                return None
            if self._try_plan(robot, now_s):  # a costmap reset: the same map, a new try
                return None
        return GoalOutcome.ABORTED

    def _start_planning(self, robot: Robot, since_s: float) -> None:
        robot.waypoints = np.empty((0, 2))
        robot.nav_state = NavState.PLANNING
        robot.nav_until_s = since_s + self.config.env_s(self.config.planner_patience_s)

    def _try_plan(self, robot: Robot, now_s: float) -> bool:
        """Plan ``robot``'s goal from where it is (navfn's goal rule included); on success it
        follows the new path, its recovery list reset (move_base's ``recovery_index_ = 0`` on a
        valid plan)."""
        goal = robot.goal_world_xy_m
        assert goal is not None  # only a robot with a goal plans
        plan = self.navigator.plan(robot, goal[None, :])
        started, index = robot.goal_started_s, robot.recovery_index
        found = self.navigator.assign(robot, plan, 0, goal, now_s) and len(robot.waypoints) > 0
        robot.goal_started_s = started  # the same goal: the controller's wait goes on
        if not found:
            robot.recovery_index = index
            robot.waypoints = np.empty((0, 2))
            robot.nav_state = NavState.PLANNING
        return found
