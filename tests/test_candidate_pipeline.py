"""Placed's candidate pipeline as settings: mean shift, the filter node's tests, exact merging.

Every expected value is worked out by hand in the comments.
"""

from __future__ import annotations

import numpy as np
import pytest

from acslam_env.config import EnvConfig
from acslam_env.errors import ConfigError
from acslam_env.frontiers.candidates import candidate_table, filter_list
from acslam_env.frontiers.filter import costmap_value, unknown_area_m2
from acslam_env.frontiers.mean_shift import mean_shift
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

RES = 0.1  # [m] cell side of the hand-made maps: a cell is 0.01 m²


def _xy(row: int, col: int) -> list[float]:
    """World (x, y) [m] of a cell's centre on a map with origin (0, 0)."""
    return [(col + 0.5) * RES, (row + 0.5) * RES]


def test_mean_shift_centres_by_hand():
    # Two groups. (0, 0), (1, 0): each seed's 1.5 m ball holds both -> (0.5, 0) at once.
    # (10, 0), (10, 1), (10, 2): the seed (10, 0) holds (10, 0), (10, 1) -> (10, 0.5); from
    # there all three are within 1.5 m ((10, 2) at exactly 1.5) -> (10, 1), which stays.
    # Intensities: (10, 1) has 3 points within 1.5 m, (0.5, 0) has 2: (10, 1) comes first.
    points = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [10.0, 1.0], [10.0, 2.0]])
    centres, labels = mean_shift(points, 1.5)
    np.testing.assert_allclose(centres, [[10.0, 1.0], [0.5, 0.0]])
    np.testing.assert_array_equal(labels, [1, 1, 0, 0, 0])


def test_mean_shift_small_cases():
    one, labels = mean_shift(np.array([[2.0, 3.0]]), 1.5)
    np.testing.assert_allclose(one, [[2.0, 3.0]])
    np.testing.assert_array_equal(labels, [0])
    # Points 4 m apart: 1.5 m balls never join them, each is its own centre; equal
    # intensities go by the coordinates, largest first.
    far, _ = mean_shift(np.array([[0.0, 0.0], [4.0, 0.0]]), 1.5)
    np.testing.assert_allclose(far, [[4.0, 0.0], [0.0, 0.0]])
    empty, labels = mean_shift(np.empty((0, 2)), 1.5)
    assert empty.shape == (0, 2) and labels.shape == (0,)
    with pytest.raises(ConfigError, match="bandwidth"):
        mean_shift(np.zeros((2, 2)), 0.0)


def _two_points_map() -> tuple[OccupancyGrid, np.ndarray]:
    """A free 0.1 m map with point A at cell (15, 15), B at cell (15, 45) (3 m apart), and
    unknown cells: 40 within 1 m of A (0.40 m²), 50 within 1 m of B (0.50 m²)."""
    cells = np.full((31, 61), FREE, dtype=np.int8)
    # A: a 5 x 8 block at offsets dy 1..5, dx 1..8 (farthest 5² + 8² = 89 <= 10²): 40 cells.
    cells[16:21, 16:24] = UNKNOWN
    # ... and 6 cells in the corners of A's 21 x 21 square, outside its disc (10² + 9² > 10²):
    # a square window would count 46 (0.46 m², kept); the disc counts 40.
    for dy, dx in [(10, 10), (10, 9), (9, 10), (-10, -10), (-10, -9), (-9, -10)]:
        cells[15 + dy, 15 + dx] = UNKNOWN
    # B: a 5 x 10 block at offsets dy 1..5, dx -5..4 (farthest 5² + 5² = 50): 50 cells.
    cells[16:21, 40:50] = UNKNOWN
    return OccupancyGrid(cells, RES), np.array([_xy(15, 15), _xy(15, 45)])


def test_unknown_area_within_1_m_is_a_disc_by_hand():
    grid, points = _two_points_map()
    np.testing.assert_allclose(unknown_area_m2(grid, points, 1.0), [0.40, 0.50])


def test_the_filter_drops_the_point_with_0_40_m2_and_keeps_the_one_with_0_50_m2():
    grid, points = _two_points_map()
    cfg = EnvConfig.from_kwargs(frontier_min_unknown_m2=0.45, frontier_unknown_radius_m=1.0)
    xy, radius = filter_list(grid, points, np.array([7.0, 8.0]), cfg)
    np.testing.assert_allclose(xy, points[1:])
    np.testing.assert_allclose(radius, [8.0])
    # With the defaults (no clustering, no filter) the list is returned as it is.
    xy, radius = filter_list(grid, points, np.array([7.0, 8.0]), EnvConfig.from_kwargs())
    np.testing.assert_array_equal(xy, points)


