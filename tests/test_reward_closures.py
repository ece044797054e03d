"""Placed's hallucinated loop closures (``acslam_env.reward.closures``) and the footprints
that decide them (``acslam_env.reward.footprint``), with values worked out by hand."""

import itertools
import math

import numpy as np
import pytest

from acslam_env.frontiers import unknown_and_occupied_fractions, unknown_fraction
from acslam_env.reward import (
    RewardSpec,
    first_edge_information,
    footprint_overlap_area,
    hallucinated_graph,
    hallucinated_loop_closures,
    hallucinated_reward,
    path_node_indices,
)
from acslam_env.reward.closures import LOOP_CLOSURE_OCCUPIED_SHARE
from acslam_env.slam.d_optimality import d_optimality, edge_weight
from acslam_env.slam.pose_graph import PoseGraph
from acslam_env.world import OccupancyGrid
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN

# inv(cov) / 2 = diag(1, 8, 27): a hallucinated edge of weight (1 · 8 · 27)^(1/3) = 6 at u = 0.
W6 = RewardSpec(odom_cov=np.diag([1 / 2, 1 / 16, 1 / 54]))
SPACED_1M = RewardSpec(node_spacing_m=1.0)
# The 6 m half-octagon: vertices at 0, a, 90°, 90° + a and 180°, a = 0.785398 (the code's π/4),
# so four triangles of angles a, 90° - a, a, 90° - a: 18 · 2 (sin a + cos a) ≈ 50.9 m².
A45 = 0.785398
FOOTPRINT_AREA_M2 = 36 * (math.sin(A45) + math.cos(A45))


# ----------------------------------------------------------------- (b) the footprints


def test_footprint_overlap_by_hand():
    a = footprint_overlap_area
    # The same pose: the whole footprint.
    assert a(0, 0, 0, 0, 0, 0)[0] == pytest.approx(FOOTPRINT_AREA_M2, rel=1e-9)
    assert a(1, 2, 0.3, 1, 2, 0.3)[0] == pytest.approx(FOOTPRINT_AREA_M2, rel=1e-9)
    # Opposite headings at one point: the half-octagon on the left of each, so only the line.
    assert a(0, 0, 0, 0, 0, math.pi)[0] == pytest.approx(0.0, abs=1e-9)
    # 1 m apart along the flat edge, and an arbitrary pair: against a dense raster of both.
    xs = np.linspace(-9.0, 9.0, 1801)
    X, Y = np.meshgrid(xs, xs)
    cell = (xs[1] - xs[0]) ** 2
    for pose1, pose2 in [
        ((0, 0, 0), (1.0, 0, 0)),
        ((0, 0, 0.7), (1.0, 2.0, 1.9)),
        ((0.5, -1.0, -2.5), (-0.5, 0.3, 2.0)),
    ]:
        got = a(*pose1, *pose2)[0]
        both = footprint_raster(X, Y, *pose1) & footprint_raster(X, Y, *pose2)
        assert got == pytest.approx(both.sum() * cell, rel=5e-3, abs=0.05)
    # Turning the whole pair turns nothing else: 1 m along the flat edge at any heading.
    side = a(0, 0, 0, 1.0, 0, 0)[0]
    assert 0 < side < FOOTPRINT_AREA_M2
    assert a(0, 0, math.pi / 2, 0.0, 1.0, math.pi / 2)[0] == pytest.approx(side, rel=1e-9)
    assert a(0, 0, -math.pi / 2, 0.0, -1.0, -math.pi / 2)[0] == pytest.approx(side, rel=1e-9)


def footprint_raster(X, Y, x, y, theta):
    """Points inside the footprint at (x, y, theta): within the octagon's chords, on the left."""
    c, s = math.cos(-theta), math.sin(-theta)
    lx, ly = c * (X - x) - s * (Y - y), s * (X - x) + c * (Y - y)
    verts = [
        (6.0, 0.0),
        (6 * math.cos(A45), 6 * math.sin(A45)),
        (0.0, 6.0),
        (-6 * math.sin(A45), 6 * math.cos(A45)),
        (-6.0, 0.0),
    ]
    ok = ly >= 0
    for (x0, y0), (x1, y1) in itertools.pairwise(verts):
        ok &= (x1 - x0) * (ly - y0) - (y1 - y0) * (lx - x0) >= 0
    return ok


# ------------------------------------------------------------- (c) closures by hand


def closure_graph():
    """22 nodes: 0 at (0, 0) heading west, 1 at (1, 0) heading east, 2..21 far away along
    y = 10; edge (0, 1) of information diag(10, 20, 30), (20, 21) diag(4, 2, 50), the rest I."""
    g = PoseGraph()
    g.add_node([0.0, 0.0, math.pi])
    g.add_node([1.0, 0.0, 0.0])
    for k in range(2, 21):
        g.add_node([10.0 + k, 10.0, 0.0])
    g.add_node([5.5, 0.0, 0.0])  # node 21, the last: the chain starts here
    for k in range(1, 22):
        info = {1: np.diag([10.0, 20.0, 30.0]), 21: np.diag([4.0, 2.0, 50.0])}.get(k, np.eye(3))
        g.add_edge(k - 1, k, [1.0, 0.0, 0.0], info)
    return g


