"""Grid path planning on a robot's own occupancy map: inflated costs, 8-connected Dijkstra.

The planner of the frontier-based exploration literature (Yamauchi, "A frontier-based approach for
autonomous exploration", CIRA 1997), as the Placed & Castellanos (IROS 2021) pipeline uses it to
reach and to rank frontier goals: obstacles are inflated by the robot's radius, unknown space is
passable at a cost, and one Dijkstra search (Dijkstra, "A note on two problems in connexion with
graphs", Numerische Mathematik 1959) from the robot's cell gives the path length to every goal.

Conventions:

- Cells are ``(row, col)`` with row = y, row 0 the lowest y (see :mod:`acslam_env.world.grid`);
  flat indices are ``row * W + col``.
- Costs are per cell, dimensionless: 1.0 for a free cell, ``unknown_cost`` for an unknown cell,
  ``np.inf`` for an impassable one. A step between two 8-neighbours costs its length in cells
  (1 or sqrt 2) times the mean of the two cells' costs, so ``dist`` is in *weighted cells*: a path
  over free cells has a cost equal to its length in cells.
- ``cost`` / ``dist`` is what a coordinator *chooses* by; ``length_m`` (the geometric length of the
  same path, steps counted as 1 or sqrt 2 times the resolution, [m]) is what it *reports*.
- A diagonal step is forbidden when both cells it squeezes between are impassable (no corner
  cutting).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import cv2
import numpy as np
from numba import njit

from acslam_env.errors import ConfigError
from acslam_env.world.distance import squared_distance_cells
from acslam_env.world.grid import FREE, UNKNOWN, cell_to_world

__all__ = [
    "PathLengths",
    "SearchTree",
    "dijkstra",
    "escape_start",
    "extract_path",
    "inflation_offsets",
    "path_is_blocked",
    "path_lengths_from_tree",
    "path_lengths_m",
    "path_meets_inflation",
    "path_to_waypoints_m",
    "search_tree",
    "traversal_cost",
    "traversal_influence_cells",
    "updated_traversal_cost",
]

# Tolerance [cells] on the inflation radius, so a cell at exactly ``robot_radius`` is blocked
# despite the rounding of ``robot_radius_m / resolution_m``.
_RADIUS_EPS_CELLS = 1e-4


# ---------------------------------------------------------------------------------------------
# Costs
# ---------------------------------------------------------------------------------------------


def traversal_cost(
    cells: np.ndarray,
    robot_radius_m: float,
    resolution_m: float,
    unknown_cost: float = 2.0,
    clearance_m: float = 0.0,
    clearance_cost: float = 0.0,
) -> np.ndarray:
    """Per-cell traversal cost of a map, with obstacles inflated by the robot's radius.

    Like the inflation layer of a ROS costmap, cells within ``clearance_m`` beyond the inflated
    radius cost extra, falling linearly from ``1 + clearance_cost`` at the radius to 1, so paths
    keep off the walls where there is room and a small tracking error does not scrape them.

    Args:
        cells: int8 (H, W) map, values FREE / OCCUPIED / UNKNOWN. Any other value is treated as an
            obstacle (conservatively, as the OpenCV frontier detector does).
        robot_radius_m: robot radius [m], >= 0. A cell whose centre lies within this distance of
            the centre of an obstacle cell is impassable (exact Euclidean distance transform, in
            integers: the result depends only on the values of ``cells``, never on the memory
            layout, the thread count or the CPU).
        resolution_m: side of one cell [m], > 0.
        unknown_cost: cost of an unknown cell [-], > 0; ``np.inf`` makes unknown space impassable.
        clearance_m: width of the soft band beyond the radius [m], >= 0.
        clearance_cost: extra cost at the inner edge of that band [-], >= 0.

    Returns:
        float32 (H, W): ``np.inf`` for obstacles and their inflation, 1.0 for free cells,
        ``unknown_cost`` for unknown cells.
    """
    cells = np.asarray(cells)
    if cells.ndim != 2:
        raise ValueError(f"cells must be a 2-D array, got shape {cells.shape}")
    if not robot_radius_m >= 0:
        raise ConfigError(f"robot_radius_m must be >= 0, got {robot_radius_m}")
    if not resolution_m > 0:
        raise ConfigError(f"resolution_m must be > 0, got {resolution_m}")
    if not unknown_cost > 0:
        raise ConfigError(f"unknown_cost must be > 0 (inf allowed), got {unknown_cost}")

    unknown = cells == UNKNOWN
    obstacle = ~unknown & (cells != FREE)
    cost = np.where(unknown, np.float32(unknown_cost), np.float32(1.0)).astype(np.float32)
    if obstacle.any():
        radius_cells = robot_radius_m / resolution_m
        band_cells = clearance_m / resolution_m if clearance_m > 0 and clearance_cost > 0 else 0.0
        # Exact squared distances [cells²] to the nearest obstacle cell, wanted only up to a
        # cell beyond the band: integers, so the costs (and the path ties they decide) do not
        # depend on the memory layout or the thread count, as cv2.distanceTransform's did.
        limit = traversal_influence_cells(robot_radius_m, resolution_m, clearance_m,
                                          clearance_cost)
        sq_cells = squared_distance_cells(obstacle, limit)
        _inflate(cost, sq_cells, np.float32(radius_cells),
                 np.float32(radius_cells + _RADIUS_EPS_CELLS), np.float32(band_cells),
                 np.float32(clearance_cost))
    return cost


def traversal_influence_cells(robot_radius_m: float, resolution_m: float, clearance_m: float = 0.0,
                              clearance_cost: float = 0.0) -> int:
    """How far [cells] an obstacle reaches in :func:`traversal_cost`: a cell's cost depends only
    on its own value and on the cells nearer than this (Euclidean, centre to centre), so a
    change of one cell changes no cost this far from it or farther."""
    radius_cells = robot_radius_m / resolution_m
    band_cells = clearance_m / resolution_m if clearance_m > 0 and clearance_cost > 0 else 0.0
    return int(np.floor(radius_cells + _RADIUS_EPS_CELLS + band_cells)) + 2


UPDATE_TILE_CELLS = 16  # side of the tiles the changed cells are grouped by into windows
UPDATE_FULL_SHARE = 0.7  # recompute everything when the windows would read more of the grid


def updated_traversal_cost(
    cells: np.ndarray,
    previous_cells: np.ndarray,
    previous_cost: np.ndarray,
    robot_radius_m: float,
    resolution_m: float,
    unknown_cost: float = 2.0,
    clearance_m: float = 0.0,
    clearance_cost: float = 0.0,
    previous_offset_rc: tuple[int, int] = (0, 0),
) -> np.ndarray:
    """:func:`traversal_cost` of ``cells``, bit for bit, from the costs of an earlier grid.

    Only the costs a changed cell can reach (:func:`traversal_influence_cells`) are
    recomputed, each window from the cells within that reach of it; the others are copied from
    ``previous_cost``. The windows are boxes of ``UPDATE_TILE_CELLS`` tiles around the changed
    cells, split while that reads fewer cells (``_split_tiles``); when they would read more than
    ``UPDATE_FULL_SHARE`` of the grid, the whole grid is recomputed.

    Args:
        cells: int8 (H, W) map, as for :func:`traversal_cost`.
        previous_cells: (h, w) the earlier map, lying at ``previous_offset_rc`` (row, col)
            inside ``cells`` (a crop box that grew); the cells of ``cells`` outside it count as
            changed.
        previous_cost: float32 (h, w), ``traversal_cost(previous_cells, ...)`` with the same
            settings (not modified).
        robot_radius_m, resolution_m, unknown_cost, clearance_m, clearance_cost: as for
            :func:`traversal_cost`.
        previous_offset_rc: where ``previous_cells`` lies in ``cells`` [cells].

    Returns:
        float32 (H, W): equal to ``traversal_cost(cells, ...)``; ``previous_cost`` itself when
        nothing changed.

    Raises:
        ValueError: an earlier grid that does not lie inside ``cells``, or whose cost has
            another shape.
    """
    cells = np.asarray(cells)
    previous_cells = np.asarray(previous_cells)
    H, W = cells.shape
    h, w = previous_cells.shape
    r0, c0 = (int(v) for v in previous_offset_rc)
    if previous_cost.shape != (h, w):
        raise ValueError(f"previous_cost has shape {previous_cost.shape}, previous_cells {(h, w)}")
    if r0 < 0 or c0 < 0 or r0 + h > H or c0 + w > W:
        raise ValueError(f"the earlier grid ({h}, {w}) at {(r0, c0)} does not lie inside the "
                         f"grid {(H, W)}")

    def full() -> np.ndarray:
        return traversal_cost(cells, robot_radius_m, resolution_m, unknown_cost, clearance_m,
                              clearance_cost)

    if h * w == 0:
        return full()
    reach = traversal_influence_cells(robot_radius_m, resolution_m, clearance_m, clearance_cost)
    tile = UPDATE_TILE_CELLS
    dirty = _dirty_tiles(cells, previous_cells, r0, c0, tile)
    if (h, w) == (H, W) and not dirty.any():
        return previous_cost
    windows = []
    read = 0
    for a0, b0, a1, b1 in _split_tiles(dirty, 2 * reach / tile):
        # The costs that can change: the tiles, widened by the reach ...
        out = (max(a0 * tile - reach, 0), max(b0 * tile - reach, 0),
               min(a1 * tile + reach, H), min(b1 * tile + reach, W))
        # ... computed from the cells within the reach of those.
        src = (max(out[0] - reach, 0), max(out[1] - reach, 0), min(out[2] + reach, H),
               min(out[3] + reach, W))
        windows.append((out, src))
        read += (src[2] - src[0]) * (src[3] - src[1])
    if read > UPDATE_FULL_SHARE * H * W:
        return full()
    cost = np.empty((H, W), dtype=np.float32)
    cost[r0:r0 + h, c0:c0 + w] = previous_cost  # what lies outside is in a window
    for (a0, b0, a1, b1), (s0, t0, s1, t1) in windows:
        part = traversal_cost(cells[s0:s1, t0:t1], robot_radius_m, resolution_m, unknown_cost,
                              clearance_m, clearance_cost)
        cost[a0:a1, b0:b1] = part[a0 - s0:a1 - s0, b0 - t0:b1 - t0]
    return cost


def _split_tiles(dirty: np.ndarray, pad: float) -> list[tuple[int, int, int, int]]:
    """Boxes (r0, c0, r1, c1) [tiles] that cover every true tile of ``dirty``, each a tight
    box; a box is split in two (at the row or column that saves most) while the two parts,
    each widened by ``pad`` tiles on every side, cover less than it does."""
    rows = np.flatnonzero(dirty.any(axis=1))
    if not len(rows):
        return []
    cols = np.flatnonzero(dirty.any(axis=0))
    stack = [(int(rows[0]), int(cols[0]), int(rows[-1]) + 1, int(cols[-1]) + 1)]
    out: list[tuple[int, int, int, int]] = []
    while stack:
        r0, c0, r1, c1 = stack.pop()
        best = (r1 - r0 + 2 * pad) * (c1 - c0 + 2 * pad)
        parts = None
        for axis in (0, 1):
            sub = dirty[r0:r1, c0:c1] if axis == 0 else dirty[r0:r1, c0:c1].T
            cut = _best_cut(sub, pad)
            if cut is not None and cut[0] < best:
                best = cut[0]
                parts = [(a0, b0, a1, b1) if axis == 0 else (b0, a0, b1, a1)
                         for a0, b0, a1, b1 in cut[1:]]
        if parts is None:
            out.append((r0, c0, r1, c1))
        else:
            stack.extend((r0 + a0, c0 + b0, r0 + a1, c0 + b1) for a0, b0, a1, b1 in parts)
    return out


def _best_cut(sub: np.ndarray, pad: float):
    """The split of the tight box ``sub`` (n, m) between two rows whose two tight parts,
    widened by ``pad``, cover least: (their area, first box, second box) in ``sub``'s cells, or
    None for a single row."""
    n, m = sub.shape
    if n < 2:
        return None
    idx = np.arange(n)
    hit = sub.any(axis=1)
    first_col = np.where(hit, sub.argmax(axis=1), m)
    last_col = np.where(hit, m - 1 - sub[:, ::-1].argmax(axis=1), -1)
    # Rows 0..k-1 (the first part) and k..n-1 (the second) for k = 1 .. n-1.
    top_last = np.maximum.accumulate(np.where(hit, idx, -1))[:-1]
    top_c0 = np.minimum.accumulate(first_col)[:-1]
    top_c1 = np.maximum.accumulate(last_col)[:-1]
    bottom_first = np.minimum.accumulate(np.where(hit, idx, n)[::-1])[::-1][1:]
    bottom_c0 = np.minimum.accumulate(first_col[::-1])[::-1][1:]
    bottom_c1 = np.maximum.accumulate(last_col[::-1])[::-1][1:]
    total = ((top_last + 1 + 2 * pad) * (top_c1 - top_c0 + 1 + 2 * pad)
             + (n - bottom_first + 2 * pad) * (bottom_c1 - bottom_c0 + 1 + 2 * pad))
    k = int(np.argmin(total))
    return (float(total[k]),
            (0, int(top_c0[k]), int(top_last[k]) + 1, int(top_c1[k]) + 1),
            (int(bottom_first[k]), int(bottom_c0[k]), n, int(bottom_c1[k]) + 1))


def _dirty_tiles(cells: np.ndarray, previous: np.ndarray, r0: int, c0: int,
                 tile: int) -> np.ndarray:
    """bool (ceil(H / tile), ceil(W / tile)): the tiles of ``cells`` with a cell that differs
    from ``previous`` (lying at ``r0``, ``c0``) or lies outside it. ``tile``: a multiple of 8."""
    H, W = cells.shape
    h, w = previous.shape
    th, tw = -(-H // tile), -(-W // tile)
    changed = np.ones((th * tile, tw * tile), dtype=bool)
    changed[H:, :] = False
    changed[:, W:] = False
    np.not_equal(cells[r0:r0 + h, c0:c0 + w], previous, out=changed[r0:r0 + h, c0:c0 + w])
    # Eight cells a word: the test of a tile's row is one or two word compares.
    return _tiles_with_bits(changed.view(np.uint64), tile)


@njit(cache=True)
def _tiles_with_bits(words, tile):  # pragma: no cover - compiled
    """bool (rows / tile, words * 8 / tile): the tiles of a (rows, words) bitmap with a
    nonzero word."""
    rows, n = words.shape
    per = tile // 8
    dirty = np.zeros((rows // tile, n // per), np.bool_)
    for r in range(rows):
        out = dirty[r // tile]
        for k in range(n):
            if words[r, k] != 0:
                out[k // per] = True
    return dirty


@njit(cache=True)
def _inflate(cost, sq_cells, radius, blocked, band, extra):  # pragma: no cover - compiled
    """In place: inf within ``blocked`` [cells] of an obstacle; beyond, ``+ extra`` falling
    linearly to 0 from ``radius`` to ``radius + band`` (no band when ``band`` is 0).

    ``sq_cells`` is the exact squared distance [cells²]. The distance is its square root rounded
    to float32 (a correctly rounded square root: the value depends on nothing else), and the band
    is computed in float32 (every argument is float32), as numpy computed it on the float32
    output of cv2.distanceTransform: the same costs, bit for bit, where that output was exact.
    """
    zero = np.float32(0.0)
    one = np.float32(1.0)
    H, W = cost.shape
    for r in range(H):
        for c in range(W):
            d = np.float32(np.sqrt(np.float64(sq_cells[r, c])))
            if d <= blocked:
                cost[r, c] = np.inf
            elif band > zero:
                share = one - (d - radius) / band
                if share > zero:
                    cost[r, c] += extra * (share if share < one else one)


def escape_start(
    cost: np.ndarray,
    cells: np.ndarray,
    start_rc: tuple[int, int],
    radius_cells: float,
    escape_cost: float,
) -> np.ndarray:
    """``cost`` with a way out for a robot that stands where its map says it cannot.

    After a SLAM correction or a scan of a wall close by, the robot's own cell may lie in the
    inflation of an obstacle; then every path from it is blocked and it would stay idle for
    good. Like move_base's clear-costmap recovery, the inflated cells within ``radius_cells`` of
    the start that are not obstacles themselves become passable at ``escape_cost`` each, so paths
    leave the inflation by the shortest way. Nothing changes when the start cell is passable.

    Args:
        cost: (H, W) from :func:`traversal_cost`.
        cells: the int8 (H, W) map it was made from (FREE / OCCUPIED / UNKNOWN).
        start_rc: the robot's (row, col).
        radius_cells: the inflation radius [cells] (plus a cell, so the disc reaches past it).
        escape_cost: cost of each freed cell, >= 1.

    Returns:
        A new float32 (H, W) cost array, or ``cost`` itself when the start is passable.
    """
    r, c = (int(v) for v in start_rc)
    if np.isfinite(cost[r, c]):
        return cost
    g = int(np.ceil(radius_cells))
    r0, r1 = max(r - g, 0), min(r + g + 1, cost.shape[0])
    c0, c1 = max(c - g, 0), min(c + g + 1, cost.shape[1])
    rr, cc = np.mgrid[r0:r1, c0:c1]
    window = cells[r0:r1, c0:c1]
    free = ((rr - r) ** 2 + (cc - c) ** 2 <= radius_cells**2) & ((window == FREE)
                                                                  | (window == UNKNOWN))
    out = cost.copy()
    patch = out[r0:r1, c0:c1]
    patch[free & ~np.isfinite(patch)] = np.float32(escape_cost)
    return out


# ---------------------------------------------------------------------------------------------
# Dijkstra kernel (numba): indexed binary heap with decrease-key
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _heap_sift_up(keys, nodes, pos, i):  # pragma: no cover - compiled
    key = keys[i]
    node = nodes[i]
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= key:
            break
        keys[i] = keys[p]
        nodes[i] = nodes[p]
        pos[nodes[i]] = i
        i = p
    keys[i] = key
    nodes[i] = node
    pos[node] = i


@njit(cache=True)
def _heap_sift_down(keys, nodes, pos, i, size):  # pragma: no cover - compiled
    """The classic sift-down, with ``keys[size]`` = +inf as a sentinel (the caller keeps it):
    the right child needs no bounds test and the smaller child is picked without a branch,
    ties to the left as before, so the heap holds the same entries in the same places."""
    key = keys[i]
    node = nodes[i]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        child += keys[child + 1] < keys[child]
        if keys[child] >= key:
            break
        keys[i] = keys[child]
        nodes[i] = nodes[child]
        pos[nodes[i]] = i
        i = child
    keys[i] = key
    nodes[i] = node
    pos[node] = i


@njit(cache=True)
def _octile_excess(r, c, goal_r, goal_c, slack, weight):  # pragma: no cover - compiled
    """weight · max(0, octile distance from (r, c) to (goal_r, goal_c) - slack)."""
    a = abs(r - goal_r)
    b = abs(c - goal_c)
    d = max(a, b) + 0.41421356237309515 * min(a, b) - slack
    return weight * d if d > 0.0 else 0.0


@njit(cache=True)
def _dijkstra_kernel(
    cost, start, goal_cells, goal_ids, n_goals, early_exit, goal_r, goal_c, slack, weight
):  # pragma: no cover - compiled
    """8-connected Dijkstra on ``cost`` (H, W) float32 from flat cell ``start``.

    Goals are groups of cells: ``goal_cells`` (M,) flat indices sorted ascending, ``goal_ids``
    (M,) the group each belongs to (0..n_goals-1). A group is *reached* when its first cell is
    settled: that cell has the lowest cost of the group. With ``early_exit`` the search stops when
    every group that has a cell is reached.

    With ``slack >= 0`` the search is A* (Hart, Nilsson & Raphael 1968) towards one goal group
    around (``goal_r``, ``goal_c``): heap keys are f = g + h with h = max(0, octile distance to
    that cell - ``slack``), times ``weight``, the lowest cell cost (at most 1), so that every step
    costs at least h's drop. No goal cell lies further than ``slack`` in octile distance from the
    centre, so h is consistent and zero on goal cells: the first goal cell settled is still the
    cheapest. ``slack < 0``: plain Dijkstra.

    The search runs on a copy of the costs framed by one impassable cell on every side, so a
    neighbour needs no bounds test and is one flat offset away; each cell keeps the direction
    it was last improved from (``came_from``), and its parent and cost are written to the
    (H, W) outputs when it is settled, so cells not settled at an early exit read as unreached
    without a pass over the grid. Tentative costs live only in the heap (float64). The heap
    operations are the same, in the same order, as on the unframed grid: ties are broken alike.

    Returns (dist float32 (N,), parent int32 (N,), reached int64 (n_goals,) flat cell per group
    or -1, settled int32 (N,) the rank in which each cell was settled, -1 if it was not).
    """
    H, W = cost.shape
    N = H * W
    Wf = W + 2  # the framed grid
    inf = np.inf
    UNSEEN = -1  # state codes in ``pos``; >= 0 is the cell's index in the heap
    SETTLED = -2

    framed = np.full((H + 2) * Wf, inf, np.float32)
    for r in range(H):
        framed[(r + 1) * Wf + 1:(r + 1) * Wf + 1 + W] = cost[r]
    start_row = start // W
    start_f = (start_row + 1) * Wf + (start - start_row * W) + 1
    # The start is passable even when its cost says otherwise (robot brushing an inflated wall).
    if not framed[start_f] < inf:
        framed[start_f] = 1.0

    dist = np.full(N, inf, np.float32)
    parent = np.full(N, -1, np.int32)
    settled = np.full(N, -1, np.int32)
    rank = 0
    pos = np.full(framed.shape[0], UNSEEN, np.int32)
    came_from = np.empty(framed.shape[0], np.int8)
    heap_keys = np.empty(framed.shape[0] + 1, np.float64)
    heap_nodes = np.empty(framed.shape[0], np.int32)

    reached = np.full(n_goals, -1, np.int64)
    is_goal_cell = np.zeros(N, np.bool_)
    has_cell = np.zeros(n_goals, np.bool_)
    for j in range(goal_cells.shape[0]):
        is_goal_cell[goal_cells[j]] = True
        has_cell[goal_ids[j]] = True
    remaining = 0
    for k in range(n_goals):
        if has_cell[k]:
            remaining += 1

    dr = np.array([-1, 1, 0, 0, -1, -1, 1, 1])
    dc = np.array([0, 0, -1, 1, -1, 1, -1, 1])
    step_framed = dr * Wf + dc  # the neighbour's flat offset, framed grid
    step_out = dr * W + dc  # and on the (H, W) grid

    astar = slack >= 0.0
    heap_keys[0] = 0.0
    if astar:
        heap_keys[0] = _octile_excess(start_row, start % W, goal_r, goal_c, slack, weight)
    heap_nodes[0] = start_f
    heap_keys[1] = inf  # the sift-down's sentinel: keys[size] = +inf
    pos[start_f] = 0
    size = 1

    while size > 0:
        u = np.int64(heap_nodes[0])
        r = u // Wf - 1  # (row, col) on the (H, W) grid
        c = u - (r + 1) * Wf - 1
        out = r * W + c
        du = heap_keys[0]
        if astar:
            du -= _octile_excess(r, c, goal_r, goal_c, slack, weight)
        size -= 1
        pos[u] = SETTLED
        dist[out] = du
        settled[out] = rank
        rank += 1
        if u != start_f:
            parent[out] = out - step_out[came_from[u]]
        if size > 0:
            heap_keys[0] = heap_keys[size]
            heap_nodes[0] = heap_nodes[size]
            pos[heap_nodes[0]] = 0
        heap_keys[size] = inf
        if size > 0:
            _heap_sift_down(heap_keys, heap_nodes, pos, 0, size)

        if is_goal_cell[out]:
            j = np.searchsorted(goal_cells, out)
            while j < goal_cells.shape[0] and goal_cells[j] == out:
                k = goal_ids[j]
                if reached[k] < 0:
                    reached[k] = out
                    remaining -= 1
                j += 1
            if early_exit and remaining <= 0:
                break

        cu = np.float64(framed[u])
        for n in range(8):
            v = u + step_framed[n]
            cv = np.float64(framed[v])
            if not cv < inf:
                continue
            pv = pos[v]
            if pv == SETTLED:
                continue
            if n >= 4:
                # No corner cutting: both orthogonal cells impassable -> no diagonal step.
                if not framed[u + dr[n] * Wf] < inf and not framed[u + dc[n]] < inf:
                    continue
                step = 1.4142135623730951
            else:
                step = 1.0
            nd = du + step * 0.5 * (cu + cv)
            if astar:
                nd += _octile_excess(r + dr[n], c + dc[n], goal_r, goal_c, slack, weight)
            if pv == UNSEEN:
                came_from[v] = n
                heap_keys[size] = nd
                heap_nodes[size] = v
                pos[v] = size
                size += 1
                heap_keys[size] = inf
                _heap_sift_up(heap_keys, heap_nodes, pos, np.int64(size - 1))
            elif nd < heap_keys[pv]:
                came_from[v] = n
                heap_keys[pv] = nd
                _heap_sift_up(heap_keys, heap_nodes, pos, np.int64(pv))
    return dist, parent, reached, settled


@njit(cache=True)
def _path_lengths_cells(parent_flat, W, cells):  # pragma: no cover - compiled
    """Geometric length [cells] of the parent chain from each of ``cells`` back to the start."""
    out = np.empty(cells.shape[0], np.float64)
    for k in range(cells.shape[0]):
        v = cells[k]
        length = 0.0
        p = parent_flat[v]
        while p >= 0:
            if (v - p) == 1 or (p - v) == 1 or (v - p) == W or (p - v) == W:
                length += 1.0
            else:
                length += 1.4142135623730951
            v = p
            p = parent_flat[v]
        out[k] = length
    return out


def _check_cost(cost: np.ndarray) -> np.ndarray:
    cost = np.ascontiguousarray(cost, dtype=np.float32)
    if cost.ndim != 2 or cost.size == 0:
        raise ValueError(f"cost must be a non-empty 2-D array, got shape {cost.shape}")
    if not (cost >= 0).all():
        raise ValueError("cost must be >= 0 everywhere (np.inf for impassable), with no NaN")
    return cost


def _check_start(cost: np.ndarray, start_rc: tuple[int, int]) -> int:
    r, c = (int(v) for v in start_rc)
    H, W = cost.shape
    if not (0 <= r < H and 0 <= c < W):
        raise ValueError(f"start_rc {start_rc} is outside the grid of shape {cost.shape}")
    return r * W + c


def _run(
    cost: np.ndarray,
    start_rc: tuple[int, int],
    goal_cells: np.ndarray,
    goal_ids: np.ndarray,
    n_goals: int,
    early_exit: bool,
    toward_rc: tuple[float, float] = (0.0, 0.0),
    slack_cells: float = -1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernel; A* towards ``toward_rc`` when ``slack_cells >= 0`` (see the kernel)."""
    start = _check_start(cost, start_rc)
    order = np.argsort(goal_cells, kind="stable")
    dist, parent, reached, settled = _dijkstra_kernel(
        cost,
        np.int64(start),
        np.ascontiguousarray(goal_cells[order], dtype=np.int64),
        np.ascontiguousarray(goal_ids[order], dtype=np.int64),
        np.int64(n_goals),
        early_exit,
        float(toward_rc[0]),
        float(toward_rc[1]),
        float(slack_cells),
        float(min(1.0, cost.min())) if slack_cells >= 0 else 0.0,
    )
    return dist.reshape(cost.shape), parent.reshape(cost.shape), reached, settled


