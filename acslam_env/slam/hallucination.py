"""Placed's reward for a goal: the D-optimality of the pose graph hallucinated along the path.

References:
    J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying
    Graph Structure", IROS 2021; its public code (``aslam_rosbot/scripts/controller_graphD.py``,
    ``hallucinateGraph`` and the reward loop of its ``node()``; ``weighted_pose_graph_class.py``,
    ``find_overlapping_neighbors``, for the hallucinated loop closures).
    M. F. Ahmed et al., "Efficient Frontier Management for Collaborative Active SLAM", MFI 2024;
    its multi-robot code (``MF-Ahmed/aslam_rosbot``, ``thesis_ws/.../controller_graphD.py`` and
    ``functions.py``: ``compute_entropy``, ``count_digits_before_decimal``), whose reward adds a
    ray-entropy term and a distance term to the D-optimality.

The hallucination, as the public code does it: along the planned path of P points to a goal,
add ceil(P / 100) nodes plus one at the path's end (or one per ``node_spacing_m`` of path,
``path_node_indices``), chained from the graph's *last* node by odometry edges of information
Ω_k = (1 + u_k) · ODOM_COV⁻¹ / 2, u_k the unknown fraction of the robot's map within
``INFO_RADIUS_M`` of node k (more unknown around it: more to observe there, a more informative
edge). Optionally (``occupied_fractions``; the env's ``hallucination_loop_closures``), the
code's hallucinated loop closures too: from each new node to the old (or earlier new) nodes
whose footprints it overlaps, where more than 3 % of the map around it is occupied
(``hallucinated_loop_closures``). The reward is Placed's graph criterion of the grown graph,
(n · τ_w)^(1/n) (``acslam_env.slam.d_optimality.d_optimality``), each edge weighted by
``edge_weight`` of its Ω.

Fast and exact: without closures the hallucinated nodes form a chain hanging from one node, and
every edge of a pendant chain is a bridge, in every spanning tree, so τ_w(grown) = τ_w(graph) ·
Π_k w_k (Kirchhoff's theorem gives the same: the grown reduced Laplacian is block triangular
after eliminating the chain from its free end, each step leaving a pivot w_k). The existing
graph's log τ_w is therefore computed once (one sparse LU) per set of goals, and each goal costs
O(M). A closure makes cycles through the old graph, so a goal with closures costs one sparse LU
of its grown graph. ``hallucinated_graph`` builds the grown graph explicitly, for checking and
for drawing.

Quirks of the public code, and which are kept:

- Kept: the hallucinated information is the constant ``ODOM_COV⁻¹ / 2`` scaled by (1 + u),
  whatever the robot's own odometry model (so its weights differ in scale from the real
  graph's edges); nodes_per_cells = 100 (``PLAN_POINT_TH_``); the chain starts at the graph's last
  node (the last keyframe), not at the robot's current pose. The closures' information is the
  element-wise |Ω_j - Ω_last| of two first edges (``first_edge_information``), not a
  measurement's, and its weight keeps only the eigenvalues above 1e-8 (a zero Ω weighs 1);
  the footprint is the code's 6 m half-octagon on the node's *left* (headings 0 to 180
  degrees from its own), its heading the direction from the node before it.
- Not kept: the public code picks the ceil(P / 100) intermediate path points at random
  (``np.random.choice(np.arange(1, P - 2))``: never the last-but-one point, and it fails for
  P = 2 or 3); here they are evenly spaced by index (``hallucinated_node_indices``), so a reward
  is a deterministic function of the map. Without ``occupied_fractions`` the closures are left
  out (the default), so the chain stays pendant.
  networkx's ``Graph`` keeps only the last of two parallel edges; ``weighted_laplacian`` adds
  them up. A goal within 0.25 m of the robot is not dropped, and a single goal or a graph
  without edges is scored like any other (the public code picks them at random or steps aside).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from acslam_env.slam.d_optimality import edge_weight, log_spanning_tree_count
from acslam_env.slam.occupancy import FREE_THRESHOLD, OCC_THRESHOLD
from acslam_env.world.grid import world_to_cell
from acslam_env.world.raycast import segment_cells

if TYPE_CHECKING:
    from acslam_env.slam.pose_graph import PoseGraph

__all__ = [
    "DISTANCE_DECAY_PER_M",
    "INFO_RADIUS_M",
    "LOOP_CLOSURE_GAIN",
    "LOOP_CLOSURE_MIN_NODE_GAP",
    "LOOP_CLOSURE_MIN_OVERLAP",
    "LOOP_CLOSURE_OCCUPIED_SHARE",
    "LOOP_CLOSURE_RADIUS_M",
    "NODES_PER_CELLS",
    "ODOM_COV",
    "HallucinatedGraph",
    "digits_before_decimal",
    "entropy_variant_reward",
    "first_edge_information",
    "footprint_overlap_area",
    "hallucinated_d_optimality",
    "hallucinated_graph",
    "hallucinated_loop_closures",
    "hallucinated_node_indices",
    "hallucinated_reward",
    "mean_ray_entropy",
    "path_node_indices",
    "ray_cells",
]

# The public code's odometry covariance of a hallucinated edge (x [m²], y [m²], yaw [rad²]).
ODOM_COV = np.array([[0.04, 0.001, 0.0], [0.001, 0.04, 0.0], [0.0, 0.0, 0.008]])
ODOM_COV.setflags(write=False)
NODES_PER_CELLS = 100  # one hallucinated node per this many path points (PLAN_POINT_TH_)
INFO_RADIUS_M = 1.5  # radius of the unknown fraction around a hallucinated node [m]
DISTANCE_DECAY_PER_M = 0.6  # the entropy variant's exp(-0.6 d) ("decay_factor") [1/m]
_LENGTH_EPS = 1e-9  # a path of exactly k spacings gets k nodes despite the rounding of its length

# Placed's hallucinated loop closures (``controller_graphD.py``, ``hallucinateGraph``, and
# ``weighted_pose_graph_class.py``, ``find_overlapping_neighbors``):
LOOP_CLOSURE_OCCUPIED_SHARE = 0.03  # closures only where > 3 % is occupied ("LC_info_i > 0.03")
LOOP_CLOSURE_RADIUS_M = 2.0  # candidates within 2 m ("find_overlapping_neighbors(id_new, 2.0)")
LOOP_CLOSURE_MIN_NODE_GAP = 20  # ... and more than 20 ids back ("th = index - 20")
LOOP_CLOSURE_MIN_OVERLAP = 0.15  # footprints overlapping by > 15 % ("A > 0.15 * polygon1.area")
LOOP_CLOSURE_GAIN = 1.5  # Ω = |Ω_j - Ω_last| · 1.5 · loop_diff · occupied share
FOOTPRINT_RANGE_M = 6.0  # the footprint's radius ("laser_range = 6") [m]
_FOOTPRINT_STEP_RAD = 0.785398  # its vertices' angle step, as the code writes π/4 [rad]


class HallucinatedGraph(NamedTuple):
    """A pose graph grown by a hallucinated chain (and its loop closures, when asked): what
    ``d_optimality`` takes, and where the new nodes lie.

    Attributes:
        num_nodes: N + M, the old nodes and the M new ones (indices N .. N + M - 1).
        edge_i, edge_j: (E + M + L,) endpoints: the graph's E edges, then the M new ones that
            chain N - 1 -> N -> ... -> N + M - 1, then the L hallucinated loop closures
            (j, new node), in the order of ``hallucinated_loop_closures``.
        weights: (E + M + L,) ``edge_weight`` of every edge's information.
        nodes_xy_m: (M, 2) positions of the new nodes (the path's frame) [m].
        num_closures: L.
    """

    num_nodes: int
    edge_i: np.ndarray
    edge_j: np.ndarray
    weights: np.ndarray
    nodes_xy_m: np.ndarray
    num_closures: int = 0


def hallucinated_node_indices(num_points: int, nodes_per_cells: int = NODES_PER_CELLS,
                              num_intermediate: int | None = None) -> np.ndarray:
    """Indices into a path of P points of the hallucinated nodes, M = m + 1 of them: m evenly
    spaced ones, floor(k (P - 1) / (m + 1)) for k = 1 .. m (strictly between the path's ends
    when P >= m + 2; on its first point otherwise), then the last point, P - 1.

    Args:
        num_points: P >= 1, the path's points (cells, start and end included).
        nodes_per_cells: >= 1; m = ceil(P / nodes_per_cells), the public code's count.
        num_intermediate: m >= 1 given directly instead (``path_node_indices``).

    Returns:
        int64 (M,) non-decreasing indices in [0, P).
    """
    p = int(num_points)
    if p < 1:
        raise ValueError(f"a path needs at least one point, got {num_points}")
    if num_intermediate is None:
        if int(nodes_per_cells) != nodes_per_cells or nodes_per_cells < 1:
            raise ValueError(f"nodes_per_cells must be an integer >= 1, got {nodes_per_cells}")
        m = -(-p // int(nodes_per_cells))  # ceil
    else:
        m = int(num_intermediate)
        if m != num_intermediate or m < 1:
            raise ValueError(f"num_intermediate must be an integer >= 1, got {num_intermediate}")
    k = np.arange(1, m + 1, dtype=np.int64)
    return np.append((k * (p - 1)) // (m + 1), p - 1)


def path_node_indices(path_xy_m: np.ndarray, nodes_per_cells: int = NODES_PER_CELLS,
                      node_spacing_m: float | None = None) -> np.ndarray:
    """``hallucinated_node_indices`` of a path: one intermediate node per ``nodes_per_cells``
    points (``node_spacing_m=None``), or m = max(1, ceil(length / node_spacing_m)) of them,
    length the path's polyline length [m] (so a 5 m path at 1 m spacing gets 5, then its end).

    The public code counts ceil(P / 100) of navfn's P plan points; navfn steps half a cell of
    its 0.01 m costmap along the potential's gradient (``pathStep = 0.5``), so that is one node
    per 0.5 m of path, whatever this env's grid (``hallucination_node_spacing_m`` of the
    ``ahmed2024`` profile).
    """
    path = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    if node_spacing_m is None:
        return hallucinated_node_indices(len(path), nodes_per_cells)
    if not node_spacing_m > 0:
        raise ValueError(f"node_spacing_m must be > 0, got {node_spacing_m}")
    length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
    m = max(1, math.ceil(length / node_spacing_m - _LENGTH_EPS))
    return hallucinated_node_indices(len(path), num_intermediate=m)


def _chain_weights(unknown_fractions: np.ndarray, odom_cov: np.ndarray) -> np.ndarray:
    u = np.asarray(unknown_fractions, dtype=np.float64).reshape(-1)
    if not (np.isfinite(u).all() and (u >= 0).all() and (u <= 1).all()):
        raise ValueError("unknown fractions must lie in [0, 1]")
    cov = np.asarray(odom_cov, dtype=np.float64)
    if cov.shape != (3, 3):
        raise ValueError(f"odom_cov must have shape (3, 3), got {cov.shape}")
    info = np.linalg.inv(cov) / 2.0  # the public code's ODOM_FIM_
    return np.atleast_1d(edge_weight((1.0 + u)[:, None, None] * info[None]))


def _check_path(path_xy_m: np.ndarray, unknown_fractions: np.ndarray,
                nodes_per_cells: int, node_spacing_m: float | None = None,
                ) -> tuple[np.ndarray, np.ndarray]:
    path = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    idx = path_node_indices(path, nodes_per_cells, node_spacing_m)
    u = np.asarray(unknown_fractions, dtype=np.float64).reshape(-1)
    if len(u) != len(idx):
        raise ValueError(f"a path of {len(path)} points gets {len(idx)} hallucinated nodes, "
                         f"so {len(idx)} unknown fractions; got {len(u)}")
    return path[idx], u


def _check_occupied(occupied_fractions: np.ndarray, m: int) -> np.ndarray:
    occ = np.asarray(occupied_fractions, dtype=np.float64).reshape(-1)
    if len(occ) != m:
        raise ValueError(f"{m} hallucinated nodes need {m} occupied fractions; got {len(occ)}")
    if not (np.isfinite(occ).all() and (occ >= 0).all() and (occ <= 1).all()):
        raise ValueError("occupied fractions must lie in [0, 1]")
    return occ


def _graph_weights(graph: PoseGraph, edge_weights: np.ndarray | None) -> np.ndarray:
    if graph.num_nodes == 0:
        raise ValueError("the pose graph has no nodes")
    if edge_weights is None:
        return edge_weight(graph.edge_info) if graph.num_edges else np.zeros(0)
    w = np.asarray(edge_weights, dtype=np.float64)
    if w.shape != (graph.num_edges,):
        raise ValueError(f"edge_weights must have shape ({graph.num_edges},), got {w.shape}")
    return w


def hallucinated_graph(
    graph: PoseGraph,
    path_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    odom_cov: np.ndarray = ODOM_COV,
    nodes_per_cells: int = NODES_PER_CELLS,
    edge_weights: np.ndarray | None = None,
    *,
    node_spacing_m: float | None = None,
    occupied_fractions: np.ndarray | None = None,
    first_edge_info: tuple[np.ndarray, np.ndarray] | None = None,
) -> HallucinatedGraph:
    """The pose graph grown along a path, as edge arrays (see the module docstring).

    Args:
        graph: the robot's pose graph (N >= 1 nodes).
        path_xy_m: (P, 2) the path's points in the robot's frame [m], start first, P >= 1.
        unknown_fractions: (M,) u_k in [0, 1] at the new nodes, M the count of
            ``path_node_indices``, in its order.
        odom_cov: the hallucinated edges' covariance (3, 3); information (1 + u) · inv / 2.
        nodes_per_cells: one intermediate node per this many path points.
        edge_weights: (E,) the graph's own edge weights, if already computed.
        node_spacing_m: one intermediate node per this much path [m] instead
            (``path_node_indices``).
        occupied_fractions: (M,) the occupied share around each new node; given, the
            hallucinated loop closures are added (``hallucinated_loop_closures``).
        first_edge_info: ``first_edge_information(graph)``, if already computed.
    """
    w_old = _graph_weights(graph, edge_weights)
    nodes_xy, u = _check_path(path_xy_m, unknown_fractions, nodes_per_cells, node_spacing_m)
    n, m = graph.num_nodes, len(u)
    chain = np.arange(n - 1, n + m, dtype=np.int64)
    li = lj = np.zeros(0, dtype=np.int64)
    lw = np.zeros(0)
    if occupied_fractions is not None:
        li, lj, info = hallucinated_loop_closures(graph, nodes_xy, u, occupied_fractions,
                                                  odom_cov, first_edge_info)
        lw = np.atleast_1d(edge_weight(info)) if len(li) else lw
    return HallucinatedGraph(
        num_nodes=n + m,
        edge_i=np.concatenate([graph.edge_i, chain[:-1], li]),
        edge_j=np.concatenate([graph.edge_j, chain[1:], lj]),
        weights=np.concatenate([w_old, _chain_weights(u, odom_cov), lw]),
        nodes_xy_m=nodes_xy,
        num_closures=len(li),
    )


def hallucinated_d_optimality(
    graph: PoseGraph,
    path_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    odom_cov: np.ndarray = ODOM_COV,
    nodes_per_cells: int = NODES_PER_CELLS,
    edge_weights: np.ndarray | None = None,
    log_tree_count: float | None = None,
    *,
    node_spacing_m: float | None = None,
    occupied_fractions: np.ndarray | None = None,
    first_edge_info: tuple[np.ndarray, np.ndarray] | None = None,
) -> float:
    """Placed's reward of a path: (n · τ_w)^(1/n) of the graph grown along it, n = N + M.

    Equal to ``d_optimality(*hallucinated_graph(...)[:4])`` (tested). Without loop closures it
    is computed as exp((log n + log τ_w(graph) + Σ_k log w_k) / n), w_k the chain's edge
    weights; when closures are added, from the grown graph's own log τ_w (one sparse LU).

    Args:
        graph, path_xy_m, unknown_fractions, odom_cov, nodes_per_cells, node_spacing_m,
            occupied_fractions, first_edge_info: as ``hallucinated_graph``.
        edge_weights: (E,) ``edge_weight(graph.edge_info)``, if already computed (a caller
            scoring many paths on one graph pays for the eigenvalues once).
        log_tree_count: log τ_w of the graph with those weights
            (``log_spanning_tree_count``), if already computed; it is the one sparse LU.

    Returns:
        The reward (larger is better); 0.0 when the graph is disconnected (τ_w = 0).
    """
    return hallucinated_reward(graph, path_xy_m, unknown_fractions, odom_cov, nodes_per_cells,
                               edge_weights, log_tree_count, node_spacing_m=node_spacing_m,
                               occupied_fractions=occupied_fractions,
                               first_edge_info=first_edge_info)[0]


def hallucinated_reward(
    graph: PoseGraph,
    path_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    odom_cov: np.ndarray = ODOM_COV,
    nodes_per_cells: int = NODES_PER_CELLS,
    edge_weights: np.ndarray | None = None,
    log_tree_count: float | None = None,
    *,
    node_spacing_m: float | None = None,
    occupied_fractions: np.ndarray | None = None,
    first_edge_info: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[float, int]:
    """(``hallucinated_d_optimality``, the number of loop closures it hallucinated)."""
    nodes_xy, u = _check_path(path_xy_m, unknown_fractions, nodes_per_cells, node_spacing_m)
    if occupied_fractions is not None:
        li, lj, info = hallucinated_loop_closures(graph, nodes_xy, u, occupied_fractions,
                                                  odom_cov, first_edge_info)
        if len(li):
            w_old = _graph_weights(graph, edge_weights)
            n, m = graph.num_nodes, len(u)
            chain = np.arange(n - 1, n + m, dtype=np.int64)
            t = log_spanning_tree_count(
                n + m, np.concatenate([graph.edge_i, chain[:-1], li]),
                np.concatenate([graph.edge_j, chain[1:], lj]),
                np.concatenate([w_old, _chain_weights(u, odom_cov),
                                np.atleast_1d(edge_weight(info))]))
            return float(np.exp((np.log(n + m) + t) / (n + m))), len(li)
    if log_tree_count is None:
        w_old = _graph_weights(graph, edge_weights)
        log_tree_count = log_spanning_tree_count(graph.num_nodes, graph.edge_i, graph.edge_j,
                                                 w_old)
    elif graph.num_nodes == 0:
        raise ValueError("the pose graph has no nodes")
    n = graph.num_nodes + len(u)
    t = float(log_tree_count) + float(np.sum(np.log(_chain_weights(u, odom_cov))))
    return float(np.exp((np.log(n) + t) / n)), 0


# ------------------------------------------------------------ hallucinated loop closures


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
    odom_cov: np.ndarray = ODOM_COV,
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
    its chain edge, (1 + u) · ODOM_COV⁻¹ / 2), N + k + 1 the grown graph's nodes so far.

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
        odom_cov: the chain's covariance, as ``hallucinated_graph``.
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
    info_old, has_old = first_edge_info if first_edge_info is not None else (
        first_edge_information(graph))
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
    area = footprint_overlap_area(xy[k_arr, 0], xy[k_arr, 1], theta[k_arr],
                                  all_xy[j_arr, 0], all_xy[j_arr, 1], all_theta[j_arr])
    keep = area > LOOP_CLOSURE_MIN_OVERLAP * _FOOTPRINT_AREA_M2
    k_arr, j_arr = k_arr[keep], j_arr[keep]
    old = j_arr < n
    keep = ~old | has_old[np.minimum(j_arr, n - 1)]  # an old node without an edge: skipped
    k_arr, j_arr, old = k_arr[keep], j_arr[keep], old[keep]
    if not len(k_arr):
        return empty
    chain_info = np.linalg.inv(np.asarray(odom_cov, dtype=np.float64)) / 2.0
    info_j = np.empty((len(j_arr), 3, 3))
    info_j[old] = info_old[j_arr[old]]
    u = np.asarray(unknown_fractions, dtype=np.float64).reshape(-1)
    info_j[~old] = (1.0 + u[j_arr[~old] - n])[:, None, None] * chain_info[None]
    new_id = n + k_arr
    scale = LOOP_CLOSURE_GAIN * occ[k_arr] * (new_id - j_arr) / (new_id + 1)
    omega = np.abs(info_j - info_old[n - 1][None]) * scale[:, None, None]
    return j_arr, new_id, omega


def _footprint_local() -> np.ndarray:
    """The public code's footprint polygon at the origin, heading 0: the node, then 6 m at
    0, 45, 90, 135 and 180 degrees (a half-octagon on the node's left), counter-clockwise."""
    c, s = math.cos(_FOOTPRINT_STEP_RAD), math.sin(_FOOTPRINT_STEP_RAD)
    r = FOOTPRINT_RANGE_M
    return np.array([[0.0, 0.0], [r, 0.0], [r * c, r * s], [0.0, r], [-r * s, r * c],
                     [-r, 0.0]])


_FOOTPRINT = _footprint_local()
_FOOTPRINT.setflags(write=False)
_FOOTPRINT_AREA_M2 = 0.5 * abs(float(np.sum(
    _FOOTPRINT[:, 0] * np.roll(_FOOTPRINT[:, 1], -1)
    - np.roll(_FOOTPRINT[:, 0], -1) * _FOOTPRINT[:, 1])))


def footprint_overlap_area(x1: np.ndarray, y1: np.ndarray, theta1: np.ndarray,
                           x2: np.ndarray, y2: np.ndarray, theta2: np.ndarray) -> np.ndarray:
    """(K,) area [m²] common to the footprints of pairs of poses, as
    ``find_overlapping_neighbors`` computes it with shapely: each footprint the polygon of
    ``_footprint_local`` rotated counter-clockwise by the pose's heading about it and moved
    to it; both are convex, so their intersection is one polygon clipped by the other
    (Sutherland-Hodgman), its area by the shoelace formula. The footprint's own area is
    4 · ½ · 6² · sin 45° = 50.9 m².
    """
    args = [np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1))
            for a in (x1, y1, theta1, x2, y2, theta2)]
    return _overlap_kernel(*args, _FOOTPRINT)


