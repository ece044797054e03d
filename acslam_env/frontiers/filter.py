"""Filters of frontier points on a map.

- ``still_frontier``: rrt_exploration's filter node drops points that later maps show to be
  explored; here a point stays while its cell is UNKNOWN and borders a FREE cell.
- ``unknown_fraction``: the share of UNKNOWN cells in a discretised circle around a point, the
  quantity Ahmed et al. (MFI 2024) compare with PER_UNK within the radius RAD;
  ``occupied_fraction``, the OCCUPIED share of the same disc (Placed's hallucinated loop
  closures need more than 3 % of it).
- ``unknown_area_m2`` and ``on_costmap_obstacle``: the two tests of Placed's filter node
  (``filter.py`` of JulioPlaced/active_graph_slam), which drops a cluster centre with less than
  0.45 m² of unknown within 1 m of it on the robot's map, or on a cell of the robot's costmap
  whose value is >= 70.
"""

from __future__ import annotations

import numpy as np

from acslam_env.world.grid import (
    FREE,
    OCCUPIED,
    RADIUS_EPS_CELLS,
    UNKNOWN,
    OccupancyGrid,
    disc_offsets,
)

# The costmap values of ``costmap_value``, as costmap_2d publishes its costs (0-100).
COSTMAP_LETHAL = 100  # an obstacle cell
COSTMAP_INSCRIBED = 99  # a cell whose centre lies within the robot's radius of an obstacle
COSTMAP_FREE = 0  # every other cell, unknown ones too (track_unknown_space: false)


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
    return (_disc_values(grid, xy_m, radius_m) == UNKNOWN).mean(axis=1)


def occupied_fraction(grid: OccupancyGrid, xy_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(K,) share of OCCUPIED cells in the disc of ``unknown_fraction`` (cells outside the grid
    count as UNKNOWN, so not as occupied): the ``LC_gain`` of Placed's ``cellInformation``,
    the share of cells at 100 within the radius (a disc of cells counted the same way)."""
    return (_disc_values(grid, xy_m, radius_m) == OCCUPIED).mean(axis=1)


def unknown_and_occupied_fractions(
    grid: OccupancyGrid, xy_m: np.ndarray, radius_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(``unknown_fraction``, ``occupied_fraction``) of the points, from one pass over their
    discs (what Placed's ``cellInformation`` returns)."""
    values = _disc_values(grid, xy_m, radius_m)
    return (values == UNKNOWN).mean(axis=1), (values == OCCUPIED).mean(axis=1)


def _disc_values(grid: OccupancyGrid, xy_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(K, D) the cells of the disc around each point (UNKNOWN off the grid)."""
    offsets = disc_offsets(radius_m, cell_size=grid.resolution_m)
    rc = grid.world_to_cell(np.asarray(xy_m, dtype=np.float64)).reshape(-1, 1, 2) + offsets
    inside = grid.contains(rc)
    values = np.full(rc.shape[:2], UNKNOWN, dtype=np.int8)
    values[inside] = grid.cells[rc[..., 0][inside], rc[..., 1][inside]]
    return values


def _inscribed_offsets(radius_m: float, resolution_m: float) -> np.ndarray:
    """(D, 2) (row, col) offsets of the cells whose centres lie within ``radius_m`` of the
    centre cell's (inclusive, with the tolerance of ``RADIUS_EPS_CELLS``)."""
    return disc_offsets(radius_m / resolution_m + RADIUS_EPS_CELLS)


def unknown_area_m2(grid: OccupancyGrid, xy_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(K,) area [m²] of the UNKNOWN cells whose centres lie within ``radius_m`` of each point's
    cell centre: their count times the cell area, as the information gain of rrt_exploration
    and of Placed's filter (``informationGain``), a disc of radius r inside a square loop.
    Cells outside the grid are not counted (a ROS map has no cells there)."""
    xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    offsets = _inscribed_offsets(radius_m, grid.resolution_m)
    rc = grid.world_to_cell(xy_m).reshape(-1, 1, 2) + offsets
    inside = grid.contains(rc)
    unknown = np.zeros(rc.shape[:2], dtype=bool)
    unknown[inside] = grid.cells[rc[..., 0][inside], rc[..., 1][inside]] == UNKNOWN
    return unknown.sum(axis=1) * grid.resolution_m**2


def costmap_value(grid: OccupancyGrid, xy_m: np.ndarray, robot_radius_m: float) -> np.ndarray:
    """(K,) int the robot's costmap at each point, on costmap_2d's published scale (0-100):
    ``COSTMAP_LETHAL`` (100) on an obstacle cell of ``grid`` (or off the grid, as Placed's
    ``gridValue`` reads 100 past the map's end), ``COSTMAP_INSCRIBED`` (99) on a cell whose centre
    lies within ``robot_radius_m`` of an obstacle cell's centre (the cells this env's planner
    inflates to impassable), ``COSTMAP_FREE`` (0) elsewhere, unknown cells included.

    ROS's inflation layer adds an exponential fall-off beyond the inscribed radius; with
    Placed's ``cost_scaling_factor`` of 10 a published 70 lies about 3 cm beyond it, so the
    cells at >= 70 are, to within a cell, the obstacles and their inscribed disc: what
    ``costmap_value(...) >= 70`` selects here. Any threshold in [1, 99] selects the same cells.
    """
    xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    offsets = _inscribed_offsets(robot_radius_m, grid.resolution_m)
    cell = grid.world_to_cell(xy_m)
    rc = cell.reshape(-1, 1, 2) + offsets
    inside = grid.contains(rc)
    obstacle = np.zeros(rc.shape[:2], dtype=bool)
    values = grid.cells[rc[..., 0][inside], rc[..., 1][inside]]
    obstacle[inside] = (values != FREE) & (values != UNKNOWN)
    value = np.where(obstacle.any(axis=1), COSTMAP_INSCRIBED, COSTMAP_FREE)
    on_grid = grid.contains(cell)
    centre = np.full(len(cell), OCCUPIED, dtype=grid.cells.dtype)
    centre[on_grid] = grid.cells[cell[on_grid, 0], cell[on_grid, 1]]
    lethal = ~on_grid | ((centre != FREE) & (centre != UNKNOWN))
    return np.where(lethal, COSTMAP_LETHAL, value).astype(np.int64)
