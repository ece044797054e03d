"""The "modern D-optimality" of a pose graph, from its weighted number of spanning trees.

References:
    J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying
    Graph Structure", IROS 2021 (the criterion, and the edge weights of its public code,
    ``ExplORB-SLAM/src/decision_maker/src/python/WeightedPoseGraph.py``).
    K. Khosoussi, M. Giamou, G. S. Sukhatme, S. Huang, G. Dissanayake, J. P. How, "Reliable Graphs
    for SLAM", IJRR 2019 (why the weighted tree count τ_w of the graph tracks det of the Fisher
    information of the whole pose graph).

Each edge k gets a scalar weight w_k, the D-optimality of its own information matrix Ω_k. The
weighted Laplacian L_w = Σ_k w_k (e_i - e_j)(e_i - e_j)ᵀ of the N-node graph has, by Kirchhoff's
matrix-tree theorem, det(L̃_w) = τ_w (the sum over spanning trees of the product of their edge
weights) for L̃_w, L_w with one node's row and column removed (the anchored Laplacian). Placed's
graph criterion is (n · τ_w)^(1/n) with n = N.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

if TYPE_CHECKING:
    from acslam_env.slam.pose_graph import PoseGraph

# Placed's code drops eigenvalues at or below this before taking logs (so a rank-deficient Ω still
# gets a finite weight) [same units as Ω].
EIGENVALUE_FLOOR = 1e-8


def edge_weight(information: np.ndarray) -> float | np.ndarray:
    """D-optimality of one or many information matrices: w = exp(Σ_k log λ_k / d).

    λ_k are the eigenvalues of Ω (``np.linalg.eigvalsh``, Ω is symmetric) and d its size (3 for
    SE(2)), so w = det(Ω)^(1/d) for a positive definite Ω: the geometric mean of its eigenvalues,
    in the units of Ω.

    Quirk kept from Placed's public code: only eigenvalues > 1e-8 (``EIGENVALUE_FLOOR``) enter
    the sum, but it is still divided by d, not by the number of eigenvalues kept. So
    diag(8, 1, 0) gives exp((log 8 + log 1) / 3) = 2, not the 2.83 of the two kept eigenvalues;
    a matrix with no eigenvalue above the floor gets w = exp(0) = 1.

    Args:
        information: Ω, shape (d, d) or (E, d, d), symmetric.

    Returns:
        w as a float for one matrix, or an (E,) array.
    """
    omega = np.asarray(information, dtype=np.float64)
    if omega.ndim not in (2, 3) or omega.shape[-1] != omega.shape[-2] or omega.shape[-1] == 0:
        raise ValueError(f"information must have shape (d, d) or (E, d, d), got {omega.shape}")
    if not np.isfinite(omega).all():
        raise ValueError("information must be finite")
    d = omega.shape[-1]
    lam = np.linalg.eigvalsh(omega)
    # log of the kept eigenvalues, 0 (a factor 1) for the dropped ones.
    logs = np.log(np.where(lam > EIGENVALUE_FLOOR, lam, 1.0))
    w = np.exp(logs.sum(axis=-1) / d)
    return float(w) if omega.ndim == 2 else w


def weighted_laplacian(
    num_nodes: int, edge_i: np.ndarray, edge_j: np.ndarray, weights: np.ndarray
) -> sp.csc_matrix:
    """L_w = D - W, shape (N, N): W_ij = Σ of the weights of the edges between i and j.

    Parallel edges add up (their weights sum); self-loops (i == j) are ignored, as they add
    nothing to a Laplacian.

    Args:
        num_nodes: N >= 1.
        edge_i, edge_j: endpoints, shape (E,), integers in [0, N).
        weights: w_k >= 0, shape (E,) (or a scalar for all edges).
    """
    ei, ej, w = _check_edges(num_nodes, edge_i, edge_j, weights)
    keep = ei != ej
    ei, ej, w = ei[keep], ej[keep], w[keep]
    n = int(num_nodes)
    diag = np.bincount(ei, weights=w, minlength=n) + np.bincount(ej, weights=w, minlength=n)
    rows = np.concatenate([ei, ej, np.arange(n)])
    cols = np.concatenate([ej, ei, np.arange(n)])
    data = np.concatenate([-w, -w, diag])
    # The COO -> CSC conversion sums duplicate entries: that is where parallel edges add up.
    return sp.coo_matrix((data, (rows, cols)), shape=(n, n)).tocsc()


def log_spanning_tree_count(
    num_nodes: int, edge_i: np.ndarray, edge_j: np.ndarray, weights: np.ndarray
) -> float:
    """t = log τ_w = log det(L̃_w), L̃_w the Laplacian without node 0's row and column.

    Kirchhoff's matrix-tree theorem: det(L̃_w) is the weighted number of spanning trees τ_w, the
    same whichever node is removed. For a connected graph L̃_w is symmetric positive definite, so
    its sparse LU (SuperLU, symmetric mode, no off-diagonal pivoting) gives
    log det = Σ log |U_kk| without forming a dense matrix.

    Returns:
        t (dimensionless for unit weights; log of weight^(N-1) otherwise); 0.0 for a single
        node (one, empty, spanning tree); -inf when the graph (over edges of positive weight)
        is disconnected, since then τ_w = 0.
    """
    L = weighted_laplacian(num_nodes, edge_i, edge_j, weights)
    n = int(num_nodes)
    if n == 1:
        return 0.0
    # Connectivity first: a disconnected graph makes L̃_w singular, and LU would then fail or
    # return a meaningless tiny pivot instead of the exact answer, τ_w = 0.
    adjacency = L.copy()
    adjacency.setdiag(0.0)
    adjacency.eliminate_zeros()
    num_components, _ = connected_components(adjacency, directed=False)
    if num_components > 1:
        return float("-inf")
    reduced = L[1:, 1:].tocsc()
    lu = spla.splu(
        reduced,
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    return float(np.sum(np.log(np.abs(lu.U.diagonal()))))


def d_optimality(
    num_nodes: int, edge_i: np.ndarray, edge_j: np.ndarray, weights: np.ndarray
) -> float:
    """Placed's graph criterion (n · τ_w)^(1/n) = exp((log n + t) / n), n = N the node count.

    Larger is better (more, and more informative, independent paths between the poses). 0.0
    for a disconnected graph.
    """
    t = log_spanning_tree_count(num_nodes, edge_i, edge_j, weights)
    n = int(num_nodes)
    return float(np.exp((np.log(n) + t) / n))


def graph_d_optimality(graph: PoseGraph) -> float:
    """``d_optimality`` of a ``PoseGraph``, each edge weighted by ``edge_weight`` of its Ω."""
    if graph.num_nodes == 0:
        raise ValueError("the pose graph has no nodes")
    weights = np.atleast_1d(edge_weight(graph.edge_info)) if graph.num_edges else np.zeros(0)
    return d_optimality(graph.num_nodes, graph.edge_i, graph.edge_j, weights)


def _check_edges(
    num_nodes: int, edge_i: np.ndarray, edge_j: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated int64 endpoints and float64 weights, each shape (E,)."""
    if isinstance(num_nodes, bool) or not isinstance(num_nodes, (int, np.integer)):
        raise ValueError(f"num_nodes must be an int, got {num_nodes!r}")
    if num_nodes < 1:
        raise ValueError(f"num_nodes must be >= 1, got {num_nodes}")
    ei = np.asarray(edge_i)
    ej = np.asarray(edge_j)
    if ei.ndim != 1 or ej.shape != ei.shape:
        raise ValueError(
            f"edge_i and edge_j must be 1-D of one length, got {ei.shape} and {ej.shape}"
        )
    if ei.size and not (
        np.issubdtype(ei.dtype, np.integer) and np.issubdtype(ej.dtype, np.integer)
    ):
        raise ValueError(f"edge_i and edge_j must be integers, got {ei.dtype} and {ej.dtype}")
    ei = ei.astype(np.int64)
    ej = ej.astype(np.int64)
    if ei.size and (min(ei.min(), ej.min()) < 0 or max(ei.max(), ej.max()) >= num_nodes):
        raise ValueError(f"edge endpoints must be in [0, {num_nodes}), some are not")
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 0 and w.shape != ei.shape:
        raise ValueError(f"weights must be a scalar or have shape {ei.shape}, got {w.shape}")
    w = np.broadcast_to(w, ei.shape)
    if not (np.isfinite(w).all() and (w >= 0).all()):
        raise ValueError("weights must be finite and >= 0")
    return ei, ej, np.ascontiguousarray(w)