@njit(cache=True)
def _overlap_kernel(x1, y1, t1, x2, y2, t2, local):  # pragma: no cover - compiled
    k_count = x1.shape[0]
    nv = local.shape[0]
    out = np.zeros(k_count)
    cap = 4 * nv + 4
    ax = np.empty(cap)
    ay = np.empty(cap)
    bx = np.empty(cap)
    by = np.empty(cap)
    cx = np.empty(nv)
    cy = np.empty(nv)
    for k in range(k_count):
        c1, s1 = np.cos(t1[k]), np.sin(t1[k])
        c2, s2 = np.cos(t2[k]), np.sin(t2[k])
        n = nv
        for i in range(nv):  # the subject: footprint 1
            ax[i] = x1[k] + c1 * local[i, 0] - s1 * local[i, 1]
            ay[i] = y1[k] + s1 * local[i, 0] + c1 * local[i, 1]
            cx[i] = x2[k] + c2 * local[i, 0] - s2 * local[i, 1]  # the clip: footprint 2
            cy[i] = y2[k] + s2 * local[i, 0] + c2 * local[i, 1]
        for e in range(nv):
            if n == 0:
                break
            ex0, ey0 = cx[e], cy[e]
            ex1, ey1 = cx[(e + 1) % nv], cy[(e + 1) % nv]
            dx, dy = ex1 - ex0, ey1 - ey0
            m = 0
            for i in range(n):
                px, py = ax[i], ay[i]
                qx, qy = ax[(i + 1) % n], ay[(i + 1) % n]
                sp = dx * (py - ey0) - dy * (px - ex0)  # >= 0: inside (left of the edge)
                sq = dx * (qy - ey0) - dy * (qx - ex0)
                if sp >= 0.0:
                    bx[m] = px
                    by[m] = py
                    m += 1
                    if sq < 0.0:
                        f = sp / (sp - sq)
                        bx[m] = px + f * (qx - px)
                        by[m] = py + f * (qy - py)
                        m += 1
                elif sq >= 0.0:
                    f = sp / (sp - sq)
                    bx[m] = px + f * (qx - px)
                    by[m] = py + f * (qy - py)
                    m += 1
            for i in range(m):
                ax[i] = bx[i]
                ay[i] = by[i]
            n = m
        area = 0.0
        for i in range(n):
            j = (i + 1) % n
            area += ax[i] * ay[j] - ax[j] * ay[i]
        out[k] = 0.5 * abs(area)
    return out


