"""move_base's rules for a goal it cannot plan (``acslam_env.move_base``), the turn limits of
TrajectoryPlannerROS and rotate_recovery, the real-time factor, and the time breakdown; each
checked against times added up by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acslam_env.move_base import ROTATE_RECOVERY_TOLERANCE_RAD, rotation_finished
from acslam_env.navigation import navfn_accepts
from acslam_env.robot import ACTIVITIES, NavState, RobotSpec, rotate_recovery_rate
from acslam_env.slam.occupancy import FREE_BELOW, OCC_ABOVE
from known_map import map_cells_world_xy
from test_controller import corridor_env

MOVE_BASE = {
    "unknown_cost": math.inf,
    "navfn_goal_tolerance_m": 0.0,
    "planner_patience_s": 5.0,
    "recovery_behaviors": ("clear", "rotate", "clear", "rotate"),
    "max_turn_rate_radps": 1.0,
    "odometry_alphas": (0.0, 0.0, 0.0, 0.0),
}


def test_navfn_accepts_a_goal_only_on_a_passable_cell_within_its_tolerance():
    cost = np.ones((5, 5), dtype=np.float32)
    cost[2, 2] = np.inf  # inflated, lethal or unknown
    goals = np.array([[2, 2], [0, 0], [-1, 0], [2, 3]])
    np.testing.assert_array_equal(navfn_accepts(cost, goals, 0.0), [False, True, False, True])
    # A one-cell tolerance: the square around (2, 2) has passable cells; (-1, 0) sees row 0.
    np.testing.assert_array_equal(navfn_accepts(cost, goals, 1.0), [True, True, True, True])
    cost[1:4, 1:4] = np.inf
    assert not navfn_accepts(cost, goals[:1], 1.0)[0]
    assert navfn_accepts(cost, goals[:1], 2.0)[0]


def test_rotate_recoverys_command_and_end():
    spec = RobotSpec(0.2, 0.35, 3.0, 1.0, 0.5, 0.25, (0.0, 0.0, 0.0, 0.0))
    # sqrt(2 a (pi - turned)) with a = 1 rad/s², within [0.2, 3.0] rad/s.
    assert rotate_recovery_rate(math.pi / 2, spec) == pytest.approx(math.sqrt(math.pi))
    assert rotate_recovery_rate(math.pi - 0.01, spec) == pytest.approx(0.2)  # sqrt(0.02) = 0.14
    assert rotate_recovery_rate(-math.pi / 2, spec) == pytest.approx(3.0)  # sqrt(3 pi) = 3.07
    # The angle turned rises to pi, flips to -pi and rises to within 0.15 rad of 0.
    assert rotation_finished(0.5, 0.5 + 3.0, False) == (False, False)
    assert rotation_finished(0.5, 0.5 + 3.3, False) == (True, False)  # wraps to 3.3 - 2 pi
    assert rotation_finished(0.5, 0.5 - 0.2, True) == (True, False)
    assert rotation_finished(0.5, 0.5 - 0.1, True) == (True, True)
    assert ROTATE_RECOVERY_TOLERANCE_RAD == 0.15


def _wall_ahead(env, x0_m, x1_m, occupied=True):
    """The robot's map gets a wall across the corridor from x0 to x1 (beyond its lidar), or,
    with ``occupied`` False, free cells there instead: a new map version."""
    robot = env.unwrapped.sim.robots[0]
    world = map_cells_world_xy(robot)
    inside = (world[:, 0] > 0) & (world[:, 0] < 60) & (world[:, 1] > 0) & (world[:, 1] < 3)
    wall = inside & (world[:, 0] >= x0_m) & (world[:, 0] <= x1_m)
    robot.map.evidence.reshape(-1)[wall] = 4 * OCC_ABOVE if occupied else 4 * FREE_BELOW
    robot.map.version += 1


def _goal_then_a_wall(tmp_path):
    """The robot sent to (14, 1.5); then a wall appears across the corridor around the goal
    (13.5-14.5 m; the 8 m lidar from x <= 5.5 m does not reach it): at the path check at 1 s
    the path is blocked and no plan reaches the goal, whose cell is now an obstacle."""
    env = corridor_env(tmp_path, **MOVE_BASE)
    sim = env.unwrapped.sim
    robot = sim.robots[0]
    goal = np.array([14.0, 1.5])
    plan = sim.navigator.plan(robot, goal[None])
    assert np.isfinite(plan.lengths_m[0])
    assert sim.move_base.send(robot, plan, 0, goal, sim.time_s)
    assert robot.nav_state is NavState.CONTROLLING
    _wall_ahead(env, 13.5, 14.5)
    return env, sim, robot


def test_a_goal_no_plan_reaches_waits_the_patience_then_the_recoveries_then_is_aborted(tmp_path):
    _, sim, robot = _goal_then_a_wall(tmp_path)
    dt = sim.dt_s
    states, aborted_s = {}, None
    while aborted_s is None and sim.time_s < 40.0:
        sim.events.clear()
        sim.tick()
        states[round(sim.time_s / dt)] = robot.nav_state
        if any(e.kind == "goal_aborted" for e in sim.events):
            (event,) = sim.events
            assert event.detail["reason"] == "no_plan"
            aborted_s = sim.time_s
    # By hand: PLANNING from the check at 1 s for the 5 s patience; then a reset (no time, the
    # same map, no plan); a full turn less 0.15 rad at 1 rad/s, in 0.25 s ticks of 0.25 rad:
    # 25 ticks (6.25 rad, the first >= 2 pi - 0.15), 6.25 s; a reset; a second turn, 6.25 s;
    # no plan, no behaviour left: aborted at 1 + 5 + 6.25 + 6.25 = 18.5 s.
    assert aborted_s == pytest.approx(18.5)
    assert states[round(1.0 / dt)] is NavState.PLANNING
    assert states[round(5.75 / dt)] is NavState.PLANNING
    assert states[round(6.0 / dt)] is NavState.RECOVERING
    assert states[round(18.25 / dt)] is NavState.RECOVERING
    assert robot.idle
    spent = dict(zip(ACTIVITIES, robot.activity_s, strict=True))
    assert spent["planning"] == pytest.approx(5.0)
    assert spent["recovering"] == pytest.approx(12.5)
    assert spent["driving"] == pytest.approx(1.0)
    assert sum(spent.values()) == pytest.approx(sim.time_s)
    # The robot stood while it planned and turned in place while it recovered.
    np.testing.assert_allclose(robot.true_pose[:2], robot.trajectory[4], atol=1e-9)


def test_a_plan_found_after_a_recovery_resets_the_list_and_the_robot_goes_on(tmp_path):
    env, sim, robot = _goal_then_a_wall(tmp_path)
    while robot.nav_state is not NavState.RECOVERING:
        sim.tick()
    assert sim.time_s == pytest.approx(6.0) and robot.recovery_index == 2
    _wall_ahead(env, 13.5, 14.5, occupied=False)  # the wall is gone again
    while robot.nav_state is NavState.RECOVERING:
        sim.tick()
    assert sim.time_s == pytest.approx(12.25)  # 25 ticks of turning
    assert robot.nav_state is NavState.CONTROLLING and robot.recovery_index == 0
    assert len(robot.waypoints) > 0


def test_the_real_time_factor_slows_the_robots_and_their_timers(tmp_path):
    def drive(factor):
        env = corridor_env(
            tmp_path, real_time_factor=factor, goal_timeout_s=2.0, odometry_alphas=(0, 0, 0, 0)
        )
        sim = env.unwrapped.sim
        robot = sim.robots[0]
        goal = np.array([14.0, 1.5])
        sim.move_base.send(robot, sim.navigator.plan(robot, goal[None]), 0, goal, 0.0)
        while not robot.idle:
            sim.events.clear()
            sim.tick()
        (event,) = sim.events
        return event.kind, sim.time_s, robot.distance_m

    kind, time_s, distance = drive(1.0)
    assert kind == "goal_timed_out" and time_s == pytest.approx(2.0)
    kind_half, time_half, distance_half = drive(0.5)
    # The 2 s ROS timer lasts 4 s of the env's clock, in which the robot moves as far as in
    # 2 s at full speed.
    assert kind_half == "goal_timed_out" and time_half == pytest.approx(4.0)
    assert distance_half == pytest.approx(distance, rel=1e-3)
