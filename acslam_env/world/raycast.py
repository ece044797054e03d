"""The grid cell walk: every cell a ray crosses, in the order it crosses them.

J. Amanatides and A. Woo, "A Fast Voxel Traversal Algorithm for Ray Tracing", Eurographics 1987.
In cell units (x along the columns, y along the rows; cell (row j, column i) is the square
[i, i + 1) x [j, j + 1)), a ray is p(t) = (x0, y0) + t (dx, dy), t >= 0. The walk starts in the
cell holding (x0, y0) and keeps, with the paper's symbols:

- ``x, y``: the current cell's column and row;
- ``step_x, step_y``: +1 or -1, the sign of dx and dy (-1 where it is 0);
- ``t_max_x``: the t at which the ray crosses the next vertical cell boundary (into the next
  column), ``t_max_y`` the next horizontal one (1e30 when the ray never does);
- ``t_delta_x = 1 / |dx|``: the t between two vertical boundaries, ``t_delta_y`` between two
  horizontal ones.

Each step enters the neighbour across the nearer boundary, at t = min(t_max_x, t_max_y); where
both are equally near (the ray passes exactly through a corner) it steps along y. The unit of t
is the caller's: with (dx, dy) a unit vector t is the distance travelled [cells]; with (dx, dy)
the whole segment, t = 1 is its end.

The walk is a small state (:class:`CellWalk`) that :func:`next_cell` advances, so each user stops
where it must: the lidar at the first wall, the map update at the beam's end, the RRT's obstacle
check at the first cell that is not free. numba inlines the two functions into its callers'
loops. They know nothing of a grid: what lies in a cell, and whether it is on the map, is the
caller's business.

numba's cache does not see a change to this file from a cached caller in another file: after
editing it, clear the ``__pycache__`` folders (or touch the callers) before trusting a run.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["CellWalk", "next_cell", "segment_cells", "segment_walk", "start_walk", "t_exit"]

_NEVER = 1e30  # t_max / t_delta of an axis the ray does not move along


class CellWalk(NamedTuple):
    """Where a walk stands: the current cell and the next boundaries (see the module doc)."""

    x: int
    y: int
    step_x: int
    step_y: int
    t_max_x: float
    t_max_y: float
    t_delta_x: float
    t_delta_y: float


@njit(cache=True)
def _axis(p, cell, d):
    """Along one axis, from coordinate ``p`` in ``cell`` moving ``d`` per unit t: (the t of the
    next cell boundary, the t between two boundaries); never (1e30) when d = 0."""
    if d == 0.0:
        return _NEVER, _NEVER
    return ((cell + 1.0 if d > 0 else float(cell)) - p) / d, abs(1.0 / d)


@njit(cache=True)
def start_walk(x0, y0, dx, dy):
    """The walk of the ray (x0, y0) + t (dx, dy) [cells], standing in the cell of (x0, y0)."""
    x = int(np.floor(x0))
    y = int(np.floor(y0))
    t_max_x, t_delta_x = _axis(x0, x, dx)
    t_max_y, t_delta_y = _axis(y0, y, dy)
    return CellWalk(
        x, y, 1 if dx > 0 else -1, 1 if dy > 0 else -1, t_max_x, t_max_y, t_delta_x, t_delta_y
    )


@njit(cache=True)
def next_cell(walk):
    """One step: (the walk in the next cell, the t at which the ray entered it)."""
    if walk.t_max_x < walk.t_max_y:
        return CellWalk(
            walk.x + walk.step_x,
            walk.y,
            walk.step_x,
            walk.step_y,
            walk.t_max_x + walk.t_delta_x,
            walk.t_max_y,
            walk.t_delta_x,
            walk.t_delta_y,
        ), walk.t_max_x
    return CellWalk(
        walk.x,
        walk.y + walk.step_y,
        walk.step_x,
        walk.step_y,
        walk.t_max_x,
        walk.t_max_y + walk.t_delta_y,
        walk.t_delta_x,
        walk.t_delta_y,
    ), walk.t_max_y


@njit(cache=True)
def t_exit(walk):
    """The t at which the ray leaves the current cell."""
    return min(walk.t_max_x, walk.t_max_y)


@njit(cache=True)
def segment_walk(x0, y0, dx, dy):
    """The walk of the segment from (x0, y0) to (x0 + dx, y0 + dy) [cells] (t = 1 at its end),
    and the number of steps to its end cell: |Δcolumn| + |Δrow|.

    Stop after that many steps, or at a step entered at t > 1: where the segment ends exactly on
    a cell boundary, rounding can put the last crossing a hair past its end.
    """
    walk = start_walk(x0, y0, dx, dy)
    steps = abs(int(np.floor(x0 + dx)) - walk.x) + abs(int(np.floor(y0 + dy)) - walk.y)
    return walk, steps


@njit(cache=True)
def _segment_cells(x0, y0, dx, dy):
    walk, steps = segment_walk(x0, y0, dx, dy)
    cells = np.empty((steps + 1, 2), np.int64)
    cells[0, 0] = walk.y
    cells[0, 1] = walk.x
    n = 1
    for _ in range(steps):
        walk, t_enter = next_cell(walk)
        if t_enter > 1.0:
            break
        cells[n, 0] = walk.y
        cells[n, 1] = walk.x
        n += 1
    return cells[:n]


def segment_cells(from_xy: tuple[float, float], to_xy: tuple[float, float]) -> np.ndarray:
    """Every cell the segment between two points [cells] crosses, in order, both ends' cells
    included.

    Args:
        from_xy, to_xy: the segment's ends (x = column, y = row) in cell units.

    Returns:
        int64 (n, 2) (row, column) cells, each an edge-neighbour of the one before;
        n = 1 + |Δcolumn| + |Δrow| of the ends' cells (one fewer where the end lies exactly on a
        cell boundary and rounding puts that crossing past it, see :func:`segment_walk`).
    """
    x0, y0 = float(from_xy[0]), float(from_xy[1])
    return _segment_cells(x0, y0, float(to_xy[0]) - x0, float(to_xy[1]) - y0)
