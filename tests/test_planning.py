"""Tests of acslam_env.planning: hand-computed distances, inflation, early exit, scipy check."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as scipy_dijkstra

from acslam_env import planning
from acslam_env.planning import (
    costmap,
    dijkstra,
    escape_start,
    extract_path,
    path_is_blocked,
    path_lengths_m,
    path_meets_inflation,
    path_to_waypoints_m,
    traversal_cost,
    traversal_influence_cells,
    updated_traversal_cost,
)
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN, cell_to_world

SQRT2 = np.sqrt(2.0)
RES = 0.05  # [m]


def _step_lengths(path: np.ndarray) -> np.ndarray:
    return np.hypot(*np.diff(path, axis=0).T.astype(float))


def _random_cost(rng: np.random.Generator, shape: tuple[int, int], p_block: float) -> np.ndarray:
    cost = rng.uniform(1.0, 3.0, size=shape).astype(np.float32)
    cost[rng.random(shape) < p_block] = np.inf
    return cost


# --- free grid -----------------------------------------------------------------------------


def test_free_grid_distances():
    cost = np.ones((10, 10), np.float32)
    dist, parent = dijkstra(cost, (0, 0))
    assert dist.dtype == np.float32 and parent.dtype == np.int32
    assert dist[0, 9] == pytest.approx(9.0)
    assert dist[9, 9] == pytest.approx(9 * SQRT2, rel=1e-6)
    assert dist[9, 0] == pytest.approx(9.0)
    # Octile distance everywhere on a free grid.
    r, c = np.mgrid[0:10, 0:10]
    octile = np.maximum(r, c) + (SQRT2 - 1) * np.minimum(r, c)
    np.testing.assert_allclose(dist, octile, rtol=1e-6)
    assert parent[0, 0] == -1
    assert parent[0, 1] == 0  # flat index of (0, 0)


def test_non_square_grid_axes():
    # 4 rows x 12 cols: a row/column mix-up shows as a wrong distance or an index error.
    cost = np.ones((4, 12), np.float32)
    dist, parent = dijkstra(cost, (3, 0))
    assert dist[3, 11] == pytest.approx(11.0)
    assert dist[0, 11] == pytest.approx(8 + 3 * SQRT2, rel=1e-6)
    path = extract_path(parent, (0, 11))
    assert tuple(path[0]) == (3, 0) and tuple(path[-1]) == (0, 11)


# --- detour, unknown strip, inflation ------------------------------------------------------


def test_wall_with_one_gap_detour():
    # 7 x 9 grid, wall in column 4 on rows 1..6, the gap at row 0.
    cells = np.full((7, 9), FREE, np.int8)
    cells[1:, 4] = OCCUPIED
    cost = traversal_cost(cells, robot_radius_m=0.0, resolution_m=RES)
    dist, parent = dijkstra(cost, (6, 0))
    # (6,0) -> (0,4): 6 rows, 4 cols = 4 diagonals + 2 straight; the same again to (6,8).
    expected = 2 * (4 * SQRT2 + 2)
    assert dist[6, 8] == pytest.approx(expected, rel=1e-6)
    path = extract_path(parent, (6, 8))
    assert (0, 4) in {tuple(p) for p in path}
    assert _step_lengths(path).sum() == pytest.approx(expected, rel=1e-6)


def test_unknown_strip_doubles_its_part():
    # Rows 4 and 5 unknown across the whole width: crossing them cannot be avoided.
    cells = np.full((10, 7), FREE, np.int8)
    cells[4:6, :] = UNKNOWN
    cost = traversal_cost(cells, robot_radius_m=0.0, resolution_m=RES, unknown_cost=2.0)
    assert cost[4, 0] == 2.0 and cost[3, 0] == 1.0
    res = path_lengths_m(cost, (0, 3), np.array([[9, 3]]), RES, goal_radius_cells=0)
    # Steps 0-1, 1-2, 2-3: 1; 3-4: 1.5; 4-5: 2; 5-6: 1.5; 6-7, 7-8, 8-9: 1 -> 11 (9 if all free):
    # the two cells of the strip cost 2 x 2 instead of 2.
    assert res.cost_cells[0] == pytest.approx(11.0)
    assert res.length_m[0] == pytest.approx(9 * RES)  # geometric length, not the cost


def test_inflation_single_wall_radius_two_cells():
    cells = np.full((9, 21), FREE, np.int8)
    cells[:, 10] = OCCUPIED
    cost = traversal_cost(cells, robot_radius_m=2 * RES, resolution_m=RES)
    assert cost.dtype == np.float32 and cost.shape == cells.shape
    blocked_cols = np.flatnonzero(np.isinf(cost).all(axis=0))
    np.testing.assert_array_equal(blocked_cols, [8, 9, 10, 11, 12])
    assert np.isfinite(cost[:, [7, 13]]).all()
    assert (cost[:, :8] == 1.0).all() and (cost[:, 13:] == 1.0).all()


@pytest.mark.parametrize("radius_cells", [0.0, 1.0, 2.0, 2.5, 3.2])
def test_inflation_is_the_euclidean_disc(radius_cells):
    cells = np.full((15, 17), FREE, np.int8)
    cells[7, 8] = OCCUPIED
    cost = traversal_cost(cells, robot_radius_m=radius_cells * RES, resolution_m=RES)
    r, c = np.mgrid[0:15, 0:17]
    expected = (r - 7) ** 2 + (c - 8) ** 2 <= radius_cells**2
    np.testing.assert_array_equal(np.isinf(cost), expected)


def test_inflation_covers_unknown_and_unknown_cost():
    cells = np.full((5, 5), UNKNOWN, np.int8)
    cells[2, 2] = OCCUPIED
    cost = traversal_cost(cells, robot_radius_m=RES, resolution_m=RES, unknown_cost=3.0)
    assert np.isinf(cost[2, 1]) and np.isinf(cost[1, 2])
    assert cost[1, 1] == 3.0  # sqrt 2 cells away: outside a 1-cell radius
    impassable_unknown = traversal_cost(cells, 0.0, RES, unknown_cost=np.inf)
    assert np.isinf(impassable_unknown).all()


def _random_map(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Walls (lines and specks), free space and unknown blocks: a map worth inflating."""
    cells = np.full(shape, FREE, np.int8)
    cells[rng.random(shape) < 0.01] = OCCUPIED
    for _ in range(4):
        r, c = rng.integers(0, shape[0]), rng.integers(0, shape[1])
        cells[r, c : c + rng.integers(5, 60)] = OCCUPIED
        cells[r : r + rng.integers(5, 60), c] = OCCUPIED
    r, c = rng.integers(0, shape[0]), rng.integers(0, shape[1])
    cells[r : r + 40, c : c + 50] = UNKNOWN
    return cells


