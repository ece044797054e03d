"""D-optimality of pose graphs: edge weights and spanning-tree counts worked out by hand."""

import itertools

import numpy as np
import pytest

from acslam_env.slam.d_optimality import (
    d_optimality,
    edge_weight,
    graph_d_optimality,
    log_spanning_tree_count,
    weighted_laplacian,
)
from acslam_env.slam.pose_graph import PoseGraph


def tree_count(num_nodes, edges, weights=None):
    """τ_w from ``log_spanning_tree_count`` for an edge list [(i, j), ...]."""
    edges = np.array(edges, dtype=np.int64).reshape(-1, 2)
    w = np.ones(len(edges)) if weights is None else np.asarray(weights, dtype=np.float64)
    return np.exp(log_spanning_tree_count(num_nodes, edges[:, 0], edges[:, 1], w))


# ----------------------------------------------------------------- unweighted spanning-tree counts


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7])
def test_complete_graph_has_cayley_count(n):
    # Cayley's formula: K_n has n^(n-2) spanning trees.
    edges = list(itertools.combinations(range(n), 2))
    assert tree_count(n, edges) == pytest.approx(n ** (n - 2), rel=1e-10)


@pytest.mark.parametrize("n", [3, 4, 5, 8, 20])
def test_cycle_has_n_trees(n):
    # Removing any one of the n edges of C_n leaves a spanning path; nothing else is a tree.
    edges = [(k, (k + 1) % n) for k in range(n)]
    assert tree_count(n, edges) == pytest.approx(n, rel=1e-10)


def test_path_has_one_tree_and_a_single_node_has_one():
    assert tree_count(6, [(k, k + 1) for k in range(5)]) == pytest.approx(1.0, abs=1e-12)
    assert log_spanning_tree_count(1, np.zeros(0, int), np.zeros(0, int), np.zeros(0)) == 0.0


def test_two_by_three_grid_has_15_trees():
    # 0-1-2 over 3-4-5: 7 edges, 6 nodes, so a tree drops 2 edges. Of the C(7,2) = 21 pairs,
    # the 6 that leave a cycle are: both from the left square's private edges {0-3, 0-1, 3-4}
    # (3 pairs) or both from the right square's {1-2, 2-5, 4-5} (3 pairs): 21 - 6 = 15.
    edges = [(0, 1), (1, 2), (3, 4), (4, 5), (0, 3), (1, 4), (2, 5)]
    assert tree_count(6, edges) == pytest.approx(15.0, rel=1e-10)


def test_k4_minus_an_edge_has_8_trees():
    # K_4 has 16 trees; by symmetry each of its 6 edges lies in 16·3/6 = 8 of them, so removing
    # one edge leaves 16 - 8 = 8.
    edges = [e for e in itertools.combinations(range(4), 2) if e != (0, 1)]
    assert tree_count(4, edges) == pytest.approx(8.0, rel=1e-10)


# ----------------------------------------------------------------- weighted counts


def test_weighted_triangle():
    # Trees of a triangle: any two of its edges: τ = ab + bc + ca.
    a, b, c = 2.0, 3.0, 5.0
    assert tree_count(3, [(0, 1), (1, 2), (2, 0)], [a, b, c]) == pytest.approx(
        a * b + b * c + c * a, rel=1e-12
    )


def test_weighted_four_cycle():
    # Trees of C_4: drop one edge, keep the other three.
    w1, w2, w3, w4 = 0.5, 2.0, 3.0, 7.0
    expected = w1 * w2 * w3 + w1 * w2 * w4 + w1 * w3 * w4 + w2 * w3 * w4
    got = tree_count(4, [(0, 1), (1, 2), (2, 3), (3, 0)], [w1, w2, w3, w4])
    assert got == pytest.approx(expected, rel=1e-12)


def test_parallel_edges_add_and_self_loops_are_ignored():
    # Two parallel edges of weights 2 and 3 are one edge of weight 5; a self-loop adds nothing.
    got = tree_count(3, [(0, 1), (1, 0), (1, 2), (2, 2)], [2.0, 3.0, 4.0, 100.0])
    assert got == pytest.approx(5.0 * 4.0, rel=1e-12)


def test_laplacian_entries():
    L = weighted_laplacian(
        4, np.array([0, 1, 0, 2, 3]), np.array([1, 2, 1, 2, 0]), np.array([2.0, 3.0, 1.0, 9.0, 4.0])
    )
    expected = np.array(
        [
            [7.0, -3.0, 0.0, -4.0],
            [-3.0, 6.0, -3.0, 0.0],
            [0.0, -3.0, 3.0, 0.0],
            [-4.0, 0.0, 0.0, 4.0],
        ]
    )
    assert L.format == "csc"
    np.testing.assert_allclose(L.toarray(), expected)


def test_matches_a_dense_determinant_on_a_random_graph_whichever_node_is_removed():
    rng = np.random.default_rng(3)
    n = 30
    ei = np.r_[np.arange(n - 1), rng.integers(0, n, 40)]
    ej = np.r_[np.arange(1, n), rng.integers(0, n, 40)]
    w = rng.uniform(0.1, 50.0, len(ei))
    L = weighted_laplacian(n, ei, ej, w).toarray()
    t = log_spanning_tree_count(n, ei, ej, w)
    for removed in (0, 7, n - 1):
        keep = np.arange(n) != removed
        sign, logdet = np.linalg.slogdet(L[np.ix_(keep, keep)])
        assert sign == 1.0 and logdet == pytest.approx(t, rel=1e-10)