def test_a_hallucinated_closure_by_hand():
    g = closure_graph()
    # P = 3 points: ceil(3 / 100) = 1 intermediate node (index 1) and the end (index 2), so the
    # new nodes are 22 at (0.5, 0) and 23 far away at (30, 30).
    path = np.array([[5.5, 0.0], [0.5, 0.0], [30.0, 30.0]])
    u, occ = np.array([0.0, 0.5]), np.array([0.1, 0.1])
    # Node 22 heads west (from node 21 at (5.5, 0)): its footprint is the half-octagon south of
    # it. Candidates: ids <= 22 - 21 = 1 within 2 m, nodes 0 (heading west, the same south
    # side, 0.5 m away: most of it shared) and 1 (heading east: the north side, only the line
    # y = 0 shared). So one closure, 0 -> 22, with
    # Ω = |diag(10, 20, 30) - diag(4, 2, 50)| · 1.5 · 0.1 · (22 - 0) / (22 + 1).
    li, lj, omega = hallucinated_loop_closures(g, path[1:], u, occ, W6)
    np.testing.assert_array_equal(li, [0])
    np.testing.assert_array_equal(lj, [22])
    scale = 1.5 * 0.1 * 22 / 23
    np.testing.assert_allclose(omega[0], np.diag([6.0, 18.0, 20.0]) * scale, rtol=1e-12)
    w_lc = (6 * 18 * 20) ** (1 / 3) * scale
    assert edge_weight(omega[0]) == pytest.approx(w_lc, rel=1e-12)

    # The grown graph: the cycle 0-1-...-21-22-0 and the pendant 22-23. A cycle's τ_w is the
    # product of its weights times the sum of their inverses; the pendant edge multiplies it.
    a, b = 6000 ** (1 / 3), 400 ** (1 / 3)  # edges (0, 1) and (20, 21); 19 edges of weight 1
    cycle = [a, *[1.0] * 19, b, 6.0, w_lc]  # ..., chain (21, 22) at u = 0, closure (0, 22)
    tau = 9.0 * math.prod(cycle) * sum(1 / w for w in cycle)  # chain (22, 23) at u = 0.5: 9
    expected = (24 * tau) ** (1 / 24)
    grown = hallucinated_graph(g, path, u, W6, occupied_fractions=occ)
    assert grown.num_nodes == 24 and grown.num_closures == 1
    assert d_optimality(*grown[:4]) == pytest.approx(expected, rel=1e-10)
    assert hallucinated_reward(
        g, path, u, W6, occupied_fractions=occ
    ).d_optimality == pytest.approx(expected, rel=1e-10)
    assert hallucinated_reward(g, path, u, W6, occupied_fractions=occ).num_closures == 1

    # At 3 % occupied or less: no closure, the pendant chain's reward.
    low = np.full(2, LOOP_CLOSURE_OCCUPIED_SHARE)
    assert hallucinated_loop_closures(g, path[1:], u, low, W6)[0].size == 0
    assert (
        hallucinated_reward(g, path, u, W6, occupied_fractions=low).d_optimality
        == hallucinated_reward(g, path, u, W6).d_optimality
    )


def test_the_first_edge_is_the_one_to_the_lowest_neighbour():
    # networkx's copy orders a node's neighbours by index: node 30's first edge is its loop
    # closure from node 5, not its odometry edge from 29; node 0's is its edge to node 1.
    g = PoseGraph()
    for k in range(31):
        g.add_node([0.1 * k, 0.0, 0.0])
    for k in range(1, 31):
        g.add_edge(k - 1, k, [0.1, 0.0, 0.0], np.eye(3) * k)
    g.add_edge(5, 30, [0.0, 0.0, 0.0], np.eye(3) * 99.0, "loop")
    info, has = first_edge_information(g)
    assert has.all()
    np.testing.assert_array_equal(info[0], np.eye(3) * 1)
    np.testing.assert_array_equal(info[7], np.eye(3) * 7)
    np.testing.assert_array_equal(info[30], np.eye(3) * 99.0)
    np.testing.assert_array_equal(info[5], np.eye(3) * 5)  # its own lower neighbour, 4
    assert not first_edge_information(one_node())[1].any()


def one_node():
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    return g