def dijkstra(
    cost: np.ndarray,
    start_rc: tuple[int, int],
    targets_rc: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """8-connected Dijkstra from ``start_rc`` over a per-cell cost map (compiled with numba).

    A step between 8-neighbours costs (1 or sqrt 2) x the mean of the two cells' costs; cells with
    ``np.inf`` cost are never entered, and a diagonal step between two impassable cells is
    forbidden. An impassable start cell is searched from anyway, as if it were free (cost 1).

    Args:
        cost: (H, W) per-cell cost (e.g. from :func:`traversal_cost`), >= 0, ``np.inf`` impassable.
        start_rc: (row, col) of the start cell, inside the grid.
        targets_rc: optional (K, 2) integer (row, col) cells inside the grid. When given, the search
            stops as soon as every target cell is settled (or the reachable space is exhausted);
            then only cells settled before the stop carry a distance, the rest read as unreached.
            An empty (0, 2) array settles only the start.

    Returns:
        ``(dist_cells, parent)``: ``dist_cells`` float32 (H, W), the path cost [weighted cells]
        (equal to the length in cells over free space), ``np.inf`` where unreached;
        ``parent`` int32 (H, W), flat index (``row * W + col``) of each cell's predecessor on its
        cheapest path, -1 for the start and for unreached cells.
    """
    cost = _check_cost(cost)
    if targets_rc is None:
        empty = np.zeros(0, np.int64)
        dist, parent, _, _ = _run(cost, start_rc, empty, empty, 0, False)
        return dist, parent
    targets = np.asarray(targets_rc).reshape(-1, 2).astype(np.int64)
    H, W = cost.shape
    inside = (targets[:, 0] >= 0) & (targets[:, 0] < H) & (targets[:, 1] >= 0) & (targets[:, 1] < W)
    if not inside.all():
        raise ValueError(f"targets_rc outside the grid of shape {cost.shape}: {targets[~inside]}")
    flat_targets = targets[:, 0] * W + targets[:, 1]
    ids = np.arange(len(flat_targets), dtype=np.int64)
    dist, parent, _, _ = _run(cost, start_rc, flat_targets, ids, len(flat_targets), True)
    return dist, parent


# ---------------------------------------------------------------------------------------------
# Paths
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _walk_parents(parent_flat, goal, max_len):  # pragma: no cover - compiled
    out = np.empty(max_len, np.int64)
    n = 0
    v = goal
    while v >= 0 and n < max_len:
        out[n] = v
        n += 1
        v = parent_flat[v]
    if v >= 0:  # a cycle: not a parent array from a Dijkstra search
        return out[:0]
    return out[:n][::-1].copy()


def extract_path(
    parent: np.ndarray,
    goal_rc: tuple[int, int] | np.ndarray,
    start_rc: tuple[int, int] | None = None,
) -> np.ndarray:
    """The cell path from the search's start to ``goal_rc``, by following ``parent``.

    Args:
        parent: int32 (H, W) predecessor array from :func:`dijkstra` / :func:`path_lengths_m`.
        goal_rc: (row, col) of the goal cell; a cell outside the grid (e.g. ``(-1, -1)``, the
            unreached marker of :func:`path_lengths_m`) gives an empty path.
        start_rc: the search's start cell, if known. A cell with no predecessor is either the start
            or unreached; with ``start_rc`` that is decided exactly, without it a predecessor-less
            goal counts as the start only when some cell was reached through it.

    Returns:
        int64 (N, 2) (row, col) cells from the start to the goal, consecutive cells 8-neighbours;
        (0, 2) when the goal was not reached.
    """
    parent = np.asarray(parent)
    H, W = parent.shape
    r, c = (int(v) for v in np.asarray(goal_rc).reshape(2))
    if not (0 <= r < H and 0 <= c < W):
        return np.zeros((0, 2), np.int64)
    goal = r * W + c
    flat = np.ascontiguousarray(parent.ravel(), dtype=np.int32)
    if flat[goal] < 0:
        if start_rc is not None:
            is_start = (int(start_rc[0]), int(start_rc[1])) == (r, c)
        else:
            is_start = bool(np.any(flat == goal))
        if not is_start:
            return np.zeros((0, 2), np.int64)
        return np.array([[r, c]], np.int64)
    cells = _walk_parents(flat, np.int64(goal), np.int64(H * W))
    return np.stack([cells // W, cells % W], axis=1)


class PathLengths(NamedTuple):
    """What :func:`path_lengths_m` returns; unpacks as a 4-tuple.

    Attributes:
        length_m: float64 (K,) geometric length [m] of the cheapest path to each goal (steps as 1
            or sqrt 2 times the resolution), ``np.inf`` when unreachable. For reporting.
        reached_rc: int64 (K, 2) the cell the path ends in: the cheapest reached cell within the
            goal's window; (-1, -1) when unreachable.
        dist: float32 (H, W) Dijkstra cost [weighted cells] as :func:`dijkstra` returns it.
        parent: int32 (H, W) predecessors as :func:`dijkstra` returns them.
    """

    length_m: np.ndarray
    reached_rc: np.ndarray
    dist: np.ndarray
    parent: np.ndarray

    @property
    def cost_cells(self) -> np.ndarray:
        """float64 (K,) path cost [weighted cells] to each goal (``np.inf`` when unreachable).

        This is what a coordinator should choose by (it sees unknown space as dearer)."""
        out = np.full(len(self.length_m), np.inf)
        ok = self.reached_rc[:, 0] >= 0
        out[ok] = self.dist[self.reached_rc[ok, 0], self.reached_rc[ok, 1]]
        return out


def _disc_offsets(radius_cells: int) -> np.ndarray:
    g = int(radius_cells)
    d = np.arange(-g, g + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    keep = dr**2 + dc**2 <= g * g
    return np.stack([dr[keep], dc[keep]], axis=1).astype(np.int64)


def _goal_discs(goals_rc: np.ndarray, shape: tuple[int, int], resolution_m: float,
                goal_radius_cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The goals rounded to cells, and the flat cells of their discs inside the grid with the
    goal each belongs to: ``(goals_i (K, 2), flat_cells (M,), goal_ids (M,))``."""
    if not resolution_m > 0:
        raise ConfigError(f"resolution_m must be > 0, got {resolution_m}")
    if int(goal_radius_cells) != goal_radius_cells or goal_radius_cells < 0:
        raise ConfigError(f"goal_radius_cells must be an integer >= 0, got {goal_radius_cells}")
    H, W = shape
    goals = np.asarray(goals_rc, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(goals).all():
        raise ValueError("goals_rc must be finite")
    goals_i = np.rint(goals).astype(np.int64)
    offsets = _disc_offsets(int(goal_radius_cells))
    window = goals_i[:, None, :] + offsets[None, :, :]  # (K, P, 2)
    ids = np.broadcast_to(np.arange(len(goals_i), dtype=np.int64)[:, None], window.shape[:2])
    inside = (
        (window[..., 0] >= 0) & (window[..., 0] < H) & (window[..., 1] >= 0) & (window[..., 1] < W)
    )
    return goals_i, window[..., 0][inside] * W + window[..., 1][inside], ids[inside]


def _lengths(reached: np.ndarray, parent: np.ndarray, dist: np.ndarray,
             resolution_m: float) -> PathLengths:
    W = parent.shape[1]
    ok = reached >= 0
    reached_rc = np.full((len(reached), 2), -1, np.int64)
    reached_rc[ok, 0] = reached[ok] // W
    reached_rc[ok, 1] = reached[ok] % W
    length_m = np.full(len(reached), np.inf)
    length_m[ok] = _path_lengths_cells(parent.ravel(), np.int64(W), reached[ok]) * resolution_m
    return PathLengths(length_m, reached_rc, dist, parent)


def path_lengths_m(
    cost: np.ndarray,
    start_rc: tuple[int, int],
    goals_rc: np.ndarray,
    resolution_m: float,
    goal_radius_cells: int,
) -> PathLengths:
    """Path lengths [m] from ``start_rc`` to many goals, with one early-exit Dijkstra search.

    Frontier goals often sit on unknown or inflated cells, so each goal is reached at the
    cheapest reachable cell within a disc of ``goal_radius_cells`` around it (cells with
    ``dr² + dc² <= goal_radius_cells²``). The search stops as soon as every goal whose disc meets
    the grid has been reached (the first settled cell of a disc is its cheapest), or when the
    reachable space is exhausted.

    Args:
        cost: (H, W) per-cell cost (:func:`traversal_cost`).
        start_rc: (row, col) start cell, inside the grid.
        goals_rc: (K, 2) goal cells (row, col); fractional cell coordinates (e.g. frontier
            centroids from :func:`acslam_env.frontiers.detect_frontiers`) are rounded to the
            nearest cell. Goals may lie outside the grid: their disc is clipped to it.
        resolution_m: cell side [m], > 0.
        goal_radius_cells: radius of the goal disc [cells], >= 0 (0: the goal cell itself).

    Returns:
        :class:`PathLengths` ``(length_m, reached_rc, dist, parent)``; its ``cost_cells`` property
        gives the weighted cost to each goal (for choosing; ``length_m`` is for reporting).
    """
    cost = _check_cost(cost)
    goals_i, flat_cells, goal_ids = _goal_discs(goals_rc, cost.shape, resolution_m,
                                                goal_radius_cells)
    K = len(goals_i)
    # A goal whose disc lies in another connected region would defeat the early exit (the search
    # would exhaust the whole reachable space first): drop those cells. 8-connected regions are
    # a superset of what the search can reach, so no reachable cell is dropped.
    passable = np.isfinite(cost).astype(np.uint8)
    passable[start_rc] = 1  # the search starts from its start cell even when it is impassable
    _, labels = cv2.connectedComponents(passable, connectivity=8)
    same_region = labels.ravel()[flat_cells] == labels[start_rc]
    # One goal: A* towards it (same result, fewer cells settled). A disc cell lies at most
    # 1.0824 (the largest octile / Euclidean ratio) times the radius from the centre in octile.
    slack = 1.0824 * goal_radius_cells + 1e-6 if K == 1 else -1.0
    toward = (float(goals_i[0, 0]), float(goals_i[0, 1])) if K == 1 else (0.0, 0.0)
    dist, parent, reached, _ = _run(cost, start_rc, flat_cells[same_region],
                                    goal_ids[same_region], K, True, toward, slack)
    return _lengths(reached, parent, dist, resolution_m)


class SearchTree(NamedTuple):
    """A whole Dijkstra search from one start (:func:`search_tree`): every reachable cell's
    cost, predecessor and the rank in which it was settled.

    Attributes:
        dist: float32 (H, W) path cost [weighted cells], ``np.inf`` where unreachable.
        parent: int32 (H, W) predecessors (flat indices), -1 for the start and unreached cells.
        settled: int32 (H, W) the order in which cells were settled, -1 where unreachable.
    """

    dist: np.ndarray
    parent: np.ndarray
    settled: np.ndarray


def search_tree(cost: np.ndarray, start_rc: tuple[int, int]) -> SearchTree:
    """The Dijkstra search of :func:`dijkstra` run to exhaustion, with each cell's settle rank.

    Until an early-exit search stops, it settles the same cells in the same order with the same
    costs and predecessors (the heap operations are the same), so :func:`path_lengths_from_tree`
    answers any set of goals exactly as :func:`path_lengths_m` would with several goals.
    """
    cost = _check_cost(cost)
    empty = np.zeros(0, np.int64)
    dist, parent, _, settled = _run(cost, start_rc, empty, empty, 0, False)
    return SearchTree(dist, parent, settled.reshape(cost.shape))


def path_lengths_from_tree(tree: SearchTree, goals_rc: np.ndarray, resolution_m: float,
                           goal_radius_cells: int) -> PathLengths:
    """:func:`path_lengths_m`'s answer for two goals or more, read from a whole search: each
    goal is reached at the first-settled cell of its disc (the early exit's rule)."""
    goals_i, flat_cells, goal_ids = _goal_discs(goals_rc, tree.dist.shape, resolution_m,
                                                goal_radius_cells)
    rank = tree.settled.ravel()[flat_cells].astype(np.int64)
    ok = rank >= 0
    reached = np.full(len(goals_i), -1, np.int64)
    if ok.any():
        cells, ids, rank = flat_cells[ok], goal_ids[ok], rank[ok]
        first = np.lexsort((rank, ids))  # by goal, then by settle rank
        ids_sorted = ids[first]
        lead = np.ones(len(first), dtype=bool)
        lead[1:] = ids_sorted[1:] != ids_sorted[:-1]
        reached[ids_sorted[lead]] = cells[first][lead]
    return _lengths(reached, tree.parent, tree.dist, resolution_m)


def path_to_waypoints_m(
    path_rc: np.ndarray,
    resolution_m: float,
    origin_xy_m: tuple[float, float],
    spacing_m: float = 0.25,
) -> np.ndarray:
    """Subsample a cell path to world waypoints about ``spacing_m`` apart along the path.

    The first cell (where the robot stands) is left out; a waypoint is kept at the first cell at
    or past each multiple of ``spacing_m`` of path length, and the last cell is always kept.

    Args:
        path_rc: (N, 2) integer (row, col) cells, as :func:`extract_path` returns them.
        resolution_m: cell side [m], > 0.
        origin_xy_m: world (x, y) [m] of the lower-left corner of cell (0, 0).
        spacing_m: target spacing between waypoints along the path [m], > 0.

    Returns:
        float64 (M, 2) world (x, y) [m] of the waypoint cell centres; (0, 2) for an empty path,
        the single cell for a one-cell path.
    """
    if not resolution_m > 0:
        raise ConfigError(f"resolution_m must be > 0, got {resolution_m}")
    if not spacing_m > 0:
        raise ConfigError(f"spacing_m must be > 0, got {spacing_m}")
    path = np.asarray(path_rc, dtype=np.int64).reshape(-1, 2)
    if len(path) == 0:
        return np.zeros((0, 2), np.float64)
    if len(path) == 1:
        return cell_to_world(path, resolution_m, origin_xy_m)
    steps_m = np.hypot(*np.diff(path, axis=0).T.astype(np.float64)) * resolution_m
    along_m = np.concatenate([[0.0], np.cumsum(steps_m)])  # (N,) length at each cell
    # Index of the first cell at or past each multiple of the spacing (1e-9: float slack).
    marks = np.arange(1, int(along_m[-1] / spacing_m + 1e-9) + 1) * spacing_m
    idx = np.searchsorted(along_m, marks - 1e-9, side="left")
    idx = np.unique(np.append(idx[idx < len(path)], len(path) - 1))
    return cell_to_world(path[idx], resolution_m, origin_xy_m)


def path_is_blocked(cost: np.ndarray, path_rc: np.ndarray) -> bool:
    """Whether any cell of ``path_rc`` is impassable (infinite cost) or off the grid.

    Pass the cells still ahead of the robot (its own cell may lie in an inflated zone it is
    leaving): a ``True`` is the signal to replan.

    Args:
        cost: (H, W) per-cell cost (:func:`traversal_cost` of the current map).
        path_rc: (N, 2) integer (row, col) cells; an empty path is never blocked.
    """
    path = np.asarray(path_rc, dtype=np.int64).reshape(-1, 2)
    if len(path) == 0:
        return False
    cost = np.asarray(cost)
    H, W = cost.shape
    inside = (path[:, 0] >= 0) & (path[:, 0] < H) & (path[:, 1] >= 0) & (path[:, 1] < W)
    if not inside.all():
        return True
    return bool(not np.isfinite(cost[path[:, 0], path[:, 1]]).all())


@functools.lru_cache(maxsize=32)
def inflation_offsets(robot_radius_m: float, resolution_m: float) -> np.ndarray:
    """(D, 2) int64 (row, col) offsets of the cells that an obstacle at (0, 0) makes impassable
    in :func:`traversal_cost`: those whose centre lies within ``robot_radius_m`` [m] of it (the
    same float32 distance and tolerance as the distance transform there). Cached (a robot's
    path is checked every second with the same disc): the array is read-only."""
    radius_cells = robot_radius_m / resolution_m
    g = int(np.floor(radius_cells + _RADIUS_EPS_CELLS))
    d = np.arange(-g, g + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    dist_cells = np.sqrt((dr**2 + dc**2).astype(np.float64)).astype(np.float32)
    keep = dist_cells <= np.float32(radius_cells + _RADIUS_EPS_CELLS)
    offsets = np.stack([dr[keep], dc[keep]], axis=1).astype(np.int64)
    offsets.flags.writeable = False
    return offsets


def path_meets_inflation(
    obstacle: np.ndarray, path_rc: np.ndarray, robot_radius_m: float, resolution_m: float
) -> bool:
    """Whether any cell of ``path_rc`` is off the grid or within ``robot_radius_m`` of an
    obstacle cell: ``path_is_blocked(traversal_cost(cells, robot_radius_m, resolution_m),
    path_rc)`` for a map of free and obstacle cells, without a distance transform of the whole
    map (only the discs around the path's cells are read: a path is short next to its map).

    Args:
        obstacle: bool (H, W), True for an obstacle cell.
        path_rc: (N, 2) integer (row, col) cells; an empty path is never blocked.
        robot_radius_m: robot radius [m], >= 0.
        resolution_m: side of one cell [m], > 0.
    """
    path = np.asarray(path_rc, dtype=np.int64).reshape(-1, 2)
    if len(path) == 0:
        return False
    H, W = obstacle.shape
    if not ((path[:, 0] >= 0) & (path[:, 0] < H) & (path[:, 1] >= 0) & (path[:, 1] < W)).all():
        return True
    offsets = inflation_offsets(float(robot_radius_m), float(resolution_m))
    return bool(_disc_meets(np.ascontiguousarray(obstacle, dtype=np.bool_), path,
                            np.ascontiguousarray(offsets, dtype=np.int64)))


@njit(cache=True)
def _disc_meets(obstacle, path, offsets):  # pragma: no cover - compiled
    """Whether an obstacle cell lies at ``path[i] + offsets[j]`` for some i, j (offsets off
    the grid skipped); stops at the first."""
    H, W = obstacle.shape
    for i in range(path.shape[0]):
        r, c = path[i, 0], path[i, 1]
        for j in range(offsets.shape[0]):
            rr = r + offsets[j, 0]
            cc = c + offsets[j, 1]
            if 0 <= rr < H and 0 <= cc < W and obstacle[rr, cc]:
                return True
    return False
