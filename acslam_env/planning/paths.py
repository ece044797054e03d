"""Path queries on a Dijkstra search: path lengths to many goals, the cell path to one,
waypoints, and whether a path is blocked.

A goal is reached at the cheapest reachable cell of a small disc around it (frontier goals often
sit on unknown or inflated cells). ``cost`` / ``dist`` [weighted cells] is what a coordinator
*chooses* by; ``length_m`` (the geometric length of the same path, steps counted as 1 or sqrt 2
times the resolution, [m]) is what it *reports*. Cells are ``(row, col)`` with row = y, row 0 the
lowest y; flat indices are ``row * W + col``.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
from numba import njit

from acslam_env.errors import ConfigError
from acslam_env.planning.costmap import inflation_offsets
from acslam_env.planning.dijkstra import SearchTree, check_cost, run_search
from acslam_env.world.grid import cell_to_world, disc_offsets

__all__ = [
    "PathLengths",
    "extract_path",
    "path_is_blocked",
    "path_lengths_from_tree",
    "path_lengths_m",
    "path_meets_inflation",
    "path_to_waypoints_m",
]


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
        parent: int32 (H, W) predecessor array from
            :func:`~acslam_env.planning.dijkstra.dijkstra` / :func:`path_lengths_m`.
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
        dist: float32 (H, W) Dijkstra cost [weighted cells] as
            :func:`~acslam_env.planning.dijkstra.dijkstra` returns it.
        parent: int32 (H, W) predecessors as :func:`~acslam_env.planning.dijkstra.dijkstra`
            returns them.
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


def _goal_discs(
    goals_rc: np.ndarray, shape: tuple[int, int], resolution_m: float, goal_radius_cells: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    offsets = disc_offsets(int(goal_radius_cells))
    window = goals_i[:, None, :] + offsets[None, :, :]  # (K, P, 2)
    ids = np.broadcast_to(np.arange(len(goals_i), dtype=np.int64)[:, None], window.shape[:2])
    inside = (
        (window[..., 0] >= 0) & (window[..., 0] < H) & (window[..., 1] >= 0) & (window[..., 1] < W)
    )
    return goals_i, window[..., 0][inside] * W + window[..., 1][inside], ids[inside]


def _lengths(
    reached: np.ndarray, parent: np.ndarray, dist: np.ndarray, resolution_m: float
) -> PathLengths:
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
        cost: (H, W) per-cell cost (:func:`~acslam_env.planning.costmap.traversal_cost`).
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
    cost = check_cost(cost)
    goals_i, flat_cells, goal_ids = _goal_discs(
        goals_rc, cost.shape, resolution_m, goal_radius_cells
    )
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
    dist, parent, reached, _ = run_search(
        cost, start_rc, flat_cells[same_region], goal_ids[same_region], K, True, toward, slack
    )
    return _lengths(reached, parent, dist, resolution_m)


def path_lengths_from_tree(
    tree: SearchTree, goals_rc: np.ndarray, resolution_m: float, goal_radius_cells: int
) -> PathLengths:
    """:func:`path_lengths_m`'s answer for two goals or more, read from a whole search: each
    goal is reached at the first-settled cell of its disc (the early exit's rule)."""
    goals_i, flat_cells, goal_ids = _goal_discs(
        goals_rc, tree.dist.shape, resolution_m, goal_radius_cells
    )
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
        cost: (H, W) per-cell cost (:func:`~acslam_env.planning.costmap.traversal_cost` of the
            current map).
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
    return bool(
        _disc_meets(
            np.ascontiguousarray(obstacle, dtype=np.bool_),
            path,
            np.ascontiguousarray(offsets, dtype=np.int64),
        )
    )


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