# ----------------------------------------------------------------- disconnected graphs


def test_disconnected_graph_has_no_tree():
    ei, ej, w = np.array([0, 2]), np.array([1, 3]), np.ones(2)
    assert log_spanning_tree_count(4, ei, ej, w) == -np.inf
    assert d_optimality(4, ei, ej, w) == 0.0
    # An isolated node, and an edge of zero weight, disconnect just the same.
    assert log_spanning_tree_count(3, np.array([0]), np.array([1]), np.ones(1)) == -np.inf
    assert log_spanning_tree_count(2, np.array([0]), np.array([1]), np.zeros(1)) == -np.inf


# ----------------------------------------------------------------- edge weights and the criterion


def test_edge_weight_of_a_diagonal_information():
    # exp((log 4 + log 9 + log 16) / 3) = (4 · 9 · 16)^(1/3) = 576^(1/3) ≈ 8.320
    assert edge_weight(np.diag([4.0, 9.0, 16.0])) == pytest.approx(576.0 ** (1 / 3), rel=1e-12)


def test_edge_weight_drops_tiny_eigenvalues_but_still_divides_by_three():
    # Placed's quirk: the 0 eigenvalue is skipped, the sum still divided by 3:
    # exp((log 8 + log 1) / 3) = 8^(1/3) = 2.
    assert edge_weight(np.diag([8.0, 1.0, 0.0])) == pytest.approx(2.0, rel=1e-12)
    assert edge_weight(np.diag([8.0, 1.0, 1e-9])) == pytest.approx(2.0, rel=1e-12)


def test_edge_weight_is_rotation_invariant_and_vectorised():
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    infos = np.stack(
        [
            np.diag([4.0, 9.0, 16.0]),
            R @ np.diag([4.0, 9.0, 16.0]) @ R.T,
            np.diag([8.0, 1.0, 0.0]),
            5.0 * np.eye(3),
        ]
    )
    w = edge_weight(infos)
    assert isinstance(w, np.ndarray) and w.shape == (4,)
    np.testing.assert_allclose(w, [576.0 ** (1 / 3), 576.0 ** (1 / 3), 2.0, 5.0], rtol=1e-12)


def test_d_optimality_by_hand():
    # One edge of weight 8 between 2 nodes: τ = 8, (n τ)^(1/n) = (2 · 8)^(1/2) = 4.
    assert d_optimality(2, np.array([0]), np.array([1]), np.array([8.0])) == pytest.approx(4.0)
    # Unit triangle: τ = 3, (3 · 3)^(1/3) = 9^(1/3).
    tri = np.array([0, 1, 2]), np.array([1, 2, 0]), np.ones(3)
    assert d_optimality(3, *tri) == pytest.approx(9.0 ** (1 / 3), rel=1e-12)


def test_graph_d_optimality_of_a_pose_graph():
    g = PoseGraph()
    for x in (0.0, 1.0, 2.0):
        g.add_node([x, 0.0, 0.0])
    g.add_edge(0, 1, [1.0, 0.0, 0.0], np.diag([1.0, 1.0, 8.0]), "odometry")  # w = 8^(1/3) = 2
    g.add_edge(1, 2, [1.0, 0.0, 0.0], 8.0 * np.eye(3), "odometry")  # w = 8
    # A path: τ = 2 · 8 = 16, so (3 · 16)^(1/3) = 48^(1/3).
    assert graph_d_optimality(g) == pytest.approx(48.0 ** (1 / 3), rel=1e-12)
    # A loop closure 2 -> 0 of weight 4 makes a triangle: τ = 2·8 + 8·4 + 4·2 = 56.
    g.add_edge(2, 0, [-2.0, 0.0, 0.0], 4.0 * np.eye(3), "loop")
    assert graph_d_optimality(g) == pytest.approx(168.0 ** (1 / 3), rel=1e-12)


# ----------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("n", "ei", "ej", "w", "message"),
    [
        (0, [], [], [], "num_nodes"),
        (3, [0, 1], [1], [1.0, 1.0], "one length"),
        (3, [0, 1], [1, 3], [1.0, 1.0], r"\[0, 3\)"),
        (3, [0, -1], [1, 2], [1.0, 1.0], r"\[0, 3\)"),
        (3, [0, 1], [1, 2], [1.0, -1.0], ">= 0"),
        (3, [0, 1], [1, 2], [1.0, np.nan], "finite"),
        (3, [0, 1], [1, 2], [1.0, 1.0, 1.0], "shape"),
        (3, [0.0, 1.0], [1.0, 2.0], [1.0, 1.0], "integers"),
    ],
)
def test_bad_input_raises_value_error(n, ei, ej, w, message):
    with pytest.raises(ValueError, match=message):
        log_spanning_tree_count(n, np.array(ei), np.array(ej), np.array(w))


def test_bad_information_raises_value_error():
    with pytest.raises(ValueError, match="shape"):
        edge_weight(np.ones((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        edge_weight(np.diag([1.0, np.inf, 1.0]))
