"""8-connected Dijkstra search over a per-cell cost map, compiled with numba.

Dijkstra, "A note on two problems in connexion with graphs", Numerische Mathematik 1959, on an
indexed binary heap with decrease-key; towards a single goal the same search runs as A* (Hart,
Nilsson & Raphael, "A formal basis for the heuristic determination of minimum cost paths", IEEE
Trans. SSC 1968) with a consistent octile heuristic, settling the same first goal cell.

Conventions:

- Cells are ``(row, col)`` with row = y, row 0 the lowest y (see :mod:`acslam_env.world.grid`);
  flat indices are ``row * W + col``.
- A step between two 8-neighbours costs its length in cells (1 or sqrt 2) times the mean of the
  two cells' costs (:mod:`acslam_env.planning.costmap`), so ``dist`` is in *weighted cells*: a
  path over free cells has a cost equal to its length in cells.
- A diagonal step is forbidden when both cells it squeezes between are impassable (no corner
  cutting).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["SearchTree", "check_cost", "dijkstra", "run_search", "search_tree"]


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
        framed[(r + 1) * Wf + 1 : (r + 1) * Wf + 1 + W] = cost[r]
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


def check_cost(cost: np.ndarray) -> np.ndarray:
    """``cost`` as a C-contiguous float32 (H, W) array; a ValueError when it is empty, not 2-D,
    negative or NaN somewhere."""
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


def run_search(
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
        cost: (H, W) per-cell cost (e.g. from
            :func:`~acslam_env.planning.costmap.traversal_cost`), >= 0, ``np.inf`` impassable.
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
    cost = check_cost(cost)
    if targets_rc is None:
        empty = np.zeros(0, np.int64)
        dist, parent, _, _ = run_search(cost, start_rc, empty, empty, 0, False)
        return dist, parent
    targets = np.asarray(targets_rc).reshape(-1, 2).astype(np.int64)
    H, W = cost.shape
    inside = (targets[:, 0] >= 0) & (targets[:, 0] < H) & (targets[:, 1] >= 0) & (targets[:, 1] < W)
    if not inside.all():
        raise ValueError(f"targets_rc outside the grid of shape {cost.shape}: {targets[~inside]}")
    flat_targets = targets[:, 0] * W + targets[:, 1]
    ids = np.arange(len(flat_targets), dtype=np.int64)
    dist, parent, _, _ = run_search(cost, start_rc, flat_targets, ids, len(flat_targets), True)
    return dist, parent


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
    costs and predecessors (the heap operations are the same), so
    :func:`~acslam_env.planning.paths.path_lengths_from_tree` answers any set of goals exactly as
    :func:`~acslam_env.planning.paths.path_lengths_m` would with several goals.
    """
    cost = check_cost(cost)
    empty = np.zeros(0, np.int64)
    dist, parent, _, settled = run_search(cost, start_rc, empty, empty, 0, False)
    return SearchTree(dist, parent, settled.reshape(cost.shape))
