"""The hallucinated chain (``acslam_env.reward.chain``): where its nodes lie, its edges'
weights and the D-optimality of the grown graph, with values worked out by hand."""

import math

import numpy as np
import pytest

from acslam_env.reward import (
    ODOM_COV,
    RewardSpec,
    hallucinated_graph,
    hallucinated_node_indices,
    hallucinated_reward,
    path_node_indices,
)
from acslam_env.slam.d_optimality import d_optimality
from acslam_env.slam.pose_graph import PoseGraph

# inv(cov) / 2 = diag(1, 8, 27): a hallucinated edge of weight (1 · 8 · 27)^(1/3) = 6 at u = 0.
W6 = RewardSpec(odom_cov=np.diag([1 / 2, 1 / 16, 1 / 54]))


def chain_graph(diagonals):
    """Nodes 0..len(diagonals) on the x axis, edge k-1 -> k of information diag(diagonals[k])."""
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    for k, diag in enumerate(diagonals, start=1):
        g.add_node([float(k), 0.0, 0.0])
        g.add_edge(k - 1, k, [1.0, 0.0, 0.0], np.diag(diag))
    return g


def one_node_graph():
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    return g


def straight_path(num_points):
    return np.column_stack([np.linspace(2.0, 7.0, num_points), np.zeros(num_points)])


# ------------------------------------------------------------------------- (a) by hand


def test_path_graph_plus_hallucination_by_hand():
    # Existing path 0-1-2 with weights (1·8·27)^(1/3) = 6 and (2·4·8)^(1/3) = 4. A path of
    # P = 5 points gets ceil(5/100) + 1 = 2 new nodes, weights 6·(1 + 0) = 6 and 6·(1 + 0.5) = 9.
    # The grown graph is the path 0-1-2-3-4: τ_w = 6 · 4 · 6 · 9 = 1296, n = 5.
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    reward = hallucinated_reward(g, straight_path(5), [0.0, 0.5], W6).d_optimality
    assert reward == pytest.approx((5 * 1296) ** (1 / 5), rel=1e-12)


def test_pendant_chain_on_a_triangle_by_hand():
    # Triangle 0-1-2, weights 6, 4 and 1 (the loop 0-2 of information I): τ_w = 6·4 + 6·1 + 4·1
    # = 34. The hallucinated chain hangs from node 2 (the last): its edges are bridges, in every
    # tree, so τ_w = 34 · 6 · 9 = 1836 and the reward is (5 · 1836)^(1/5).
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    g.add_edge(0, 2, [2.0, 0.0, 0.0], np.eye(3), "loop")
    path, u = straight_path(5), [0.0, 0.5]
    expected = (5 * 1836) ** (1 / 5)
    assert hallucinated_reward(g, path, u, W6).d_optimality == pytest.approx(expected, rel=1e-12)
    grown = hallucinated_graph(g, path, u, W6)
    assert grown.num_nodes == 5
    np.testing.assert_array_equal(grown.edge_i[-2:], [2, 3])  # chained from the last node
    np.testing.assert_array_equal(grown.edge_j[-2:], [3, 4])
    np.testing.assert_allclose(grown.weights, [6, 4, 1, 6, 9], rtol=1e-12)
    assert d_optimality(*grown[:4]) == pytest.approx(expected, rel=1e-12)


def test_default_odometry_information_by_hand():
    # Ω = inv(ODOM_COV) / 2 has det = 1 / (2³ det ODOM_COV), det ODOM_COV =
    # 0.008 · (0.04² - 0.001²) = 1.2792e-5, so its weight is (1 / 1.02336e-4)^(1/3) ≈ 21.38.
    w = (1.0 / (8 * 0.008 * (0.04**2 - 0.001**2))) ** (1 / 3)
    assert ODOM_COV[0, 1] == 0.001 and ODOM_COV[2, 2] == 0.008
    grown = hallucinated_graph(one_node_graph(), straight_path(3), [0.0, 1.0])
    np.testing.assert_allclose(grown.weights, [w, 2 * w], rtol=1e-12)
    # One old node and a chain of two: τ_w = w · 2w, n = 3.
    reward = hallucinated_reward(one_node_graph(), straight_path(3), [0.0, 1.0]).d_optimality
    assert reward == pytest.approx((3 * 2 * w * w) ** (1 / 3), rel=1e-12)