def test_closures_reach_back_only_more_than_20_ids_and_may_join_new_nodes():
    # A path once round a 6 m circle (37.7 m, counter-clockwise) and 7.5 m on: the second
    # lap's nodes, heading as the first lap's did, overlap them and close loops with them.
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    g.add_node([0.5, 0.0, 0.0])
    g.add_edge(0, 1, [0.5, 0.0, 0.0], np.diag([10.0, 20.0, 30.0]))
    t = np.linspace(0.0, 2 * math.pi, 2001)[:-1]
    loop = np.column_stack([0.5 + 6 * np.sin(t), 6 - 6 * np.cos(t)])  # a 37.7 m circle, CCW
    path = np.vstack([loop, loop[:400]])  # once round and on: the second lap meets the first
    idx = path_node_indices(path, node_spacing_m=1.0)
    m = len(idx)
    u, occ = np.zeros(m), np.full(m, 0.2)
    li, lj, _ = hallucinated_loop_closures(g, path[idx], u, occ)
    assert len(li) > 0
    assert (li <= lj - 21).all()  # more than 20 ids back
    assert (li >= 2).any()  # some join new nodes of the first lap
    # A new node j's first edge is its chain edge, (1 + u) odom_cov⁻¹ / 2.
    grown = hallucinated_graph(g, path, u, SPACED_1M, occupied_fractions=occ)
    assert grown.num_closures == len(li)
    fast = hallucinated_reward(g, path, u, SPACED_1M, occupied_fractions=occ).d_optimality
    assert fast == pytest.approx(d_optimality(*grown[:4]), rel=1e-10)


def test_the_reward_equals_the_explicit_graph_with_and_without_closures():
    rng = np.random.default_rng(7)
    g = PoseGraph()
    # A robot that went round a 5 m square twice: 80 keyframes, closures between the laps.
    corners = np.array([[0, 0], [5, 0], [5, 5], [0, 5], [0, 0]], dtype=float)
    lap = np.vstack([np.linspace(corners[i], corners[i + 1], 10, endpoint=False) for i in range(4)])
    xy = np.vstack([lap, lap + 0.1])
    heading = np.arctan2(*np.diff(np.vstack([xy, xy[:1]]), axis=0).T[::-1])
    for (x, y), th in zip(xy, heading, strict=True):
        g.add_node([x, y, th])
    for k in range(1, len(xy)):
        a = rng.normal(size=(3, 3))
        g.add_edge(k - 1, k, [0.5, 0.0, 0.0], a @ a.T + np.eye(3) * rng.uniform(1, 100))
    for i in (3, 17, 25):
        g.add_edge(i, i + 40, [0.0, 0.0, 0.0], np.diag(rng.uniform(10, 1e4, 3)), "loop")
    # A path round the square once more, 0.05 m steps, nodes every metre.
    path = (
        np.vstack([np.linspace(corners[i], corners[i + 1], 100, endpoint=False) for i in range(4)])
        + 0.05
    )
    m = len(path_node_indices(path, node_spacing_m=1.0))
    u, occ = rng.uniform(0, 1, m), rng.uniform(0.0, 0.2, m)
    grown = hallucinated_graph(g, path, u, SPACED_1M, occupied_fractions=occ)
    assert grown.num_closures > 0
    assert hallucinated_reward(
        g, path, u, SPACED_1M, occupied_fractions=occ
    ).d_optimality == pytest.approx(d_optimality(*grown[:4]), rel=1e-10)
    plain = hallucinated_graph(g, path, u, SPACED_1M)
    assert plain.num_closures == 0
    reward = hallucinated_reward(g, path, u, SPACED_1M).d_optimality
    assert reward == pytest.approx(d_optimality(*plain[:4]), rel=1e-10)
    # The closures add spanning trees: a larger reward than the pendant chain's.
    assert d_optimality(*grown[:4]) > reward


def test_occupied_share_of_a_disc_by_hand():
    cells = np.full((5, 5), FREE, dtype=np.int8)
    cells[0, :] = OCCUPIED  # the bottom row
    cells[4, :] = UNKNOWN
    grid = OccupancyGrid(cells, 1.0, (0.0, 0.0))
    # A disc of radius 1 cell around the centre cell (2, 2): 5 cells, none occupied; around
    # (1, 2): (0, 2) occupied, 1 of 5.
    u, occ = unknown_and_occupied_fractions(grid, np.array([[2.5, 2.5], [2.5, 1.5]]), 1.0)
    np.testing.assert_allclose(occ, [0.0, 0.2])
    np.testing.assert_allclose(u, unknown_fraction(grid, np.array([[2.5, 2.5], [2.5, 1.5]]), 1.0))
    # Off the grid counts as unknown, not occupied: around (-1, 0), four cells off the grid
    # and (0, 0), occupied.
    u, occ = unknown_and_occupied_fractions(grid, np.array([[0.5, -0.5]]), 1.0)
    np.testing.assert_allclose(occ, [0.2])
    np.testing.assert_allclose(u, [0.8])
