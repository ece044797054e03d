"""The RRT frontier detectors (acslam_env.frontiers.rrt_detector), on hand-made maps.

The maps are not square and their origin is not (0, 0), so a swapped axis or a dropped origin
shows.
"""

from __future__ import annotations

import numpy as np
import pytest

from acslam_env.errors import ConfigError
from acslam_env.frontiers import RRTFrontierDetector
from acslam_env.world import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

RES_M = 0.1
ORIGIN_XY_M = (-2.0, 1.5)
ROWS, COLS = 60, 100  # 6 m along y, 10 m along x
# The room: walls on rows 10 and 50 and columns 10 and 70, free inside.
ROW_LO, ROW_HI, COL_LO, COL_HI = 10, 50, 10, 70


def _room(open_right: bool) -> OccupancyGrid:
    """A walled room in UNKNOWN surroundings; with ``open_right`` its right wall (column 70) is
    missing, so its free space meets UNKNOWN there and only there."""
    cells = np.full((ROWS, COLS), UNKNOWN, np.int8)
    cells[ROW_LO : ROW_HI + 1, COL_LO : COL_HI + 1] = OCCUPIED
    cells[ROW_LO + 1 : ROW_HI, COL_LO + 1 : COL_HI] = FREE
    if open_right:
        cells[ROW_LO + 1 : ROW_HI, COL_HI] = UNKNOWN
    return OccupancyGrid(cells, RES_M, ORIGIN_XY_M)


