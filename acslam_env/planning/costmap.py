"""The cost map of grid planning: per-cell traversal costs of a robot's own map, with obstacles
inflated by the robot's radius, kept up to date tile by tile as the map changes.

The planner of the frontier-based exploration literature (Yamauchi, "A frontier-based approach for
autonomous exploration", CIRA 1997), as the Placed & Castellanos (IROS 2021) pipeline uses it:
obstacles are inflated by the robot's radius, unknown space is passable at a cost, and a soft
clearance band (as the inflation layer of a ROS costmap) keeps paths off the walls.

Costs are per cell, dimensionless: 1.0 for a free cell, ``unknown_cost`` for an unknown cell,
``np.inf`` for an impassable one (the searches of :mod:`acslam_env.planning.dijkstra` read them).
Cells are ``(row, col)`` with row = y, row 0 the lowest y (see :mod:`acslam_env.world.grid`).
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from acslam_env.errors import ConfigError
from acslam_env.world.distance import squared_distance_cells
from acslam_env.world.grid import FREE, RADIUS_EPS_CELLS, UNKNOWN, disc_offsets

__all__ = [
    "escape_start",
    "inflation_offsets",
    "traversal_cost",
    "traversal_influence_cells",
    "updated_traversal_cost",
]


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
        limit = traversal_influence_cells(robot_radius_m, resolution_m, clearance_m, clearance_cost)
        sq_cells = squared_distance_cells(obstacle, limit)
        _inflate(
            cost,
            sq_cells,
            np.float32(radius_cells),
            np.float32(radius_cells + RADIUS_EPS_CELLS),
            np.float32(band_cells),
            np.float32(clearance_cost),
        )
    return cost


def traversal_influence_cells(
    robot_radius_m: float,
    resolution_m: float,
    clearance_m: float = 0.0,
    clearance_cost: float = 0.0,
) -> int:
    """How far [cells] an obstacle reaches in :func:`traversal_cost`: a cell's cost depends only
    on its own value and on the cells nearer than this (Euclidean, centre to centre), so a
    change of one cell changes no cost this far from it or farther."""
    radius_cells = robot_radius_m / resolution_m
    band_cells = clearance_m / resolution_m if clearance_m > 0 and clearance_cost > 0 else 0.0
    return int(np.floor(radius_cells + RADIUS_EPS_CELLS + band_cells)) + 2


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
        raise ValueError(
            f"the earlier grid ({h}, {w}) at {(r0, c0)} does not lie inside the grid {(H, W)}"
        )

    def full() -> np.ndarray:
        return traversal_cost(
            cells, robot_radius_m, resolution_m, unknown_cost, clearance_m, clearance_cost
        )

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
        out = (
            max(a0 * tile - reach, 0),
            max(b0 * tile - reach, 0),
            min(a1 * tile + reach, H),
            min(b1 * tile + reach, W),
        )
        # ... computed from the cells within the reach of those.
        src = (
            max(out[0] - reach, 0),
            max(out[1] - reach, 0),
            min(out[2] + reach, H),
            min(out[3] + reach, W),
        )
        windows.append((out, src))
        read += (src[2] - src[0]) * (src[3] - src[1])
    if read > UPDATE_FULL_SHARE * H * W:
        return full()
    cost = np.empty((H, W), dtype=np.float32)
    cost[r0 : r0 + h, c0 : c0 + w] = previous_cost  # what lies outside is in a window
    for (a0, b0, a1, b1), (s0, t0, s1, t1) in windows:
        part = traversal_cost(
            cells[s0:s1, t0:t1],
            robot_radius_m,
            resolution_m,
            unknown_cost,
            clearance_m,
            clearance_cost,
        )
        cost[a0:a1, b0:b1] = part[a0 - s0 : a1 - s0, b0 - t0 : b1 - t0]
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
                parts = [
                    (a0, b0, a1, b1) if axis == 0 else (b0, a0, b1, a1)
                    for a0, b0, a1, b1 in cut[1:]
                ]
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
    total = (top_last + 1 + 2 * pad) * (top_c1 - top_c0 + 1 + 2 * pad) + (
        n - bottom_first + 2 * pad
    ) * (bottom_c1 - bottom_c0 + 1 + 2 * pad)
    k = int(np.argmin(total))
    return (
        float(total[k]),
        (0, int(top_c0[k]), int(top_last[k]) + 1, int(top_c1[k]) + 1),
        (int(bottom_first[k]), int(bottom_c0[k]), n, int(bottom_c1[k]) + 1),
    )


def _dirty_tiles(
    cells: np.ndarray, previous: np.ndarray, r0: int, c0: int, tile: int
) -> np.ndarray:
    """bool (ceil(H / tile), ceil(W / tile)): the tiles of ``cells`` with a cell that differs
    from ``previous`` (lying at ``r0``, ``c0``) or lies outside it. ``tile``: a multiple of 8."""
    H, W = cells.shape
    h, w = previous.shape
    th, tw = -(-H // tile), -(-W // tile)
    changed = np.ones((th * tile, tw * tile), dtype=bool)
    changed[H:, :] = False
    changed[:, W:] = False
    np.not_equal(cells[r0 : r0 + h, c0 : c0 + w], previous, out=changed[r0 : r0 + h, c0 : c0 + w])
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
    free = ((rr - r) ** 2 + (cc - c) ** 2 <= radius_cells**2) & (
        (window == FREE) | (window == UNKNOWN)
    )
    out = cost.copy()
    patch = out[r0:r1, c0:c1]
    patch[free & ~np.isfinite(patch)] = np.float32(escape_cost)
    return out


@functools.lru_cache(maxsize=32)
def inflation_offsets(robot_radius_m: float, resolution_m: float) -> np.ndarray:
    """(D, 2) int64 (row, col) offsets of the cells that an obstacle at (0, 0) makes impassable
    in :func:`traversal_cost`: those whose centre lies within ``robot_radius_m`` [m] of it (the
    same float32 distance and tolerance as the distance transform there). Cached (a robot's
    path is checked every second with the same disc): the array is read-only."""
    offsets = disc_offsets(robot_radius_m / resolution_m + RADIUS_EPS_CELLS, float32=True)
    offsets.flags.writeable = False
    return offsets