def _edit(rng: np.random.Generator, cells: np.ndarray) -> np.ndarray:
    """A few scan-like edits: boxes overwritten with random classes, lone cells flipped."""
    out = cells.copy()
    H, W = out.shape
    for _ in range(rng.integers(0, 4)):
        r, c = rng.integers(0, H), rng.integers(0, W)
        h, w = rng.integers(1, 50), rng.integers(1, 50)
        out[r : r + h, c : c + w] = rng.choice(
            [FREE, OCCUPIED, UNKNOWN], size=out[r : r + h, c : c + w].shape, p=[0.8, 0.1, 0.1]
        )
    for _ in range(rng.integers(0, 6)):
        out[rng.integers(0, H), rng.integers(0, W)] = rng.choice([FREE, OCCUPIED, UNKNOWN])
    return out


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    "settings", [(0.3, 2.0, 0.3, 4.0), (0.1, np.inf, 0.0, 0.0), (0.26, 3.0, 0.15, 1.0)]
)
def test_updated_traversal_cost_equals_a_full_recompute(seed, settings, monkeypatch):
    """Windowed updates, chained over edits and crop boxes that grow, give the full
    recompute's costs bit for bit (infinities included)."""
    radius_m, unknown_cost, clearance_m, clearance_cost = settings
    args = (radius_m, RES, unknown_cost, clearance_m, clearance_cost)
    windows = []

    def recorded(cells, *rest):
        windows.append(cells.shape)
        return traversal_cost(cells, *rest)

    monkeypatch.setattr(costmap, "traversal_cost", recorded)
    rng = np.random.default_rng(seed)
    world = _random_map(rng, (420, 530))  # not square: axis-order bugs show
    box = (100, 120, 300, 380)  # (r0, c0, r1, c1) of the crop inside ``world``
    cells = world[box[0] : box[2], box[1] : box[3]].copy()
    cost = traversal_cost(cells, *args)
    for _ in range(12):
        world = _edit(rng, world)
        grow = rng.integers(0, 40, size=4) * (rng.random(4) < 0.4)
        new_box = (
            max(box[0] - grow[0], 0),
            max(box[1] - grow[1], 0),
            min(box[2] + grow[2], world.shape[0]),
            min(box[3] + grow[3], world.shape[1]),
        )
        new_cells = world[new_box[0] : new_box[2], new_box[1] : new_box[3]].copy()
        offset = (box[0] - new_box[0], box[1] - new_box[1])
        updated = updated_traversal_cost(new_cells, cells, cost, *args, previous_offset_rc=offset)
        full = traversal_cost(new_cells, *args)
        assert updated.dtype == np.float32 and updated.shape == full.shape
        assert updated.tobytes() == full.tobytes()
        box, cells, cost = new_box, new_cells, updated
    assert any(w[0] * w[1] < 0.5 * cells.size for w in windows), "no update was windowed"