def _centre(grid: OccupancyGrid) -> np.ndarray:
    return grid.cell_to_world(np.array([(ROW_LO + ROW_HI) // 2, (COL_LO + COL_HI) // 2]))


def _detector(local: bool, seed: int = 0, eta_m: float = 1.0, **kwargs) -> RRTFrontierDetector:
    return RRTFrontierDetector(eta_m, local, np.random.default_rng(seed), **kwargs)


@pytest.mark.parametrize("local", [False, True], ids=["global", "local"])
def test_frontiers_lie_on_the_open_side(local):
    grid = _room(open_right=True)
    robot = _centre(grid)
    det = _detector(local)
    det.reset(robot)
    points = np.concatenate([det.step(grid, robot, 2000) for _ in range(5)])
    assert len(points) >= 20
    rc = grid.world_to_cell(points)
    assert grid.contains(rc).all()
    # In an UNKNOWN cell of the opening (column 70, between the walls), next to the free room:
    # never behind a wall, never further than the first unknown cell.
    assert (grid.cells[rc[:, 0], rc[:, 1]] == UNKNOWN).all()
    assert (rc[:, 1] == COL_HI).all()
    assert ((rc[:, 0] > ROW_LO) & (rc[:, 0] < ROW_HI)).all()
    boundary_x_m = ORIGIN_XY_M[0] + COL_HI * RES_M  # the free|unknown boundary
    assert ((points[:, 0] >= boundary_x_m) & (points[:, 0] <= boundary_x_m + det.eta_m)).all()
    # The opening is found along its length, not at one spot.
    assert np.ptp(points[:, 1]) > 0.5 * (ROW_HI - ROW_LO - 1) * RES_M


@pytest.mark.parametrize("local", [False, True], ids=["global", "local"])
def test_enclosed_room_has_no_frontier(local):
    grid = _room(open_right=False)
    robot = _centre(grid)
    det = _detector(local)
    det.reset(robot)
    for _ in range(5):
        assert det.step(grid, robot, 4000).shape == (0, 2)
    # The tree never left the room, and each edge is at most eta long.
    rc = grid.world_to_cell(det.vertices)
    assert (grid.cells[rc[:, 0], rc[:, 1]] == FREE).all()
    edges = det.edges()
    assert edges.shape == (det.num_vertices - 1, 2, 2)
    assert (np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1) <= det.eta_m + 1e-9).all()
    assert (det.parents[1:] < np.arange(1, det.num_vertices)).all()
    assert det.parents[0] == -1


def test_diagonal_wall_does_not_leak():
    """An 8-connected diagonal wall (cells touching only at corners) between free space and
    UNKNOWN: a segment sampled at points could slip through a corner; the cell walk cannot."""
    rows, cols = 70, 110
    r, c = np.mgrid[:rows, :cols]
    cells = np.where(r > c, FREE, UNKNOWN).astype(np.int8)
    cells[r == c] = OCCUPIED
    grid = OccupancyGrid(cells, RES_M, ORIGIN_XY_M)
    robot = grid.cell_to_world(np.array([60, 10]))
    for local in (False, True):
        det = _detector(local, eta_m=1.5)
        det.reset(robot)
        assert sum(len(det.step(grid, robot, 5000)) for _ in range(4)) == 0
        assert det.num_vertices > 100


def test_local_tree_restarts_at_the_robot():
    grid = _room(open_right=True)
    start = _centre(grid)
    robot = start + np.array([1.2, -0.7])  # the robot has moved since the reset
    det = _detector(local=True)
    det.reset(start)
    for _ in range(10_000):
        if len(det.step(grid, robot, 1)):
            break
    else:
        pytest.fail("the local detector found no frontier")
    assert det.num_vertices == 1
    np.testing.assert_array_equal(det.vertices[0], robot)
    assert det.parents[0] == -1


def test_global_tree_keeps_growing():
    grid = _room(open_right=True)
    robot = _centre(grid)
    det = _detector(local=False)
    det.reset(robot)
    found = 0
    sizes = []
    for _ in range(20):
        found += len(det.step(grid, robot + np.array([1.0, 0.5]), 100))
        sizes.append(det.num_vertices)
    assert found > 0
    assert np.all(np.diff(sizes) >= 0)
    np.testing.assert_array_equal(det.vertices[0], robot)  # still rooted at the reset point


def test_full_tree_restarts_at_the_robot():
    grid = _room(open_right=False)
    start = _centre(grid)
    robot = start + np.array([-1.0, 0.3])
    det = _detector(local=False, max_vertices=50)
    det.reset(start)
    counts = []
    for _ in range(300):
        det.step(grid, robot, 1)
        counts.append(det.num_vertices)
    assert max(counts) == 50
    assert min(counts[counts.index(50) :]) == 1  # it filled up, then started again ...
    np.testing.assert_array_equal(det.vertices[0], robot)  # ... at the robot


def test_same_seed_same_points():
    grid = _room(open_right=True)
    robot = _centre(grid)
    runs = []
    for seed in (7, 7, 8):
        det = _detector(local=False, seed=seed)
        det.reset(robot)
        runs.append((det.step(grid, robot, 3000), det.vertices))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert len(runs[0][0]) > 0
    assert runs[0][0].shape != runs[2][0].shape or not np.array_equal(runs[0][0], runs[2][0])


def test_empty_tree_roots_at_robot_and_zero_iterations():
    grid = _room(open_right=True)
    robot = _centre(grid)
    det = _detector(local=False)
    assert det.num_vertices == 0
    assert det.edges().shape == (0, 2, 2)
    assert det.step(grid, robot, 0).shape == (0, 2)
    assert det.num_vertices == 1
    np.testing.assert_array_equal(det.vertices[0], robot)


def test_bad_settings():
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="eta_m"):
        RRTFrontierDetector(0.0, False, rng)
    with pytest.raises(ConfigError, match="max_vertices"):
        RRTFrontierDetector(1.0, False, rng, max_vertices=1)
    with pytest.raises(TypeError, match="Generator"):
        RRTFrontierDetector(1.0, False, 0)  # type: ignore[arg-type]
    det = RRTFrontierDetector(1.0, False, rng)
    grid = _room(open_right=True)
    with pytest.raises(ConfigError, match="iterations"):
        det.step(grid, _centre(grid), -1)
    with pytest.raises(ValueError, match="root_xy_m"):
        det.reset(np.array([1.0, 2.0, 3.0]))