def test_fast_reward_equals_the_direct_one_on_a_graph_with_loops():
    rng = np.random.default_rng(3)
    g = PoseGraph()
    for k in range(40):
        g.add_node([0.3 * k, 0.0, 0.0])
    for k in range(1, 40):
        a = rng.normal(size=(3, 3))
        g.add_edge(k - 1, k, [0.3, 0.0, 0.0], a @ a.T + np.eye(3) * rng.uniform(1, 100))
    for i, j in [(0, 25), (3, 30), (10, 39), (5, 21)]:
        g.add_edge(i, j, [0.0, 0.0, 0.0], np.diag(rng.uniform(10, 1e4, 3)), "loop")
    path = straight_path(333)
    u = rng.uniform(0, 1, len(hallucinated_node_indices(333)))
    direct = d_optimality(*hallucinated_graph(g, path, u)[:4])
    assert hallucinated_reward(g, path, u).d_optimality == pytest.approx(direct, rel=1e-10)


# ---------------------------------------------------------------------- (b) node count


@pytest.mark.parametrize(
    ("points", "expected"),
    [
        (1, [0, 0]),
        (2, [0, 1]),
        (5, [2, 4]),
        (100, [49, 99]),
        (101, [33, 66, 100]),
        (250, [62, 124, 186, 249]),
    ],
)
def test_ceil_p_over_100_nodes_plus_one_at_the_end(points, expected):
    idx = hallucinated_node_indices(points)
    assert len(idx) == math.ceil(points / 100) + 1
    np.testing.assert_array_equal(idx, expected)


def test_a_longer_path_adds_more_nodes_to_the_graph():
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    for points in (5, 150, 250, 1000):
        m = math.ceil(points / 100) + 1
        grown = hallucinated_graph(g, straight_path(points), np.zeros(m))
        assert grown.num_nodes == g.num_nodes + m
        assert len(grown.edge_i) == g.num_edges + m
        path = straight_path(points)
        np.testing.assert_array_equal(grown.nodes_xy_m[-1], path[-1])  # one at the path's end
    with pytest.raises(ValueError, match="3 unknown fractions"):
        hallucinated_reward(g, straight_path(150), np.zeros(2))


# ---------------------------------------------------------------- (c) unknown fraction


def test_more_unknown_space_gives_a_larger_reward():
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    path = straight_path(250)  # 4 nodes
    low = hallucinated_reward(g, path, np.full(4, 0.2)).d_optimality
    high = hallucinated_reward(g, path, np.full(4, 0.8)).d_optimality
    one_more = hallucinated_reward(g, path, [0.2, 0.2, 0.9, 0.2]).d_optimality
    assert low < one_more < high


def line(length_m, step_m=0.05, start=(0.0, 0.0)):
    n = round(length_m / step_m)
    return np.column_stack([start[0] + step_m * np.arange(n + 1), np.full(n + 1, start[1])])


# --------------------------------------------------------------------- (a) node spacing


@pytest.mark.parametrize(
    ("length_m", "spacing_m", "intermediate"),
    [
        (5.0, 1.0, 5),
        (5.0, 0.5, 10),
        (5.05, 1.0, 6),
        (0.3, 1.0, 1),
        (12.0, 5.0, 3),
    ],
)
def test_one_node_per_spacing_of_path_then_one_at_its_end(length_m, spacing_m, intermediate):
    path = line(length_m)
    idx = path_node_indices(path, node_spacing_m=spacing_m)
    assert len(idx) == intermediate + 1
    np.testing.assert_array_equal(
        idx, hallucinated_node_indices(len(path), num_intermediate=intermediate)
    )
    assert idx[-1] == len(path) - 1


def test_a_5_m_path_at_1_m_gets_nodes_every_metre_by_hand():
    # 101 points 5 cm apart: 5 intermediate nodes at floor(k · 100 / 6), k = 1..5, then the end.
    idx = path_node_indices(line(5.0), node_spacing_m=1.0)
    np.testing.assert_array_equal(idx, [16, 33, 50, 66, 83, 100])
    # Diagonal steps count their length: 10 steps of 5√2 cm = 0.707 m, 2 nodes at 0.5 m.
    diagonal = np.column_stack([0.05 * np.arange(11), 0.05 * np.arange(11)])
    assert len(path_node_indices(diagonal, node_spacing_m=0.5)) == 3
    # No spacing: the public code's ceil(P / 100), unchanged.
    for points in (1, 5, 101, 250):
        np.testing.assert_array_equal(
            path_node_indices(line(0.05 * (points - 1))), hallucinated_node_indices(points)
        )
