"""Coarse-to-fine planning: the cost map pooled onto a coarser grid, where one cheap search ranks
many goals, and a coarse path drawn back onto the fine grid.

Hierarchical path planning in its simplest form, a uniform coarse grid over the fine one (as in
Botea, Müller & Schaeffer, "Near optimal hierarchical path-finding", J. Game Development 2004,
with the abstraction a grid of square blocks): the frontier goals are ranked on the coarse grid,
and only the chosen goal's path is searched at full resolution (an A* search,
:func:`acslam_env.planning.paths.path_lengths_m` with one goal).

Pooling (:func:`pool_cost`): a coarse cell is the block of ``factor`` x ``factor`` fine cells
whose corner is at ``factor`` times its index. It is passable when *any* of its fine cells is,
and then costs as much as its *dearest passable* fine cell. Any passable cell, not every one, so
that a door the inflated fine grid leaves open stays open: every fine step joins two cells of
the same or of 8-adjacent blocks, and a fine diagonal step that squeezes past a corner passes a
passable cell lying in one of the two blocks the coarse step squeezes between, so whatever the
fine search reaches the coarse one reaches too (pooling every cell would close a door whose
passable corridor, after inflation, is narrower than 2 x factor - 1 cells: most doors, at 0.2 m
and a 0.25 m inflation). Walls still block because the pooled grid is the *inflated* one: a wall
one cell thick is a band of 2 x inflation + 1 impassable cells, and when that is wider than two
blocks on the diagonal ((2 x factor - 1) x sqrt 2 cells: 0.2 m blocks on a 0.05 m grid need an
inflation of at least 0.25 m) no two adjacent blocks hold passable cells on its two sides. A
coarse path that does cross an obstacle (a thinner inflation, a gap that closes at full
resolution) is caught by the fine search of the chosen goal.

Cells are ``(row, col)`` with row = y, row 0 the lowest y (see :mod:`acslam_env.world.grid`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["coarse_cells", "pool_cost", "refine_path"]


def pool_cost(cost: np.ndarray, factor: int) -> np.ndarray:
    """The cost map pooled onto blocks of ``factor`` x ``factor`` cells.

    Args:
        cost: (H, W) per-cell cost, >= 0, ``np.inf`` impassable
            (:func:`~acslam_env.planning.costmap.traversal_cost`).
        factor: fine cells per coarse cell side, >= 1. The last row and column of blocks may be
            partial (the grid is not a multiple of ``factor``).

    Returns:
        float32 (ceil(H / factor), ceil(W / factor)): the largest finite cost of each block,
        ``np.inf`` where every cell of the block is impassable.
    """
    cost = np.asarray(cost, dtype=np.float32)
    if cost.ndim != 2:
        raise ValueError(f"cost must be a 2-D array, got shape {cost.shape}")
    if int(factor) != factor or factor < 1:
        raise ValueError(f"factor must be an integer >= 1, got {factor}")
    return _pool_max(np.ascontiguousarray(cost), np.int64(factor))


def coarse_cells(cells_rc: np.ndarray, factor: int) -> np.ndarray:
    """int64 (..., 2) the coarse cell (block) that holds each fine cell (..., 2) (row, col);
    a cell off the fine grid maps to a block off the coarse grid."""
    return np.floor_divide(np.asarray(cells_rc, dtype=np.int64), int(factor))


def refine_path(
    coarse_path_rc: np.ndarray, factor: int, start_rc: tuple[int, int], shape: tuple[int, int]
) -> np.ndarray:
    """A coarse path drawn on the fine grid: from the fine ``start_rc`` through the centre cell of
    each later block of the path, consecutive cells joined by straight 8-connected runs.

    Args:
        coarse_path_rc: (N, 2) coarse cells from the block of ``start_rc`` on, consecutive ones
            8-neighbours (:func:`~acslam_env.planning.paths.extract_path` on the coarse search).
        factor: fine cells per coarse cell side, >= 1.
        start_rc: the fine cell the path starts in.
        shape: (H, W) of the fine grid (a partial last block's centre is clipped into it).

    Returns:
        int64 (P, 2) fine (row, col) cells, consecutive cells 8-neighbours, the first
        ``start_rc``; (0, 2) for an empty coarse path. Its length in cells is the coarse path's
        times ``factor``, but for the first run (from the start, not from its block's centre).
    """
    path = np.asarray(coarse_path_rc, dtype=np.int64).reshape(-1, 2)
    if len(path) == 0:
        return np.zeros((0, 2), np.int64)
    f = int(factor)
    centres = np.minimum(path[1:] * f + f // 2, np.asarray(shape, dtype=np.int64) - 1)
    points = np.concatenate([np.asarray(start_rc, dtype=np.int64).reshape(1, 2), centres])
    # Run i goes from points[i] to points[i + 1] in n_i = max(|dr|, |dc|) steps; step j of it
    # (1..n_i) is points[i] + rint(d_i * j / n_i).
    d = np.diff(points, axis=0)
    n = np.abs(d).max(axis=1)
    keep = n > 0
    d, n, origin = d[keep], n[keep], points[:-1][keep]
    run = np.repeat(np.arange(len(n)), n)
    j = np.arange(len(run)) - np.repeat(np.cumsum(n) - n, n) + 1
    steps = origin[run] + np.rint(d[run] * (j / n[run])[:, None]).astype(np.int64)
    return np.concatenate([points[:1], steps])


@njit(cache=True)
def _pool_max(cost, factor):  # pragma: no cover - compiled
    """:func:`pool_cost`'s blocks: the largest finite cost of each, inf when it has none."""
    H, W = cost.shape
    Hc = (H + factor - 1) // factor
    Wc = (W + factor - 1) // factor
    pooled = np.full((Hc, Wc), -1.0, np.float32)  # below every cost (costs are >= 0)
    for r in range(H):
        row = pooled[r // factor]
        for c in range(W):
            v = cost[r, c]
            if v < np.inf and v > row[c // factor]:
                row[c // factor] = v
    for i in range(Hc):
        for j in range(Wc):
            if pooled[i, j] < 0:
                pooled[i, j] = np.inf
    return pooled
