"""The navigator with ``planner_resolution_m``: candidates ranked on the coarse grid, the assigned
goal's path at the map's resolution, a goal the fine search cannot reach aborted cleanly, the
setting's checks, and determinism with it on."""

from __future__ import annotations

import numpy as np
import pytest

import acslam_env
from acslam_env.config import EnvConfig
from acslam_env.errors import ConfigError
from acslam_env.slam.occupancy import FREE_BELOW, OCC_ABOVE
from acslam_env.world import OccupancyGrid, world_to_cell
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN
from acslam_env.world.map_loader import save_map
from evaluate.episode import Job, run_job
from known_map import give_map, map_cells_world_xy

RES_M = 0.05
# Behind the wall at x = 2 m; behind it too; on the robot's side.
GOALS_XY_M = np.array([[3.0, 1.0], [3.5, 0.6], [0.5, 1.5]])


def walled_room_env(tmp_path, gap_cells: int, **settings):
    """One robot at (1, 1) in a 4 m x 2 m room split at x = 2 m by a wall one cell thick, open
    over ``gap_cells`` cells from y = 0.8 m; the robot's map knows the whole room."""
    cells = np.full((40, 80), FREE, dtype=np.int8)
    cells[[0, -1], :] = OCCUPIED
    cells[:, [0, -1]] = OCCUPIED
    cells[:, 40] = OCCUPIED
    cells[16 : 16 + gap_cells, 40] = FREE
    world = OccupancyGrid(cells, RES_M, (0.0, 0.0))
    yaml = save_map(world, tmp_path / f"room_{gap_cells}.yaml")
    env = acslam_env.parallel_env(
        map=str(yaml), num_robots=1, max_time_s=30.0, start_poses=[(1.0, 1.0, 0.0)], **settings
    )
    env.reset(seed=0)
    robot = env.unwrapped.sim.robots[0]
    truth = world_to_cell(map_cells_world_xy(robot), RES_M, (0.0, 0.0))
    inside = world.contains(truth)
    evidence = np.zeros(len(truth), dtype=np.int32)
    value = cells[truth[inside, 0], truth[inside, 1]]
    evidence[inside] = np.where(value == OCCUPIED, 4 * OCC_ABOVE, 4 * FREE_BELOW)
    give_map(robot, evidence)
    return env