def test_updated_traversal_cost_reuses_and_reaches():
    args = (0.3, RES, 2.0, 0.3, 4.0)
    cells = np.full((200, 240), FREE, np.int8)
    cells[100, 10:230] = OCCUPIED
    cost = traversal_cost(cells, *args)
    assert updated_traversal_cost(cells.copy(), cells, cost, *args) is cost  # nothing changed
    # One new obstacle cell changes costs nearer than the reach, and none farther.
    reach = traversal_influence_cells(0.3, RES, 0.3, 4.0)
    edited = cells.copy()
    edited[30, 120] = OCCUPIED
    new = updated_traversal_cost(edited, cells, cost, *args)
    assert new is not cost and new.tobytes() == traversal_cost(edited, *args).tobytes()
    rr, cc = np.nonzero(new != cost)
    assert len(rr) and (np.hypot(rr - 30, cc - 120) < reach).all()
    with pytest.raises(ValueError, match="inside"):
        updated_traversal_cost(cells[:50], cells, cost, *args)


def test_traversal_cost_rejects_bad_settings():
    cells = np.zeros((3, 3), np.int8)
    with pytest.raises(ValueError):
        traversal_cost(cells, -0.1, RES)
    with pytest.raises(ValueError):
        traversal_cost(cells, 0.1, 0.0)
    with pytest.raises(ValueError):
        traversal_cost(cells, 0.1, RES, unknown_cost=0.0)


# --- unreachable, corners, start -----------------------------------------------------------


def test_unreachable_is_inf_and_empty_path():
    cells = np.full((8, 10), FREE, np.int8)
    cells[2:7, 5] = OCCUPIED
    cells[2:7, 8] = OCCUPIED
    cells[2, 5:9] = OCCUPIED
    cells[6, 5:9] = OCCUPIED  # a closed box around (3..5, 6..7)
    cost = traversal_cost(cells, 0.0, RES)
    dist, parent = dijkstra(cost, (0, 0))
    assert np.isinf(dist[4, 6])
    assert parent[4, 6] == -1
    assert extract_path(parent, (4, 6)).shape == (0, 2)
    res = path_lengths_m(cost, (0, 0), np.array([[4, 6], [0, 9]]), RES, goal_radius_cells=1)
    assert np.isinf(res.length_m[0]) and tuple(res.reached_rc[0]) == (-1, -1)
    assert np.isinf(res.cost_cells[0])
    assert res.length_m[1] == pytest.approx(8 * RES)  # (0, 8) is within 1 cell of the goal
    assert extract_path(res.parent, res.reached_rc[0]).shape == (0, 2)


def test_no_corner_cutting():
    cost = np.ones((2, 2), np.float32)
    cost[0, 1] = cost[1, 0] = np.inf
    dist, _ = dijkstra(cost, (0, 0))
    assert np.isinf(dist[1, 1])
    # One impassable orthogonal cell is not a corner between two: the diagonal is allowed.
    cost[0, 1] = 1.0
    dist, _ = dijkstra(cost, (0, 0))
    assert dist[1, 1] == pytest.approx(SQRT2)