# ------------------------------------------------------------------ the multi-robot variant


def digits_before_decimal(x: float) -> int:
    """The digits before the decimal point as ``count_digits_before_decimal`` counts them: the
    characters of ``str(x)`` before its ``'.'``, or all of them when there is none.

    So 123.4 -> 3, 0.5 -> 1 (the "0"), 9.99 -> 1, -12.5 -> 3 (the sign counts), and Python's
    scientific notation from 1e16 on gives 1e16 -> 5 ("1e+16") but 1.5e16 -> 1 ("1.5e+16").
    """
    s = str(float(x))
    return s.index(".") if "." in s else len(s)


def entropy_variant_reward(spann: float, mean_entropy: float, distance_m: float) -> float:
    """The multi-robot code's reward R = spann + (1 - H) · 10^digits(spann) + exp(-0.6 d).

    The factor 10^digits (``eta``) lifts the inverse entropy 1 - H in [0, 1] to the order of
    magnitude of spann, so it counts as much as the D-optimality; the last term prefers near
    goals (at most 1).

    Quirk not kept: the public code's ``compute_entropy`` returns d in *cells* of the map
    (0.05 m), so its exp(-0.6 d) is below 1e-5 beyond 1 m; here d is in metres. (Pass d in
    cells to reproduce it.) Its goals more than 350 cells away get -inf; not kept.

    Args:
        spann: the D-optimality reward of the goal (``hallucinated_d_optimality``).
        mean_entropy: H in [0, 1] bits along the ray to the goal (``mean_ray_entropy``).
        distance_m: d >= 0, the Euclidean distance from the robot to the goal [m].
    """
    eta = 10.0 ** digits_before_decimal(spann)
    return float(spann + (1.0 - mean_entropy) * eta
                 + np.exp(-DISTANCE_DECAY_PER_M * distance_m))


