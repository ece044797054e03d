"""Edge-case worlds (closed rooms, corridors narrower than the start clearance, maps all free
or smaller than a robot, halls longer than the lidar range, starts off the map or on one spot):
each gives a working episode (every invariant of ``acslam_env.testing`` held at every step, the
end by ``max_time_s``) or a clear error at reset, never a hang."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env.testing import InvariantChecker, check_episode_invariants
from acslam_env.world import (
    FREE,
    OCCUPIED,
    OccupancyGrid,
    center_free_mask,
    generate_floorplan,
    sample_start_poses,
)
from acslam_env.world.map_loader import MapSanityWarning, save_map
from evaluate import soak

RES = 0.05
# What load_map says of a map with no outer wall (acslam_env.world.map_loader).
NO_OUTER_WALL = "touches the image's border"
# See tests/test_soak.py: coverage dips by a little when scans from drifted poses remap cells.
COVERAGE_DROP_TOLERANCE = soak.DEFAULT_COVERAGE_DROP_TOLERANCE


def plan(
    size_m: tuple[float, float],
    free_boxes: list[tuple[float, float, float, float]],
    resolution_m: float = RES,
    origin_xy_m: tuple[float, float] = (0.0, 0.0),
) -> OccupancyGrid:
    """A walled world of ``size_m`` (x, y) [m] with free boxes (x0, y0, x1, y1) [m]."""
    w, h = round(size_m[0] / resolution_m), round(size_m[1] / resolution_m)
    cells = np.full((h, w), OCCUPIED, dtype=np.int8)
    for x0, y0, x1, y1 in free_boxes:
        cells[
            round(y0 / resolution_m) : round(y1 / resolution_m),
            round(x0 / resolution_m) : round(x1 / resolution_m),
        ] = FREE
    return OccupancyGrid(cells, resolution_m, origin_xy_m)


def map_file(tmp_path: Path, grid: OccupancyGrid, name: str = "odd") -> str:
    return str(save_map(grid, tmp_path / f"{name}.yaml"))


def episode(path: str, coordinator: str = "frontier", seed: int = 0, **settings):
    """Run one checked episode; return (env, checker)."""
    env = acslam_env.parallel_env(map=path, **settings)
    checker = check_episode_invariants(
        env, policies.make(coordinator), seed, Path(path).stem, COVERAGE_DROP_TOLERANCE
    )
    return env, checker


# ------------------------------------------------------------------------- boxed in
@pytest.mark.parametrize("coordination", ["async", "sync"])
@pytest.mark.parametrize("robots", [1, 2])
def test_a_team_boxed_in_a_closed_room_ends_at_its_first_step(tmp_path, coordination, robots):
    # 2 x 2 m of floor, seen whole from the start: no frontier anywhere.
    path = map_file(tmp_path, plan((3.0, 3.0), [(0.5, 0.5, 2.5, 2.5)]))
    env, checker = episode(
        path, "acslam", num_robots=robots, coordination=coordination, max_time_s=120.0
    )
    assert checker.terminated and checker.steps == 1
    assert env.unwrapped.sim.time_s <= env.unwrapped.config.server_period_s + 1e-9
    assert checker.coverage > 0.95


def test_a_boxed_in_robot_waits_while_its_teammate_explores(tmp_path):
    # robot_0 in a closed 2 x 2 m room; robot_1 in a 16.5 x 11.5 m hall beside it.
    grid = plan((21.0, 13.0), [(0.5, 0.5, 2.5, 2.5), (3.5, 0.5, 20.0, 12.0)])
    path = map_file(tmp_path, grid)
    env = acslam_env.parallel_env(
        map=path, num_robots=2, max_time_s=150.0, start_poses=((1.5, 1.5, 0.0), (6.0, 6.0, 0.0))
    )
    obs, infos = env.reset(seed=0)
    coordinator = policies.make("frontier")
    coordinator.reset(env)
    checker = InvariantChecker(env, "boxed pair", COVERAGE_DROP_TOLERANCE)
    checker.after_reset(obs, infos)
    while env.agents:
        # The boxed-in robot never has a candidate it can reach.
        assert not obs["robot_0"]["action_mask"][:-1].any()
        actions = coordinator.act(obs, infos)
        checker.before_step(obs, actions)
        step = env.step(actions)
        checker.after_step(*step)
        obs, infos = step[0], step[4]
    x, y = env.sim.robots[0].true_pose[:2]
    assert 0.5 < x < 2.5 and 0.5 < y < 2.5
    assert checker.coverage > 0.9


# ----------------------------------------------------------- no room near the start
@pytest.mark.parametrize(
    ("name", "boxes"),
    [
        ("all_walls", []),
        # Free slits 0.3 m wide: narrower than a robot (0.4 m across).
        ("slits", [(1.0, 0.5, 1.3, 4.5), (2.0, 0.5, 2.3, 4.5)]),
    ],
)
def test_a_map_without_room_for_a_robot_is_a_clear_error_at_reset(tmp_path, name, boxes):
    path = map_file(tmp_path, plan((5.0, 5.0), boxes), name)
    env = acslam_env.parallel_env(map=path, num_robots=1)
    with pytest.raises(acslam_env.ConfigError, match=r"room for a robot of radius 0\.2 m") as err:
        env.reset(seed=0)
    assert "robot_radius_m" in str(err.value)


def test_a_start_outside_the_map_is_a_clear_error_at_reset(tmp_path):
    path = map_file(tmp_path, plan((6.0, 6.0), [(0.5, 0.5, 5.5, 5.5)]))
    env = acslam_env.parallel_env(map=path, num_robots=1, start_poses=((-40.0, 3.0, 0.0),))
    with pytest.raises(acslam_env.ConfigError, match=r"robot 0.*outside the map.*x in \[0.0"):
        env.reset(seed=0)


def test_a_map_of_corridors_narrower_than_the_start_clearance_still_gets_a_start(tmp_path):
    # 0.7 m wide: room for a 0.2 m robot, but no cell 0.5 m from both walls (the default anchor
    # clearance), so the anchor needs no clearance beyond the robot's radius.
    grid = plan((2.0, 11.0), [(0.5, 0.5, 1.2, 10.5)])
    poses = sample_start_poses(grid, 2, np.random.default_rng(0), 0.2)
    mask = center_free_mask(grid, 0.2)
    for x, y, _ in poses:
        r, c = grid.world_to_cell(np.array([x, y]))
        assert mask[r, c]
    with pytest.raises(acslam_env.ConfigError, match="clearance"):
        sample_start_poses(grid, 1, np.random.default_rng(0), 0.2, clearance_m=0.5)
    _, checker = episode(map_file(tmp_path, grid), num_robots=2, max_time_s=60.0)
    assert checker.coverage > 0.9


# --------------------------------------------------------------- two robots, one cell
def test_two_robots_starting_on_the_same_spot_is_a_clear_error_at_reset(tmp_path):
    path = map_file(tmp_path, plan((9.0, 9.0), [(0.5, 0.5, 8.5, 8.5)]))
    env = acslam_env.parallel_env(
        map=path, num_robots=2, start_poses=((3.0, 3.0, 0.0), (3.0, 3.0, 1.0))
    )
    with pytest.raises(acslam_env.ConfigError, match="robots 0 and 1 overlap"):
        env.reset(seed=0)


@pytest.mark.parametrize("coordination", ["async", "sync"])
def test_two_small_robots_in_one_cell_run_an_episode(tmp_path, coordination):
    # Discs of 1 cm radius, 2.8 cm apart: one 5 cm cell holds both centres.
    grid = plan((9.0, 9.0), [(0.5, 0.5, 8.5, 8.5)])
    starts = ((3.01, 3.01, 0.0), (3.03, 3.03, 1.0))
    assert (
        grid.world_to_cell(np.array(starts[0][:2])) == grid.world_to_cell(np.array(starts[1][:2]))
    ).all()
    _, checker = episode(
        map_file(tmp_path, grid),
        "acslam",
        num_robots=2,
        coordination=coordination,
        robot_radius_m=0.01,
        start_poses=starts,
        max_time_s=60.0,
    )
    assert checker.coverage > 0.95


# ---------------------------------------------------------------- all free, one corridor
def test_a_map_that_is_all_free_is_explored_to_its_edge(tmp_path):
    # No wall at all: the map's edge is the only boundary (the lidar and the robots treat
    # it as a wall).
    grid = OccupancyGrid(np.zeros((240, 320), dtype=np.int8), RES)
    with pytest.warns(MapSanityWarning, match=NO_OUTER_WALL):
        env, checker = episode(map_file(tmp_path, grid), num_robots=2, max_time_s=200.0)
    assert checker.terminated and checker.coverage > 0.95
    assert env.unwrapped.sim.time_s < 200.0


def test_a_coarse_all_free_map_far_from_the_origin(tmp_path):
    # 0.5 m cells, 20 x 15 m, its corner at (-5000, 12345) m: frames far from (0, 0).
    grid = OccupancyGrid(np.zeros((30, 40), dtype=np.int8), 0.5, (-5000.0, 12345.0))
    with pytest.warns(MapSanityWarning, match=NO_OUTER_WALL):
        env, checker = episode(map_file(tmp_path, grid), "acslam", num_robots=2, max_time_s=100.0)
    assert checker.coverage > 0.9
    x, y = env.unwrapped.sim.robots[0].true_pose[:2]
    assert -5000.0 < x < -4980.0 and 12345.0 < y < 12360.0


@pytest.mark.parametrize("coordination", ["async", "sync"])
def test_a_map_of_one_corridor(tmp_path, coordination):
    # 40 m long, 1.2 m wide. With the true pose the team maps it all; with SLAM drift in a
    # featureless corridor a few per cent of it end up mapped as wall (not checked here).
    grid = plan((41.0, 2.2), [(0.5, 0.5, 40.5, 1.7)])
    _, checker = episode(
        map_file(tmp_path, grid),
        num_robots=2,
        coordination=coordination,
        slam="perfect",
        max_time_s=240.0,
    )
    assert checker.coverage > 0.95


# -------------------------------------------------------------- far beyond the lidar
def test_a_hall_far_longer_than_the_lidar_range(tmp_path):
    # 150 m x 3.5 m: nearly all of it is out of the 8 m lidar range from the start.
    grid = plan((151.0, 4.5), [(0.5, 0.5, 150.5, 4.0)])
    env = acslam_env.parallel_env(map=map_file(tmp_path, grid), num_robots=2, max_time_s=150.0)
    _, infos = env.reset(seed=0)
    first = infos["robot_0"]["coverage"]
    checker = check_episode_invariants(
        env, policies.make("frontier"), 0, "hall", COVERAGE_DROP_TOLERANCE
    )
    assert first < 0.2 and checker.coverage > 2 * first


def test_a_procedural_office_of_8000_m2(tmp_path):
    grid = generate_floorplan("office", 8000.0, seed=3)
    assert grid.free_area_m2() == pytest.approx(8000.0, rel=0.15)
    _, checker = episode(map_file(tmp_path, grid), "acslam", num_robots=3, max_time_s=60.0)
    assert 0.0 < checker.coverage < 0.2


# ---------------------------------------------------------------------- degenerate
@pytest.mark.parametrize(
    ("cells", "resolution_m"),
    [
        (np.zeros((1, 1), dtype=np.int8), 0.05),  # one free cell, smaller than the robot
        (np.zeros((30, 30), dtype=np.int8), 0.005),  # 15 cm of floor
    ],
)
def test_maps_smaller_than_a_robot_are_a_clear_error_at_reset(tmp_path, cells, resolution_m):
    walled = np.pad(cells, 1, constant_values=OCCUPIED)
    path = map_file(tmp_path, OccupancyGrid(walled, resolution_m))
    with pytest.raises(acslam_env.ConfigError, match="room for a robot"):
        acslam_env.parallel_env(map=path, num_robots=1).reset(seed=0)


def test_a_team_that_cannot_start_close_together_is_a_clear_error_at_reset(tmp_path):
    # 5 m cells: robots stand on cell centres, so two of them are never within 1 m.
    cells = np.pad(np.zeros((8, 8), dtype=np.int8), 1, constant_values=OCCUPIED)
    path = map_file(tmp_path, OccupancyGrid(cells, 5.0))
    with pytest.raises(acslam_env.ConfigError, match="start_spread_m"):
        acslam_env.parallel_env(map=path, num_robots=2).reset(seed=0)
