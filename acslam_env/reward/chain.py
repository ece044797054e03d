"""Placed's reward for a goal: the D-optimality of the pose graph hallucinated along the path.

Reference: J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the
Underlying Graph Structure", IROS 2021; its public code (``aslam_rosbot/scripts/
controller_graphD.py``, ``hallucinateGraph`` and the reward loop of its ``node()``).

The hallucination, as the public code does it: along the planned path of P points to a goal,
add ceil(P / 100) nodes plus one at the path's end (or one per ``node_spacing_m`` of path,
``path_node_indices``), chained from the graph's *last* node by odometry edges of information
Ω_k = (1 + u_k) · ODOM_COV⁻¹ / 2, u_k the unknown fraction of the robot's map within
``INFO_RADIUS_M`` of node k (more unknown around it: more to observe there, a more informative
edge). Optionally (``occupied_fractions``), the code's hallucinated loop closures too
(``acslam_env.reward.closures``). The reward is Placed's graph criterion of the grown graph,
(n · τ_w)^(1/n) (``acslam_env.slam.d_optimality.d_optimality``), each edge weighted by
``edge_weight`` of its Ω.

Fast and exact: without closures the hallucinated nodes form a chain hanging from one node, and
every edge of a pendant chain is a bridge, in every spanning tree, so τ_w(grown) = τ_w(graph) ·
Π_k w_k (Kirchhoff's theorem gives the same: the grown reduced Laplacian is block triangular
after eliminating the chain from its free end, each step leaving a pivot w_k). The existing
graph's log τ_w is therefore computed once (one sparse LU) per set of goals (``GraphCache``),
and each goal costs O(M). A closure makes cycles through the old graph, so a goal with closures
costs one sparse LU of its grown graph. ``hallucinated_graph`` builds the grown graph
explicitly, for checking and for drawing.

Quirks of the public code, and which are kept:

- Kept: the hallucinated information is the constant ``ODOM_COV⁻¹ / 2`` scaled by (1 + u),
  whatever the robot's own odometry model (so its weights differ in scale from the real
  graph's edges); 100 path points per node (``PATH_POINTS_PER_NODE``, ``PLAN_POINT_TH_``); the
  chain starts at the graph's last node (the last keyframe), not at the robot's current pose.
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

from acslam_env.reward.closures import first_edge_information, hallucinated_loop_closures
from acslam_env.reward.spec import DEFAULT_SPEC, PATH_POINTS_PER_NODE, RewardSpec
from acslam_env.slam.d_optimality import edge_weight, log_spanning_tree_count

if TYPE_CHECKING:
    from acslam_env.slam.pose_graph import PoseGraph

__all__ = [
    "GraphCache",
    "HallucinatedGraph",
    "HallucinatedReward",
    "graph_cache",
    "hallucinated_graph",
    "hallucinated_node_indices",
    "hallucinated_reward",
    "path_node_indices",
]

_LENGTH_EPS = 1e-9  # a path of exactly k spacings gets k nodes despite the rounding of its length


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


class HallucinatedReward(NamedTuple):
    """``hallucinated_reward``'s answer.

    Attributes:
        d_optimality: the reward (larger is better); 0.0 when the graph is disconnected
            (τ_w = 0).
        num_closures: the loop closures hallucinated for it.
    """

    d_optimality: float
    num_closures: int


class GraphCache(NamedTuple):
    """What scoring many paths on one pose graph computes once (``graph_cache``).

    Attributes:
        weights: (E,) ``edge_weight`` of the graph's edges.
        log_tree_count: log τ_w of the graph with those weights (the one sparse LU).
        first_edge_info: ``first_edge_information(graph)``, or None when no closures are asked.
    """

    weights: np.ndarray
    log_tree_count: float
    first_edge_info: tuple[np.ndarray, np.ndarray] | None


def graph_cache(graph: PoseGraph, loop_closures: bool = False) -> GraphCache:
    """The ``GraphCache`` of a pose graph (N >= 1 nodes); its first edges when
    ``loop_closures``."""
    if graph.num_nodes == 0:
        raise ValueError("the pose graph has no nodes")
    weights = np.atleast_1d(edge_weight(graph.edge_info)) if graph.num_edges else np.zeros(0)
    log_tree = log_spanning_tree_count(graph.num_nodes, graph.edge_i, graph.edge_j, weights)
    return GraphCache(weights, log_tree, first_edge_information(graph) if loop_closures else None)


def hallucinated_node_indices(
    num_points: int,
    path_points_per_node: int = PATH_POINTS_PER_NODE,
    num_intermediate: int | None = None,
) -> np.ndarray:
    """Indices into a path of P points of the hallucinated nodes, M = m + 1 of them: m evenly
    spaced ones, floor(k (P - 1) / (m + 1)) for k = 1 .. m (strictly between the path's ends
    when P >= m + 2; on its first point otherwise), then the last point, P - 1.

    Args:
        num_points: P >= 1, the path's points (cells, start and end included).
        path_points_per_node: >= 1; m = ceil(P / path_points_per_node), the public code's count.
        num_intermediate: m >= 1 given directly instead (``path_node_indices``).

    Returns:
        int64 (M,) non-decreasing indices in [0, P).
    """
    p = int(num_points)
    if p < 1:
        raise ValueError(f"a path needs at least one point, got {num_points}")
    if num_intermediate is None:
        per_node = path_points_per_node
        if int(per_node) != per_node or per_node < 1:
            raise ValueError(f"path_points_per_node must be an integer >= 1, got {per_node}")
        m = -(-p // int(per_node))  # ceil
    else:
        m = int(num_intermediate)
        if m != num_intermediate or m < 1:
            raise ValueError(f"num_intermediate must be an integer >= 1, got {num_intermediate}")
    k = np.arange(1, m + 1, dtype=np.int64)
    return np.append((k * (p - 1)) // (m + 1), p - 1)


def path_node_indices(
    path_xy_m: np.ndarray,
    path_points_per_node: int = PATH_POINTS_PER_NODE,
    node_spacing_m: float | None = None,
) -> np.ndarray:
    """``hallucinated_node_indices`` of a path: one intermediate node per
    ``path_points_per_node`` points (``node_spacing_m=None``), or m = max(1, ceil(length /
    node_spacing_m)) of them, length the path's polyline length [m] (so a 5 m path at 1 m
    spacing gets 5, then its end).

    The public code counts ceil(P / 100) of navfn's P plan points; navfn steps half a cell of
    its 0.01 m costmap along the potential's gradient (``pathStep = 0.5``), so that is one node
    per 0.5 m of path, whatever this env's grid (``hallucination_node_spacing_m`` of the
    ``ahmed2024`` profile).
    """
    path = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    if node_spacing_m is None:
        return hallucinated_node_indices(len(path), path_points_per_node)
    if not node_spacing_m > 0:
        raise ValueError(f"node_spacing_m must be > 0, got {node_spacing_m}")
    length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0
    m = max(1, math.ceil(length / node_spacing_m - _LENGTH_EPS))
    return hallucinated_node_indices(len(path), num_intermediate=m)


def _chain_weights(unknown_fractions: np.ndarray, spec: RewardSpec) -> np.ndarray:
    u = np.asarray(unknown_fractions, dtype=np.float64).reshape(-1)
    if not (np.isfinite(u).all() and (u >= 0).all() and (u <= 1).all()):
        raise ValueError("unknown fractions must lie in [0, 1]")
    info = spec.chain_information()
    return np.atleast_1d(edge_weight((1.0 + u)[:, None, None] * info[None]))


def _check_path(
    path_xy_m: np.ndarray, unknown_fractions: np.ndarray, spec: RewardSpec
) -> tuple[np.ndarray, np.ndarray]:
    path = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    idx = path_node_indices(path, spec.path_points_per_node, spec.node_spacing_m)
    u = np.asarray(unknown_fractions, dtype=np.float64).reshape(-1)
    if len(u) != len(idx):
        raise ValueError(
            f"a path of {len(path)} points gets {len(idx)} hallucinated nodes, "
            f"so {len(idx)} unknown fractions; got {len(u)}"
        )
    return path[idx], u


def _grow(
    graph: PoseGraph,
    weights: np.ndarray,
    nodes_xy: np.ndarray,
    u: np.ndarray,
    spec: RewardSpec,
    closures: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> HallucinatedGraph:
    """The graph grown by the chain through ``nodes_xy`` and the ``closures`` (i, j, Ω)."""
    n, m = graph.num_nodes, len(u)
    chain = np.arange(n - 1, n + m, dtype=np.int64)
    li = lj = np.zeros(0, dtype=np.int64)
    lw = np.zeros(0)
    if closures is not None:
        li, lj, info = closures
        lw = np.atleast_1d(edge_weight(info)) if len(li) else lw
    return HallucinatedGraph(
        num_nodes=n + m,
        edge_i=np.concatenate([graph.edge_i, chain[:-1], li]),
        edge_j=np.concatenate([graph.edge_j, chain[1:], lj]),
        weights=np.concatenate([weights, _chain_weights(u, spec), lw]),
        nodes_xy_m=nodes_xy,
        num_closures=len(li),
    )


def _hallucinate(
    graph: PoseGraph,
    path_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    spec: RewardSpec,
    occupied_fractions: np.ndarray | None,
    cache: GraphCache | None,
) -> tuple:
    """(the new nodes (M, 2), their u (M,), the graph's cache, the closures (i, j, Ω) or None
    when no occupied fractions are given)."""
    nodes_xy, u = _check_path(path_xy_m, unknown_fractions, spec)
    if cache is None:
        cache = graph_cache(graph, occupied_fractions is not None)
    closures = (
        None
        if occupied_fractions is None
        else hallucinated_loop_closures(
            graph, nodes_xy, u, occupied_fractions, spec, cache.first_edge_info
        )
    )
    return nodes_xy, u, cache, closures


def hallucinated_graph(
    graph: PoseGraph,
    path_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    spec: RewardSpec = DEFAULT_SPEC,
    *,
    occupied_fractions: np.ndarray | None = None,
    cache: GraphCache | None = None,
) -> HallucinatedGraph:
    """The pose graph grown along a path, as edge arrays (see the module docstring).

    Args:
        graph: the robot's pose graph (N >= 1 nodes).
        path_xy_m: (P, 2) the path's points in the robot's frame [m], start first, P >= 1.
        unknown_fractions: (M,) u_k in [0, 1] at the new nodes, M the count of
            ``path_node_indices``, in its order.
        spec: the chain's covariance and node placement (``odom_cov``, ``node_spacing_m``,
            ``path_points_per_node``).
        occupied_fractions: (M,) the occupied share around each new node; given, the
            hallucinated loop closures are added (``hallucinated_loop_closures``).
        cache: ``graph_cache(graph, ...)``, if already computed.
    """
    nodes_xy, u, cache, closures = _hallucinate(
        graph, path_xy_m, unknown_fractions, spec, occupied_fractions, cache
    )
    return _grow(graph, cache.weights, nodes_xy, u, spec, closures)


def hallucinated_reward(
    graph: PoseGraph,
    path_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    spec: RewardSpec = DEFAULT_SPEC,
    *,
    occupied_fractions: np.ndarray | None = None,
    cache: GraphCache | None = None,
) -> HallucinatedReward:
    """Placed's reward of a path: (n · τ_w)^(1/n) of the graph grown along it, n = N + M.

    Equal to ``d_optimality(*hallucinated_graph(...)[:4])`` (tested). Without loop closures it
    is computed as exp((log n + log τ_w(graph) + Σ_k log w_k) / n), w_k the chain's edge
    weights; when closures are added, from the grown graph's own log τ_w (one sparse LU).

    Args:
        graph, path_xy_m, unknown_fractions, spec, occupied_fractions: as
            ``hallucinated_graph``.
        cache: ``graph_cache(graph, ...)``, if already computed (a caller scoring many paths on
            one graph pays for the eigenvalues and the sparse LU once).
    """
    nodes_xy, u, cache, closures = _hallucinate(
        graph, path_xy_m, unknown_fractions, spec, occupied_fractions, cache
    )
    if closures is not None and len(closures[0]):
        grown = _grow(graph, cache.weights, nodes_xy, u, spec, closures)
        t = log_spanning_tree_count(grown.num_nodes, grown.edge_i, grown.edge_j, grown.weights)
        n = grown.num_nodes
        return HallucinatedReward(float(np.exp((np.log(n) + t) / n)), grown.num_closures)
    n = graph.num_nodes + len(u)
    t = float(cache.log_tree_count) + float(np.sum(np.log(_chain_weights(u, spec))))
    return HallucinatedReward(float(np.exp((np.log(n) + t) / n)), 0)