def test_corner_cutting_closes_diagonal_gaps():
    # . . . # #        The start S sits in a pocket whose only ways out are three diagonal
    # . S # . .        gaps between two impassable cells: (1,1)->(2,2), (0,2)->(1,3) and
    # . # . . .        (2,0)->(3,1). Without the corner rule the rest of the grid is reachable.
    # # . . . .
    # # . . . .
    cost = np.ones((5, 5), np.float32)
    cost[1, 2] = cost[2, 1] = np.inf
    cost[0, 3] = cost[3, 0] = np.inf
    cost[0, 4] = cost[4, 0] = np.inf
    dist, _ = dijkstra(cost, (1, 1))
    pocket = {(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (2, 0)}
    assert {tuple(rc) for rc in np.argwhere(np.isfinite(dist))} == pocket
    cost[2, 1] = 1.0  # open one side of the (1,1)-(2,2) gap: the grid beyond becomes reachable
    dist, _ = dijkstra(cost, (1, 1))
    assert dist[2, 2] == pytest.approx(SQRT2)
    assert dist[4, 4] == pytest.approx(3 * SQRT2)


def test_impassable_start_is_left_anyway():
    cost = np.ones((3, 4), np.float32)
    cost[1, 1] = np.inf  # the robot brushes an inflated wall
    dist, parent = dijkstra(cost, (1, 1))
    assert dist[1, 1] == 0.0
    assert dist[1, 2] == pytest.approx(1.0)  # start counted as a free cell
    assert dist[0, 0] == pytest.approx(SQRT2)
    assert dist[1, 3] == pytest.approx(2.0)
    np.testing.assert_array_equal(extract_path(parent, (1, 3)), [[1, 1], [1, 2], [1, 3]])


def test_goal_at_start():
    cost = np.ones((5, 6), np.float32)
    res = path_lengths_m(cost, (2, 3), np.array([[2, 3]]), RES, 0)
    assert res.length_m[0] == 0.0 and res.cost_cells[0] == 0.0
    # The search stopped at once: only start_rc tells the start from an unreached cell.
    np.testing.assert_array_equal(extract_path(res.parent, (2, 3), start_rc=(2, 3)), [[2, 3]])
    assert extract_path(res.parent, (2, 4), start_rc=(2, 3)).shape == (0, 2)
    # After a full search the start is recognised without start_rc (cells were reached from it).
    _, parent = dijkstra(cost, (2, 3))
    np.testing.assert_array_equal(extract_path(parent, (2, 3)), [[2, 3]])


def test_bad_inputs_raise():
    cost = np.ones((4, 5), np.float32)
    with pytest.raises(ValueError):
        dijkstra(cost, (4, 0))
    with pytest.raises(ValueError):
        dijkstra(cost, (0, 0), np.array([[0, 5]]))
    bad = cost.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError):
        dijkstra(bad, (1, 1))
    bad[0, 0] = -1.0
    with pytest.raises(ValueError):
        dijkstra(bad, (1, 1))
    with pytest.raises(ValueError):
        path_lengths_m(cost, (0, 0), np.array([[1, 1]]), RES, -1)


# --- early exit, path extraction -----------------------------------------------------------


def test_early_exit_matches_full_run():
    rng = np.random.default_rng(1)
    cost = _random_cost(rng, (60, 45), p_block=0.15)
    start = (30, 20)
    cost[start] = 1.0
    full, _ = dijkstra(cost, start)
    reachable = np.argwhere(np.isfinite(full))
    near = reachable[np.abs(reachable - start).max(axis=1) <= 8]
    targets = near[rng.choice(len(near), size=5, replace=False)]
    early, parent = dijkstra(cost, start, targets)
    np.testing.assert_array_equal(
        early[targets[:, 0], targets[:, 1]], full[targets[:, 0], targets[:, 1]]
    )
    settled = np.isfinite(early)
    np.testing.assert_array_equal(early[settled], full[settled])
    assert settled.sum() < np.isfinite(full).sum()  # it did stop early
    # Unsettled cells read as unreached; settled cells' paths stay inside the settled set.
    assert (parent[~settled] == -1).all()
    for t in targets:
        assert settled[tuple(extract_path(parent, t).T)].all()