def test_costmap_values_by_hand():
    # Robot radius 0.2 m = 2 cells; one obstacle cell at (5, 5).
    cells = np.full((11, 11), FREE, dtype=np.int8)
    cells[5, 5] = OCCUPIED
    cells[8, 1] = UNKNOWN
    grid = OccupancyGrid(cells, RES)
    points = np.array(
        [
            _xy(5, 5),  # the obstacle: 100
            _xy(5, 7),  # 2 cells from it, at the robot's radius: 99 (inscribed)
            _xy(4, 4),  # 1.41 cells: 99
            _xy(5, 8),  # 3 cells: 0
            _xy(6, 7),  # 1² + 2² = 5 > 2²: 0
            _xy(8, 1),  # unknown, far from the obstacle: 0
            [-0.05, 0.5],  # off the map: 100, as Placed's gridValue past the data
        ]
    )
    np.testing.assert_array_equal(costmap_value(grid, points, 0.2), [100, 99, 99, 0, 0, 0, 100])
    cfg = EnvConfig.from_kwargs(frontier_costmap_threshold=70, robot_radius_m=0.2)
    xy, _ = filter_list(grid, points, np.zeros(len(points)), cfg)
    np.testing.assert_allclose(xy, points[[3, 4, 5]])


def test_the_filter_clusters_first_and_keeps_a_centres_largest_radius():
    # Four points, two groups 5 m apart on a free map with unknown all round (no test drops
    # them): the centres (1.5, 1.0) and (6.5, 1.0) by intensity, then by x, largest first.
    cells = np.full((40, 100), UNKNOWN, dtype=np.int8)
    grid = OccupancyGrid(cells, RES)
    points = np.array([[1.0, 1.0], [2.0, 1.0], [6.0, 1.0], [7.0, 1.0]])
    cfg = EnvConfig.from_kwargs(frontier_cluster_bandwidth_m=1.5)
    xy, radius = filter_list(grid, points, np.array([3.0, 9.0, 0.0, 5.0]), cfg)
    np.testing.assert_allclose(xy, [[6.5, 1.0], [1.5, 1.0]])
    np.testing.assert_allclose(radius, [5.0, 9.0])


def test_exact_merge_removes_exact_duplicates_only_and_keeps_near_points():
    # robot_0: (1, 1), (2, 2); robot_1: (1, 1) exactly, and (2.001, 2), 1 mm from (2, 2).
    lists = [np.array([[1.0, 1.0], [2.0, 2.0]]), np.array([[1.0, 1.0], [2.001, 2.0]])]
    radii = [np.zeros(2), np.zeros(2)]
    exact = candidate_table(
        lists, radii, [], EnvConfig.from_kwargs(candidate_merge="exact", blacklist_radius_m=0.0)
    )
    # Three rows by x: (1, 1) seen by both, (2, 2) by robot_0, (2.001, 2) by robot_1.
    np.testing.assert_allclose(exact.xy_m, [[1.0, 1.0], [2.0, 2.0], [2.001, 2.0]])
    np.testing.assert_array_equal(exact.seen_by, [[True, True], [True, False], [False, True]])
    # The radius merge (0.5 m) makes the near pair one row: two rows.
    near = candidate_table(lists, radii, [], EnvConfig.from_kwargs(blacklist_radius_m=0.0))
    np.testing.assert_allclose(near.xy_m, [[1.0, 1.0], [2.0, 2.0]])
    np.testing.assert_array_equal(near.seen_by, [[True, True], [True, True]])


def test_exact_merge_keeps_the_tables_order_and_cap():
    # Larger radius first: robot_1's (5, 5) with radius 9 leads; then by x. Cap 2 rows with
    # 2 robots: one reserved for each: robot_1's (5, 5), robot_0's (0, 0).
    lists = [np.array([[0.0, 0.0], [3.0, 0.0]]), np.array([[5.0, 5.0]])]
    radii = [np.array([1.0, 1.0]), np.array([9.0])]
    table = candidate_table(
        lists,
        radii,
        [],
        EnvConfig.from_kwargs(candidate_merge="exact", blacklist_radius_m=0.0, max_candidates=2),
    )
    np.testing.assert_allclose(table.xy_m, [[5.0, 5.0], [0.0, 0.0]])
    np.testing.assert_allclose(table.radius_px, [9.0, 1.0])


def test_the_pipeline_settings_are_checked():
    with pytest.raises(ConfigError, match="candidate_merge"):
        EnvConfig.from_kwargs(candidate_merge="nearest")
    with pytest.raises(ConfigError, match="frontier_costmap_threshold"):
        EnvConfig.from_kwargs(frontier_costmap_threshold=101)
