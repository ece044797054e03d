"""Coarse-to-fine planning (acslam_env.planning.coarse): pooling, coarse lengths, walls and
doors, the coarse path drawn on the fine grid. Values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acslam_env import planning
from acslam_env.planning import coarse_cells, pool_cost, refine_path
from acslam_env.world.grid import FREE, OCCUPIED

INF = np.inf
RES_M = 0.05
INFLATION_M = 0.25  # the navigator's: robot radius 0.2 m + 0.05 m margin


def test_pool_cost_is_the_dearest_passable_cell_of_each_block():
    cost = np.array(
        [
            [1, 1, 2, INF, INF, INF],
            [1, 5, 1, 1, INF, INF],
            [INF, INF, 1, 1, 3, 1],
            [INF, INF, 1, 1, 1, 1],
        ],
        dtype=np.float32,
    )
    expected = np.array([[5, 2, INF], [INF, 1, 3]], dtype=np.float32)
    np.testing.assert_array_equal(pool_cost(cost, 2), expected)
    # A grid that is not a multiple of the factor: the last blocks are partial.
    odd = np.ones((5, 5), np.float32)
    odd[4, 4] = 7.0
    odd[0:4, 4] = INF
    np.testing.assert_array_equal(pool_cost(odd, 2), [[1, 1, INF], [1, 1, INF], [1, 1, 7]])
    np.testing.assert_array_equal(pool_cost(cost, 1), cost)  # factor 1: the grid itself
    with pytest.raises(ValueError, match="factor"):
        pool_cost(cost, 0)


def test_coarse_cells_hold_their_fine_cells():
    cells = np.array([[0, 0], [3, 4], [4, 3], [7, 8], [-1, 0], [-(1 << 40), 5]])
    np.testing.assert_array_equal(
        coarse_cells(cells, 4), [[0, 0], [0, 1], [1, 0], [1, 2], [-1, 0], [-(1 << 38), 1]]
    )


def test_straight_corridor_length_is_cells_times_the_coarse_resolution():
    # 8 x 40 free cells at 0.05 m, pooled by 4: a 2 x 10 grid of 0.2 m cells.
    coarse = pool_cost(np.ones((8, 40), np.float32), 4)
    assert coarse.shape == (2, 10)
    goals = coarse_cells(np.array([[2, 38], [5, 21], [1, 2]]), 4)  # blocks (0, 9), (1, 5), (0, 0)
    lengths, reached, _, _ = planning.path_lengths_m(coarse, (0, 0), goals, 4 * RES_M, 0)
    # 9 straight steps; 1 diagonal and 4 straight; the start's own block.
    np.testing.assert_allclose(lengths, [9 * 0.2, (4 + math.sqrt(2)) * 0.2, 0.0])
    np.testing.assert_array_equal(reached, [[0, 9], [1, 5], [0, 0]])


def _walled_cost(wall_col: int, gap_rows: range = range(0)) -> np.ndarray:
    """40 x 40 free cells with a wall one cell thick down column ``wall_col`` (open at
    ``gap_rows``), inflated as the navigator inflates."""
    cells = np.full((40, 40), FREE, np.int8)
    cells[:, wall_col] = OCCUPIED
    cells[list(gap_rows), wall_col] = FREE
    return planning.traversal_cost(cells, INFLATION_M, RES_M)


@pytest.mark.parametrize("wall_col", [18, 19, 20, 21])  # every alignment with the 4-cell blocks
def test_a_wall_one_fine_cell_thick_blocks_the_coarse_search(wall_col):
    coarse = pool_cost(_walled_cost(wall_col), 4)
    lengths, *_ = planning.path_lengths_m(coarse, (5, 1), np.array([[5, 8], [2, 3]]), 0.2, 0)
    assert math.isinf(lengths[0]) and math.isfinite(lengths[1])


def test_a_diagonal_wall_one_fine_cell_thick_blocks_the_coarse_search():
    cells = np.full((40, 40), FREE, np.int8)
    idx = np.arange(40)
    cells[idx, idx] = OCCUPIED  # an 8-connected diagonal line
    coarse = pool_cost(planning.traversal_cost(cells, INFLATION_M, RES_M), 4)
    lengths, *_ = planning.path_lengths_m(coarse, (8, 1), np.array([[1, 8]]), 0.2, 0)
    assert math.isinf(lengths[0])


@pytest.mark.parametrize("wall_col", [18, 19, 20, 21])
def test_a_door_the_fine_grid_leaves_open_stays_open(wall_col):
    # A 13-cell (0.65 m) door: after the 5-cell inflation its passable corridor is 3 cells wide
    # (rows 19..21 of the wall column), narrower than a 4-cell block: it would close if a
    # coarse cell needed every fine cell passable.
    cost = _walled_cost(wall_col, range(14, 27))
    assert np.isfinite(cost[19:22, wall_col]).all() and not np.isfinite(cost[18, wall_col])
    fine, *_ = planning.path_lengths_m(cost, (20, 2), np.array([[20, 37]]), RES_M, 0)
    assert math.isfinite(fine[0])
    coarse, *_ = planning.path_lengths_m(pool_cost(cost, 4), (5, 0), np.array([[5, 9]]), 0.2, 0)
    assert math.isfinite(coarse[0])
    # With every fine cell required, the door closes.
    every = np.where(np.isfinite(cost), cost, -1).reshape(10, 4, 10, 4).min(axis=(1, 3))
    closed, *_ = planning.path_lengths_m(
        np.where(every < 0, INF, 1.0), (5, 0), np.array([[5, 9]]), 0.2, 0
    )
    assert math.isinf(closed[0])


@pytest.mark.parametrize("seed", range(4))
def test_whatever_the_fine_search_reaches_the_coarse_search_reaches(seed):
    rng = np.random.default_rng(seed)
    cost = np.where(rng.random((37, 45)) < 0.45, INF, rng.uniform(1, 3, (37, 45)))
    start = (18, 22)
    for factor in (2, 3, 4):
        fine, _ = planning.dijkstra(cost, start)
        coarse, _ = planning.dijkstra(pool_cost(cost, factor), (18 // factor, 22 // factor))
        rows, cols = np.nonzero(np.isfinite(fine))
        assert np.isfinite(coarse[rows // factor, cols // factor]).all(), factor


def test_refine_path_joins_block_centres_from_the_fine_start():
    path = refine_path(np.array([[0, 0], [0, 1], [1, 2]]), 4, (1, 1), (100, 100))
    # Centres (2, 6) and (6, 10); straight runs from (1, 1) to the first, then to the second.
    np.testing.assert_array_equal(
        path, [[1, 1], [1, 2], [1, 3], [2, 4], [2, 5], [2, 6], [3, 7], [4, 8], [5, 9], [6, 10]]
    )
    # A partial last block: its centre (2, 6) is clipped into the (2, 6) grid, to (1, 5).
    np.testing.assert_array_equal(
        refine_path(np.array([[0, 0], [0, 1]]), 4, (0, 0), (2, 6)),
        [[0, 0], [0, 1], [0, 2], [1, 3], [1, 4], [1, 5]],
    )
    # The start's block alone: the start; no path: none.
    np.testing.assert_array_equal(refine_path(np.array([[0, 0]]), 4, (3, 2), (8, 8)), [[3, 2]])
    assert refine_path(np.zeros((0, 2)), 4, (0, 0), (8, 8)).shape == (0, 2)
