"""Placed's hallucinated loop closures: from each hallucinated node to the nodes it overlaps.

Reference: J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the
Underlying Graph Structure", IROS 2021; its public code (``controller_graphD.py``,
``hallucinateGraph``, and ``weighted_pose_graph_class.py``, ``find_overlapping_neighbors``).

Optionally (``RewardSpec.loop_closures``; the env's ``hallucination_loop_closures``), the grown
graph of ``acslam_env.reward.chain`` gets the code's hallucinated loop closures too: from each
new node to the old (or earlier new) nodes whose footprints it overlaps
(``acslam_env.reward.footprint``), where more than 3 % of the map around it is occupied.

Quirks of the public code, kept: the closures' information is the element-wise
|Ω_j - Ω_last| of two first edges (``first_edge_information``), not a measurement's, and its
weight keeps only the eigenvalues above 1e-8 (a zero Ω weighs 1); the footprint is the code's
6 m half-octagon on the node's *left* (headings 0 to 180 degrees from its own), its heading the
direction from the node before it. networkx's ``Graph`` keeps only the last of two parallel
edges (``first_edge_information`` reads it so).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from acslam_env.reward.footprint import FOOTPRINT_AREA_M2, footprint_overlap_area
from acslam_env.reward.spec import DEFAULT_SPEC, RewardSpec

if TYPE_CHECKING:
    from acslam_env.slam.pose_graph import PoseGraph

__all__ = [
    "LOOP_CLOSURE_GAIN",
    "LOOP_CLOSURE_MIN_NODE_GAP",
    "LOOP_CLOSURE_MIN_OVERLAP",
    "LOOP_CLOSURE_OCCUPIED_SHARE",
    "LOOP_CLOSURE_RADIUS_M",
    "first_edge_information",
    "hallucinated_loop_closures",
]

LOOP_CLOSURE_OCCUPIED_SHARE = 0.03  # closures only where > 3 % is occupied ("LC_info_i > 0.03")
LOOP_CLOSURE_RADIUS_M = 2.0  # candidates within 2 m ("find_overlapping_neighbors(id_new, 2.0)")
LOOP_CLOSURE_MIN_NODE_GAP = 20  # ... and more than 20 ids back ("th = index - 20")
LOOP_CLOSURE_MIN_OVERLAP = 0.15  # footprints overlapping by > 15 % ("A > 0.15 * polygon1.area")
LOOP_CLOSURE_GAIN = 1.5  # Ω = |Ω_j - Ω_last| · 1.5 · loop_diff · occupied share


def _check_occupied(occupied_fractions: np.ndarray, m: int) -> np.ndarray:
    occ = np.asarray(occupied_fractions, dtype=np.float64).reshape(-1)
    if len(occ) != m:
        raise ValueError(f"{m} hallucinated nodes need {m} occupied fractions; got {len(occ)}")
    if not (np.isfinite(occ).all() and (occ >= 0).all() and (occ <= 1).all()):
        raise ValueError("occupied fractions must lie in [0, 1]")
    return occ


def first_edge_information(graph: PoseGraph) -> tuple[np.ndarray, np.ndarray]:
    """The information of each node's "first edge", as the public code reads it.

    ``G_frontier.graph.edges([j], 'information')`` lists node j's edges in networkx's
    adjacency order, and the code takes the first. ``G_frontier`` is a copy
    (``nx.Graph(G.graph)``), which networkx rebuilds node by node in index order, so a node's
    neighbours are ordered by their index first: its first edge is the one to its
    lowest-numbered neighbour when that neighbour has a lower number than the node (for a
    keyframe, its odometry edge from the previous one, or an older loop closure when it has
    one), else its first edge in the graph's order (node 0: to node 1). Of parallel edges
    networkx keeps the last.

    Returns:
        ((N, 3, 3) the informations, zero for a node without edges; (N,) bool, has an edge).
    """
    n, e = graph.num_nodes, graph.num_edges
    ei, ej = graph.edge_i, graph.edge_j
    lo, hi = np.minimum(ei, ej), np.maximum(ei, ej)
    order = np.arange(e, dtype=np.int64)
    proper = lo != hi  # a self-loop adds nothing (and the graph has none)
    lowest = np.full(n, n, dtype=np.int64)
    np.minimum.at(lowest, hi[proper], lo[proper])
    partner = np.where(lowest < n, lowest, -1)
    # Nodes without a lower neighbour: the partner of their first edge in the graph's order.
    first = np.full(n, e, dtype=np.int64)
    np.minimum.at(first, lo[proper], order[proper])
    upper = (partner < 0) & (first < e)
    partner[upper] = hi[first[upper]]
    # The last edge joining each node to its partner (networkx keeps the last data).
    chosen = np.full(n, -1, dtype=np.int64)
    for a, b in ((hi, lo), (lo, hi)):  # node a, other end b
        hit = proper & (partner[a] == b)
        np.maximum.at(chosen, a[hit], order[hit])
    has = chosen >= 0
    info = np.zeros((n, 3, 3))
    info[has] = graph.edge_info[chosen[has]]
    return info, has


def hallucinated_loop_closures(
    graph: PoseGraph,
    nodes_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    occupied_fractions: np.ndarray,
    spec: RewardSpec = DEFAULT_SPEC,
    first_edge_info: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Placed's hallucinated loop closures along a hallucinated chain (``hallucinateGraph``).

    The new node k (id N + k, at x_k, heading θ_k = atan2 of its step from the node before
    it, node N - 1 for the first) closes a loop with every node j, old or new, that
    ``find_overlapping_neighbors(N + k, 2.0)`` returns: j <= N + k - 21 (more than
    ``LOOP_CLOSURE_MIN_NODE_GAP`` ids back), within ``LOOP_CLOSURE_RADIUS_M`` of x_k, whose
    footprint overlaps node k's by more than ``LOOP_CLOSURE_MIN_OVERLAP`` of its area
    (``footprint_overlap_area``), provided the occupied share o_k around x_k exceeds
    ``LOOP_CLOSURE_OCCUPIED_SHARE`` ("structure to close loops"). Its information is

        Ω = |Ω_j - Ω_last| · 1.5 · o_k · (N + k - j) / (N + k + 1),

    |.| element-wise, Ω_j and Ω_last the informations of the first edges
    (``first_edge_information``) of node j and of the last old node N - 1 (for a new node j,
    its chain edge, (1 + u) · odom_cov⁻¹ / 2), N + k + 1 the grown graph's nodes so far.

    What its edge weight (``edge_weight``, the public code's ``addEdge``) makes of it: Ω is
    symmetric but need not be positive definite; only its eigenvalues above 1e-8 enter
    exp(Σ log λ / 3), so a negative one counts as 1 (not as a zero weight), and a zero Ω
    (Ω_j = Ω_last, as for two edges of the same covariance) gets weight exp(0) = 1. Kept as
    the code has it. A graph whose node N - 1 has no edge gets no closures (the code's
    ``list(last_known_Info)[0]`` raises there; its ``except IndexError`` then skips the whole
    node, chain edge included, where this env keeps the chain).

    Args:
        graph: the robot's pose graph (N >= 1 nodes), its poses (x, y, θ) in the path's frame.
        nodes_xy_m: (M, 2) the new nodes (``path_node_indices`` of the path) [m].
        unknown_fractions: (M,) u_k, of their chain edges.
        occupied_fractions: (M,) o_k in [0, 1] (``acslam_env.frontiers.occupied_fraction``).
        spec: the chain's covariance (``RewardSpec.odom_cov``), as ``hallucinated_graph``.
        first_edge_info: ``first_edge_information(graph)``, if already computed.

    Returns:
        (edge_i (L,) the nodes j, edge_j (L,) the new nodes N + k, (L, 3, 3) the Ω), by k, then
        j ascending.
    """
    xy = np.asarray(nodes_xy_m, dtype=np.float64).reshape(-1, 2)
    m = len(xy)
    occ = _check_occupied(occupied_fractions, m)
    n = graph.num_nodes
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 3, 3)))
    if n == 0:
        raise ValueError("the pose graph has no nodes")
    info_old, has_old = (
        first_edge_info if first_edge_info is not None else (first_edge_information(graph))
    )
    wants = occ > LOOP_CLOSURE_OCCUPIED_SHARE
    if m == 0 or not has_old[n - 1] or not wants.any():
        return empty
    poses = graph.poses
    steps = np.diff(np.vstack([poses[n - 1, :2], xy]), axis=0)
    theta = np.arctan2(steps[:, 1], steps[:, 0])
    all_xy = np.vstack([poses[:, :2], xy])
    all_theta = np.concatenate([poses[:, 2], theta])
    ks, js = [], []
    for k in np.flatnonzero(wants):
        limit = n + k - LOOP_CLOSURE_MIN_NODE_GAP  # candidates 0 .. limit - 1
        if limit <= 0:
            continue
        d = np.hypot(*(all_xy[:limit] - xy[k]).T)
        near = np.flatnonzero(d <= LOOP_CLOSURE_RADIUS_M)
        ks.append(np.full(len(near), k, dtype=np.int64))
        js.append(near)
    if not ks or not sum(len(j) for j in js):
        return empty
    k_arr, j_arr = np.concatenate(ks), np.concatenate(js)
    area = footprint_overlap_area(
        xy[k_arr, 0],
        xy[k_arr, 1],
        theta[k_arr],
        all_xy[j_arr, 0],
        all_xy[j_arr, 1],
        all_theta[j_arr],
    )
    keep = area > LOOP_CLOSURE_MIN_OVERLAP * FOOTPRINT_AREA_M2
    k_arr, j_arr = k_arr[keep], j_arr[keep]
    old = j_arr < n
    keep = ~old | has_old[np.minimum(j_arr, n - 1)]  # an old node without an edge: skipped
    k_arr, j_arr, old = k_arr[keep], j_arr[keep], old[keep]
    if not len(k_arr):
        return empty
    chain_info = spec.chain_information()
    info_j = np.empty((len(j_arr), 3, 3))
    info_j[old] = info_old[j_arr[old]]
    u = np.asarray(unknown_fractions, dtype=np.float64).reshape(-1)
    info_j[~old] = (1.0 + u[j_arr[~old] - n])[:, None, None] * chain_info[None]
    new_id = n + k_arr
    scale = LOOP_CLOSURE_GAIN * occ[k_arr] * (new_id - j_arr) / (new_id + 1)
    omega = np.abs(info_j - info_old[n - 1][None]) * scale[:, None, None]
    return j_arr, new_id, omega