# Bresenham's error term after i column and j row steps is (2j + 1)|Δc| - (2i + 1)|Δr|: it steps
# a column exactly when the segment between the two cell centres crosses its next column boundary
# no later than its next row boundary, so its walk is that segment's cell walk, except at a tie
# (the segment passes through a corner), where it steps the column and the cell walk the row.
# Moving the segment by ε, this shift [cells], along its column direction brings every column
# crossing ε / |Δc| earlier in t; distinct crossings are at least 1 / (2 |Δc| |Δr|) apart, so
# only the ties change order while |Δr| < 1 / (2 ε) = 500 000 cells (rounding is ~1e-13).
_COLUMN_FIRST_SHIFT = 1e-6


def ray_cells(from_rc: tuple[int, int], to_rc: tuple[int, int]) -> np.ndarray:
    """The cells of the public code's ``ray_tracing``: a 4-connected walk of 1 + |Δc| + |Δr|
    cells from ``from_rc`` to ``to_rc``, both included, each step along x (columns) while its
    error term is >= 0, else along y.

    That is Bresenham's walk: the cells the segment between the two cells' centres crosses, with
    the column step first where it passes exactly through a corner; computed as the cell walk
    (:func:`acslam_env.world.raycast.segment_cells`) of that segment moved by
    ``_COLUMN_FIRST_SHIFT`` along its columns.

    Returns:
        int64 (1 + |Δr| + |Δc|, 2) (row, col) cells.
    """
    r0, c0 = (int(v) for v in from_rc)
    r1, c1 = (int(v) for v in to_rc)
    shift = _COLUMN_FIRST_SHIFT if c1 > c0 else -_COLUMN_FIRST_SHIFT
    return segment_cells((c0 + 0.5 + shift, r0 + 0.5), (c1 + 0.5 + shift, r1 + 0.5))


