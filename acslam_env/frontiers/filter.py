"""Keeping a frontier point while it is one: rrt_exploration's filter node drops points that
later maps show to be explored; here a point stays while its cell is UNKNOWN and borders a
FREE cell of the current map."""

from __future__ import annotations

import numpy as np

from acslam_env.world.grid import FREE, UNKNOWN, OccupancyGrid


def still_frontier(grid: OccupancyGrid, xy_m: np.ndarray, radius_cells: int = 1) -> np.ndarray:
    """(K,) bool: the point's cell is UNKNOWN with a FREE cell within ``radius_cells`` (square)."""
    xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    if len(xy_m) == 0:
        return np.zeros(0, dtype=bool)
    rc = grid.world_to_cell(xy_m)
    keep = grid.contains(rc)
    keep[keep] = grid.cells[rc[keep, 0], rc[keep, 1]] == UNKNOWN
    rows, cols = grid.shape
    near_free = np.zeros(len(rc), dtype=bool)
    for dr in range(-radius_cells, radius_cells + 1):
        for dc in range(-radius_cells, radius_cells + 1):
            r, c = rc[:, 0] + dr, rc[:, 1] + dc
            inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
            near_free[inside] |= grid.cells[r[inside], c[inside]] == FREE
    return keep & near_free
