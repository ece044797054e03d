"""Filters of frontier points on a map.

- ``still_frontier``: rrt_exploration's filter node drops points that later maps show to be
  explored; here a point stays while its cell is UNKNOWN and borders a FREE cell.
- ``unknown_fraction``: the share of UNKNOWN cells in a discretised circle around a point, the
  quantity Ahmed et al. (MFI 2024) compare with PER_UNK within the radius RAD.
"""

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


def unknown_fraction(grid: OccupancyGrid, xy_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(K,) share of UNKNOWN cells among the cells whose centres lie within ``radius_m`` of each
    point's cell centre (cells outside the grid count as UNKNOWN)."""
    r = int(np.ceil(radius_m / grid.resolution_m))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = (dx**2 + dy**2) * grid.resolution_m**2 <= radius_m**2
    offsets = np.stack([dy[disc], dx[disc]], axis=1)
    rc = grid.world_to_cell(np.asarray(xy_m, dtype=np.float64)).reshape(-1, 1, 2) + offsets
    inside = grid.contains(rc)
    values = np.full(rc.shape[:2], UNKNOWN, dtype=np.int8)
    values[inside] = grid.cells[rc[..., 0][inside], rc[..., 1][inside]]
    return (values == UNKNOWN).mean(axis=1)