_CELL_MODELS = ("logodds", "public_code")


def mean_ray_entropy(
    logodds: np.ndarray,
    resolution_m: float,
    origin_xy_m: tuple[float, float],
    from_xy_m: np.ndarray,
    to_xy_m: np.ndarray,
    cell_model: str = "logodds",
) -> float:
    """Mean binary entropy H [bits] of the map's cells on the straight ray between two points.

    H_cell = -p log2 p - (1 - p) log2 (1 - p), p = 1 - 1 / (1 + exp(l)) the occupancy probability
    of the cell's log-odds l (0 log 0 = 0): 1 bit for an unknown cell (l = 0), about 0.058 bits
    for a cell at the ±5 clamp. As the public ``compute_entropy``: base-2 logs, the cells of
    ``ray_cells`` between the points' cells (both ends included), the plain mean over them.
    Cells outside the grid count as unknown (l = 0) (the public code reads them as occupied), and
    points map to cells by flooring (the public code truncates toward zero).

    Quirk, optional: the public code does not use the map's probabilities; it gives an unknown
    cell p = 0.1 (H = 0.469) and a free or occupied cell p = 0.45 (H = 0.993), so its 1 - H
    favours rays through *unknown* space, where the log-odds entropy favours rays through known
    space. ``cell_model="public_code"`` reproduces it (cells classified by the map's
    thresholds).

    Args:
        logodds: (H, W) the map's log-odds, row = y, row 0 the lowest y.
        resolution_m: cell side [m].
        origin_xy_m: lower-left corner of cell (0, 0) in the map's frame [m].
        from_xy_m, to_xy_m: (2,) the ray's ends in the map's frame [m] (robot, goal).
        cell_model: ``"logodds"`` or ``"public_code"``.
    """
    if cell_model not in _CELL_MODELS:
        raise ValueError(f"cell_model is {cell_model!r}; allowed: {', '.join(_CELL_MODELS)}")
    grid = np.asarray(logodds)
    a = world_to_cell(np.asarray(from_xy_m, dtype=np.float64).reshape(2), resolution_m,
                      origin_xy_m)
    b = world_to_cell(np.asarray(to_xy_m, dtype=np.float64).reshape(2), resolution_m,
                      origin_xy_m)
    cells = ray_cells((a[0], a[1]), (b[0], b[1]))
    rows, cols = grid.shape
    inside = ((cells[:, 0] >= 0) & (cells[:, 0] < rows) & (cells[:, 1] >= 0)
              & (cells[:, 1] < cols))
    log_odds = np.zeros(len(cells))
    log_odds[inside] = grid[cells[inside, 0], cells[inside, 1]]
    if cell_model == "public_code":
        known = (log_odds < FREE_THRESHOLD) | (log_odds > OCC_THRESHOLD)
        p = np.where(known, 0.45, 0.1)
    else:
        p = 1.0 - 1.0 / (1.0 + np.exp(log_odds))
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(p > 0, p * np.log2(p), 0.0)
              + np.where(p < 1, (1 - p) * np.log2(1 - p), 0.0))
    return float(h.mean())