@pytest.mark.parametrize("uniform", [False, True])
def test_whole_search_answers_goals_as_the_early_exit_does(uniform):
    """A whole search read for any goal set gives the early exit's lengths, ending cells and
    paths, bit for bit; a uniform cost map makes every disc full of ties."""
    rng = np.random.default_rng(7)
    cost = _random_cost(rng, (60, 80), p_block=0.12)
    if uniform:
        cost[np.isfinite(cost)] = 1.0
    start = (30, 40)
    cost[start] = 1.0
    tree = planning.search_tree(cost, start)
    full, _ = dijkstra(cost, start)
    np.testing.assert_array_equal(tree.dist, full)
    assert ((tree.settled >= 0) == np.isfinite(full)).all()
    assert len(np.unique(tree.settled[tree.settled >= 0])) == np.isfinite(full).sum()
    for trial in range(6):
        goals = rng.uniform(-3, [63, 83], size=(2 + 3 * trial, 2))  # some off the grid
        early = path_lengths_m(cost, start, goals, RES, 3)
        read = planning.path_lengths_from_tree(tree, goals, RES, 3)
        np.testing.assert_array_equal(read.length_m, early.length_m)
        np.testing.assert_array_equal(read.reached_rc, early.reached_rc)
        np.testing.assert_array_equal(read.cost_cells, early.cost_cells)
        for cell in early.reached_rc[early.reached_rc[:, 0] >= 0]:
            np.testing.assert_array_equal(
                extract_path(read.parent, cell, start), extract_path(early.parent, cell, start)
            )


def test_path_lengths_share_one_search_and_early_exit():
    rng = np.random.default_rng(2)
    cost = _random_cost(rng, (50, 70), p_block=0.1)
    start = (25, 35)
    cost[start] = 1.0
    full, _ = dijkstra(cost, start)
    goals = np.array([[20, 30], [28.4, 39.6], [25, 35], [-4, 10]])
    res = path_lengths_m(cost, start, goals, RES, goal_radius_cells=3)
    offs = np.argwhere(np.ones((7, 7), bool)) - 3
    offs = offs[(offs**2).sum(axis=1) <= 9]
    for k, g in enumerate(np.rint(goals).astype(int)):
        window = g + offs
        inside = ((window >= 0) & (window < cost.shape)).all(axis=1)
        window = window[inside]
        best = full[window[:, 0], window[:, 1]].min() if len(window) else np.inf
        assert res.cost_cells[k] == pytest.approx(best, rel=1e-6)
    assert tuple(res.reached_rc[2]) == start and res.length_m[2] == 0.0
    assert tuple(res.reached_rc[3]) == (-1, -1) and np.isinf(res.length_m[3])  # disc off grid


def test_extracted_path_is_connected_and_matches_lengths():
    rng = np.random.default_rng(3)
    cost = _random_cost(rng, (35, 48), p_block=0.2)
    start = (17, 24)
    cost[start] = np.inf  # also covers the impassable-start rule
    free = np.argwhere(np.isfinite(cost))
    goals = free[rng.choice(len(free), size=25, replace=False)]
    res = path_lengths_m(cost, start, goals, RES, goal_radius_cells=2)
    checked = 0
    for k in range(len(goals)):
        path = extract_path(res.parent, res.reached_rc[k], start_rc=start)
        if not np.isfinite(res.length_m[k]):
            assert path.shape == (0, 2)
            continue
        checked += 1
        assert tuple(path[0]) == start and tuple(path[-1]) == tuple(res.reached_rc[k])
        steps = np.diff(path, axis=0)
        assert (np.abs(steps).max(axis=1) == 1).all()  # 8-neighbour steps
        assert _step_lengths(path).sum() * RES == pytest.approx(res.length_m[k], rel=1e-9)
        c = cost[path[:, 0], path[:, 1]].astype(float)
        c[0] = 1.0  # the impassable start counts as free
        step_cost = _step_lengths(path) * 0.5 * (c[1:] + c[:-1])
        assert step_cost.sum() == pytest.approx(res.cost_cells[k], rel=1e-5)
    assert checked >= 10