def test_the_coarse_ranking_and_the_assigned_goals_fine_path(tmp_path):
    # A 13-cell (0.65 m) door: open at both resolutions.
    fine_env = walled_room_env(tmp_path, 13, planner_resolution_m=None)
    coarse_env = walled_room_env(tmp_path, 13, planner_resolution_m=0.2)
    fine_sim, coarse_sim = fine_env.unwrapped.sim, coarse_env.unwrapped.sim
    fine_plan = fine_sim.navigator.plan(fine_sim.robots[0], GOALS_XY_M)
    plan = coarse_sim.navigator.plan(coarse_sim.robots[0], GOALS_XY_M)
    assert fine_plan.fine is None and plan.fine is not None and plan.fine.factor == 4
    assert np.isfinite(plan.lengths_m).all()
    # The coarse lengths [m] are the fine ones to within about two coarse cells.
    np.testing.assert_allclose(plan.lengths_m, fine_plan.lengths_m, atol=0.45)
    # The path for the server's rewards: the coarse path on the fine grid, from the robot's
    # cell to the goal's block, 8-connected.
    path = coarse_sim.navigator.path_rc(plan, 0)
    assert tuple(path[0]) == plan.fine.start_rc
    assert (np.abs(np.diff(path, axis=0)) <= 1).all()
    assert tuple(path[-1] // 4) == tuple(plan.reached_rc[0])
    # The assigned goal's path: the fine A* search, as the full-resolution planner plans one
    # goal (a replan) today.
    robot = coarse_sim.robots[0]
    assert coarse_sim.navigator.assign(robot, plan, 0, GOALS_XY_M[0], 0.0)
    one = fine_sim.navigator.plan(fine_sim.robots[0], GOALS_XY_M[:1])
    assert one.fine is None  # one point: searched at the map's resolution
    assert fine_sim.navigator.assign(fine_sim.robots[0], one, 0, GOALS_XY_M[0], 0.0)
    np.testing.assert_array_equal(robot.waypoints, fine_sim.robots[0].waypoints)
    assert not coarse_sim.navigator.blocked(robot)
    # A plan cut to some rows keeps each row's fine goal.
    again = coarse_env.unwrapped.sim
    sub = again.navigator.plan(again.robots[0], GOALS_XY_M).rows(np.array([2, 0]))
    np.testing.assert_array_equal(sub.fine.goals_rc, plan.fine.goals_rc[[2, 0]])


def test_a_goal_the_fine_search_cannot_reach_is_aborted_as_unreachable(tmp_path):
    # A 9-cell (0.45 m) gap: after the 0.25 m inflation no cell of the wall's column is
    # passable, but passable cells lie on both sides of it within 8-adjacent 0.2 m blocks.
    fine_env = walled_room_env(tmp_path, 9, planner_resolution_m=None)
    fine_sim = fine_env.unwrapped.sim
    lengths = fine_sim.navigator.plan(fine_sim.robots[0], GOALS_XY_M).lengths_m
    assert np.isinf(lengths[:2]).all() and np.isfinite(lengths[2])
    env = walled_room_env(tmp_path, 9, planner_resolution_m=0.2)
    sim = env.unwrapped.sim
    robot = sim.robots[0]
    plan = sim.navigator.plan(robot, GOALS_XY_M)
    assert np.isfinite(plan.lengths_m).all()  # the coarse search goes through
    # Assigned: the robot gets the goal with no path, stands, and the next path check has it
    # replanned and aborted as unreachable (as a goal that new walls cut off).
    assert sim.navigator.assign(robot, plan, 0, GOALS_XY_M[0], sim.time_s)
    assert not robot.idle and len(robot.waypoints) == 0
    assert robot.command(sim.time_s) == (0.0, 0.0)
    sim.events.clear()
    for _ in range(round(1.0 / sim.dt_s) + 1):  # the path check runs every second
        sim.tick()
    aborted = [e for e in sim.events if e.kind == "goal_aborted"]
    assert len(aborted) == 1 and aborted[0].detail["reason"] == "unreachable"
    assert robot.idle
    np.testing.assert_allclose(sim.finished_goals_xy_m[-1], GOALS_XY_M[0])  # blacklisted
    # The reachable candidate gets its fine path.
    plan = sim.navigator.plan(robot, GOALS_XY_M)
    assert sim.navigator.assign(robot, plan, 2, GOALS_XY_M[2], sim.time_s)
    assert len(robot.waypoints) > 0


def test_the_coarse_side_is_the_most_whole_cells_not_above_the_setting(tmp_path):
    # On by default (0.2 m), off in ahmed2024 (navfn plans at full resolution).
    assert EnvConfig.from_kwargs().planner_resolution_m == 0.2
    assert EnvConfig.from_kwargs(profile="ahmed2024").planner_resolution_m is None
    with pytest.raises(ConfigError, match="planner_resolution_m"):
        EnvConfig.from_kwargs(planner_resolution_m=-0.2)
    # On the 0.05 m "small" map: 0.2 / 0.05 = 4 cells; 0.07 -> 1 (0.05 <= 0.07 < 0.1);
    # 0.125 -> 2; 0.03, below one cell -> 1.
    for setting, cells in ((0.05, 1), (0.1, 2), (0.2, 4), (0.07, 1), (0.125, 2), (0.03, 1)):
        env = acslam_env.parallel_env(map="small", num_robots=1, planner_resolution_m=setting)
        assert env.unwrapped.sim.navigator.coarse_factor == cells, setting
    assert acslam_env.parallel_env(map="small").unwrapped.sim.navigator.coarse_factor == 4
    none = acslam_env.parallel_env(map="small", planner_resolution_m=None)
    assert none.unwrapped.sim.navigator.coarse_factor is None
    # A 0.03 m map: the default 0.2 m is 6 cells (0.18 m), not an error.
    cells = np.full((200, 200), UNKNOWN, dtype=np.int8)
    cells[50:150, 50:150] = OCCUPIED
    cells[51:149, 51:149] = FREE
    yaml = save_map(OccupancyGrid(cells, 0.03, (0.0, 0.0)), tmp_path / "fine.yaml")
    env = acslam_env.parallel_env(map=str(yaml), num_robots=1)
    assert env.unwrapped.sim.navigator.coarse_factor == 6


def test_episodes_with_the_coarse_planner_are_deterministic():
    def record(env):
        job = Job(
            map="small",
            map_label="small",
            robots=3,
            coordination="async",
            method="acslam",
            seed=0,
            time_s=60.0,
            env=env,
        )
        rec, _ = run_job(job)
        assert rec["status"] == "ok", rec.get("traceback")
        return {name: rec[name] for name in ("metrics", "series", "robots", "management")}

    first = record({"planner_resolution_m": 0.2})
    assert first == record({"planner_resolution_m": 0.2})
    assert first != record({"planner_resolution_m": None})  # the setting changes it