# --- scipy reference -----------------------------------------------------------------------


def _scipy_reference(cost: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    H, W = cost.shape
    c = cost.astype(np.float64).copy()
    if not np.isfinite(c[start]):
        c[start] = 1.0  # the start is passable, as a free cell
    passable = np.isfinite(c)
    rows, cols, weights = [], [], []
    for r in range(H):
        for q in range(W):
            if not passable[r, q]:
                continue
            for dr in (-1, 0, 1):
                for dq in (-1, 0, 1):
                    rr, qq = r + dr, q + dq
                    if (dr, dq) == (0, 0) or not (0 <= rr < H and 0 <= qq < W):
                        continue
                    if not passable[rr, qq]:
                        continue
                    if dr and dq and not passable[rr, q] and not passable[r, qq]:
                        continue  # no corner cutting
                    step = SQRT2 if dr and dq else 1.0
                    rows.append(r * W + q)
                    cols.append(rr * W + qq)
                    weights.append(step * 0.5 * (c[r, q] + c[rr, qq]))
    graph = csr_matrix((weights, (rows, cols)), shape=(H * W, H * W))
    return scipy_dijkstra(graph, directed=True, indices=start[0] * W + start[1]).reshape(H, W)


@pytest.mark.parametrize("start_blocked", [False, True])
def test_matches_scipy_on_random_grid(start_blocked):
    rng = np.random.default_rng(0)
    cost = _random_cost(rng, (40, 40), p_block=0.25)
    start = (20, 20)
    cost[start] = np.inf if start_blocked else 1.5
    ours, _ = dijkstra(cost, start)
    ref = _scipy_reference(cost, start)
    np.testing.assert_array_equal(np.isinf(ours), np.isinf(ref))
    finite = np.isfinite(ref)
    assert finite.sum() > 500
    np.testing.assert_allclose(ours[finite], ref[finite], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("start", [(0, 0), (0, 36), (22, 0), (22, 36), (11, 36), (0, 17)])
def test_search_from_the_grid_edges(start):
    """The kernel frames the grid with impassable cells: from starts on every edge and corner
    of a non-square grid, costs match scipy and every parent is an 8-neighbour inside the grid
    whose cost plus the step gives the cell's cost."""
    rng = np.random.default_rng(4)
    cost = _random_cost(rng, (23, 37), p_block=0.2)
    cost[start] = 1.0
    ours, parent = dijkstra(cost, start)
    ref = _scipy_reference(cost, start)
    np.testing.assert_array_equal(np.isinf(ours), np.isinf(ref))
    np.testing.assert_allclose(ours[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-4)
    W = cost.shape[1]
    assert parent[start] == -1
    cells = np.argwhere(np.isfinite(ours) & (parent >= 0))
    assert len(cells) == np.isfinite(ours).sum() - 1  # every reached cell but the start
    p = parent[cells[:, 0], cells[:, 1]]
    pr, pc = p // W, p % W
    dr, dc = cells[:, 0] - pr, cells[:, 1] - pc
    assert ((np.abs(dr) <= 1) & (np.abs(dc) <= 1) & ((dr != 0) | (dc != 0))).all()
    step = np.where((dr != 0) & (dc != 0), SQRT2, 1.0)
    via = ours[pr, pc] + step * 0.5 * (cost[pr, pc] + cost[cells[:, 0], cells[:, 1]])
    np.testing.assert_allclose(ours[cells[:, 0], cells[:, 1]], via, rtol=1e-5)


@pytest.mark.parametrize("unknown_cost", [2.0, 0.5])
def test_one_goal_search_is_optimal(unknown_cost):
    # One goal takes the A* path of path_lengths_m; its cost to the goal's cheapest disc cell must
    # equal the minimum over that disc of the exhaustive reference (scipy), for goals all over.
    rng = np.random.default_rng(3)
    cost = _random_cost(rng, (40, 50), p_block=0.25)
    cost[rng.random(cost.shape) < 0.3] = unknown_cost  # cheaper than free: h must scale down
    start = (20, 25)
    cost[start] = 1.0
    ref = _scipy_reference(cost, start)
    rr, cc = np.mgrid[:40, :50]
    checked = 0
    for goal in rng.integers(0, (40, 50), size=(25, 2)):
        disc = (rr - goal[0]) ** 2 + (cc - goal[1]) ** 2 <= 2**2
        best = ref[disc].min()
        got = path_lengths_m(cost, start, goal[None], 0.05, 2).cost_cells[0]
        if np.isfinite(best):
            checked += 1
            assert got == pytest.approx(best, rel=1e-5)
        else:
            assert np.isinf(got)
    assert checked > 10


def test_escape_start_lets_a_robot_in_the_inflation_leave():
    # A wall along column 10; the robot at column 8 stands in its 3-cell inflation.
    cells = np.full((20, 20), FREE, np.int8)
    cells[:, 10] = OCCUPIED
    cost = traversal_cost(cells, robot_radius_m=0.15, resolution_m=0.05)
    start = (10, 8)
    dist, _ = dijkstra(cost, start)
    assert np.isfinite(dist).sum() == 1  # boxed in by its own inflation
    freed = escape_start(cost, cells, start, radius_cells=4.0, escape_cost=5.0)
    dist, _ = dijkstra(freed, start)
    # Out through columns 7..6 (freed at cost 5) into the free space left of column 7.
    assert np.isfinite(dist[10, 0]) and np.isinf(dist[10, 10])
    assert np.isinf(freed[:, 10]).all()  # the wall itself stays impassable
    assert escape_start(freed, cells, (10, 2), 4.0, 5.0) is freed  # a passable start: unchanged


# --- waypoints, blocking -------------------------------------------------------------------


def test_waypoints_subsample_and_keep_last():
    path = np.stack([np.zeros(10, int), np.arange(10)], axis=1)  # (0,0) .. (0,9)
    origin = (1.0, -2.0)
    wps = path_to_waypoints_m(path, RES, origin, spacing_m=0.1)
    # Path length at cell c is 0.05 c: marks 0.1, 0.2, 0.3, 0.4 -> cells 2, 4, 6, 8; then 9.
    expected = cell_to_world(path[[2, 4, 6, 8, 9]], RES, origin)
    np.testing.assert_allclose(wps, expected)
    assert path_to_waypoints_m(path[:0], RES, origin).shape == (0, 2)
    np.testing.assert_allclose(
        path_to_waypoints_m(path[:1], RES, origin), cell_to_world(path[:1], RES, origin)
    )
    # A spacing longer than the path leaves the last cell only.
    np.testing.assert_allclose(
        path_to_waypoints_m(path, RES, origin, spacing_m=5.0), cell_to_world(path[-1:], RES, origin)
    )


def test_path_is_blocked():
    cost = np.ones((6, 6), np.float32)
    _, parent = dijkstra(cost, (0, 0))
    path = extract_path(parent, (5, 5))
    assert not path_is_blocked(cost, path)
    assert not path_is_blocked(cost, path[:0])
    cost[3, 3] = np.inf
    assert path_is_blocked(cost, path)
    assert not path_is_blocked(cost, path[4:])  # the part still ahead is clear


@pytest.mark.parametrize("radius_m", [0.0, 0.05, 0.17, 0.2, 0.25, 0.33])
def test_path_meets_inflation_matches_the_distance_transform(radius_m):
    """The disc test gives what the inflated cost map says, on random walls and paths that
    wander, leave the grid, or are empty (a non-square grid, so an axis swap shows)."""
    rng = np.random.default_rng(7)
    for _ in range(60):
        shape = (int(rng.integers(5, 40)), int(rng.integers(5, 40)))
        obstacle = rng.random(shape) < rng.uniform(0.0, 0.08)
        cells = np.where(obstacle, OCCUPIED, FREE).astype(np.int8)
        cost = traversal_cost(cells, radius_m, RES)
        steps = rng.integers(-1, 2, size=(int(rng.integers(0, 30)), 2))
        path = np.cumsum(steps, axis=0) + rng.integers(0, shape)  # may walk off the grid
        assert path_meets_inflation(obstacle, path, radius_m, RES) == path_is_blocked(cost, path)
