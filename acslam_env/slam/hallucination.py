"""Placed's reward for a goal: the D-optimality of the pose graph hallucinated along the path.

References:
    J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying
    Graph Structure", IROS 2021; its public code (``aslam_rosbot/scripts/controller_graphD.py``,
    ``hallucinateGraph`` and the reward loop of its ``node()``).
    M. F. Ahmed et al., "Efficient Frontier Management for Collaborative Active SLAM", MFI 2024;
    its multi-robot code (``MF-Ahmed/aslam_rosbot``, ``thesis_ws/.../controller_graphD.py`` and
    ``functions.py``: ``compute_entropy``, ``count_digits_before_decimal``), whose reward adds a
    ray-entropy term and a distance term to the D-optimality.

The hallucination, as the public code does it: along the planned path of P points to a goal,
add ceil(P / 100) nodes plus one at the path's end, chained from the graph's *last* node by
odometry edges of information Ω_k = (1 + u_k) · ODOM_COV⁻¹ / 2, u_k the unknown fraction of the
robot's map within ``INFO_RADIUS_M`` of node k (more unknown around it: more to observe there,
a more informative edge). The reward is Placed's graph criterion of the grown graph,
(n · τ_w)^(1/n) (``acslam_env.slam.d_optimality.d_optimality``), each edge weighted by
``edge_weight`` of its Ω.

Fast and exact: the hallucinated nodes form a chain hanging from one node, and every edge of a
pendant chain is a bridge, in every spanning tree, so τ_w(grown) = τ_w(graph) · Π_k w_k
(Kirchhoff's theorem gives the same: the grown reduced Laplacian is block triangular after
eliminating the chain from its free end, each step leaving a pivot w_k). The existing graph's
log τ_w is therefore computed once (one sparse LU) per set of goals, and each goal costs O(M).
``hallucinated_graph`` builds the grown graph explicitly, for checking and for drawing.

Quirks of the public code, and which are kept:

- Kept: the hallucinated information is the constant ``ODOM_COV⁻¹ / 2`` scaled by (1 + u),
  whatever the robot's own odometry model (so its weights differ in scale from the real
  graph's edges); nodes_per_cells = 100 (``PLAN_POINT_TH_``); the chain starts at the graph's last
  node (the last keyframe), not at the robot's current pose.
- Not kept: the public code picks the ceil(P / 100) intermediate path points at random
  (``np.random.choice(np.arange(1, P - 2))``: never the last-but-one point, and it fails for
  P = 2 or 3); here they are evenly spaced by index (``hallucinated_node_indices``), so a reward
  is a deterministic function of the map. Its hallucinated loop closures (edges to overlapping
  old nodes where the occupied share exceeds 3 %) are left out, so the chain stays pendant.
  networkx's ``Graph`` keeps only the last of two parallel edges; ``weighted_laplacian`` adds
  them up. A goal within 0.25 m of the robot is not dropped, and a single goal or a graph
  without edges is scored like any other (the public code picks them at random or steps aside).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from acslam_env.slam.d_optimality import edge_weight, log_spanning_tree_count
from acslam_env.slam.occupancy import FREE_THRESHOLD, OCC_THRESHOLD
from acslam_env.world.grid import world_to_cell
from acslam_env.world.raycast import segment_cells

if TYPE_CHECKING:
    from acslam_env.slam.pose_graph import PoseGraph

__all__ = [
    "DISTANCE_DECAY_PER_M",
    "INFO_RADIUS_M",
    "NODES_PER_CELLS",
    "ODOM_COV",
    "HallucinatedGraph",
    "digits_before_decimal",
    "entropy_variant_reward",
    "hallucinated_d_optimality",
    "hallucinated_graph",
    "hallucinated_node_indices",
    "mean_ray_entropy",
    "ray_cells",
]

# The public code's odometry covariance of a hallucinated edge (x [m²], y [m²], yaw [rad²]).
ODOM_COV = np.array([[0.04, 0.001, 0.0], [0.001, 0.04, 0.0], [0.0, 0.0, 0.008]])
ODOM_COV.setflags(write=False)
NODES_PER_CELLS = 100  # one hallucinated node per this many path points (PLAN_POINT_TH_)
INFO_RADIUS_M = 1.5  # radius of the unknown fraction around a hallucinated node [m]
DISTANCE_DECAY_PER_M = 0.6  # the entropy variant's exp(-0.6 d) ("decay_factor") [1/m]


class HallucinatedGraph(NamedTuple):
    """A pose graph grown by a hallucinated chain: what ``d_optimality`` takes, and where the
    new nodes lie.

    Attributes:
        num_nodes: N + M, the old nodes and the M new ones (indices N .. N + M - 1).
        edge_i, edge_j: (E + M,) endpoints; the new edges chain N - 1 -> N -> ... -> N + M - 1.
        weights: (E + M,) ``edge_weight`` of every edge's information.
        nodes_xy_m: (M, 2) positions of the new nodes (the path's frame) [m].
    """

    num_nodes: int
    edge_i: np.ndarray
    edge_j: np.ndarray
    weights: np.ndarray
    nodes_xy_m: np.ndarray


def hallucinated_node_indices(num_points: int, nodes_per_cells: int = NODES_PER_CELLS
                              ) -> np.ndarray:
    """Indices into a path of P points of the hallucinated nodes, M = ceil(P / nodes_per_cells)
    + 1 of them: m = ceil(P / nodes_per_cells) evenly spaced ones, floor(k (P - 1) / (m + 1)) for
    k = 1 .. m (strictly between the path's ends when P >= m + 2; on its first point otherwise),
    then the last point, P - 1.

    Args:
        num_points: P >= 1, the path's points (cells, start and end included).
        nodes_per_cells: >= 1.

    Returns:
        int64 (M,) non-decreasing indices in [0, P).
    """
    p = int(num_points)
    if p < 1:
        raise ValueError(f"a path needs at least one point, got {num_points}")
    if int(nodes_per_cells) != nodes_per_cells or nodes_per_cells < 1:
        raise ValueError(f"nodes_per_cells must be an integer >= 1, got {nodes_per_cells}")
    m = -(-p // int(nodes_per_cells))  # ceil
    k = np.arange(1, m + 1, dtype=np.int64)
    return np.append((k * (p - 1)) // (m + 1), p - 1)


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
                nodes_per_cells: int) -> tuple[np.ndarray, np.ndarray]:
    path = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    idx = hallucinated_node_indices(len(path), nodes_per_cells)
    u = np.asarray(unknown_fractions, dtype=np.float64).reshape(-1)
    if len(u) != len(idx):
        raise ValueError(f"a path of {len(path)} points gets {len(idx)} hallucinated nodes, "
                         f"so {len(idx)} unknown fractions; got {len(u)}")
    return path[idx], u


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
) -> HallucinatedGraph:
    """The pose graph grown along a path, as edge arrays (see the module docstring).

    Args:
        graph: the robot's pose graph (N >= 1 nodes).
        path_xy_m: (P, 2) the path's points in the robot's frame [m], start first, P >= 1.
        unknown_fractions: (M,) u_k in [0, 1] at the new nodes, M = ceil(P / nodes_per_cells)
            + 1, in the order of ``hallucinated_node_indices``.
        odom_cov: the hallucinated edges' covariance (3, 3); information (1 + u) · inv / 2.
        nodes_per_cells: one intermediate node per this many path points.
        edge_weights: (E,) the graph's own edge weights, if already computed.
    """
    w_old = _graph_weights(graph, edge_weights)
    nodes_xy, u = _check_path(path_xy_m, unknown_fractions, nodes_per_cells)
    n, m = graph.num_nodes, len(u)
    chain = np.arange(n - 1, n + m, dtype=np.int64)
    return HallucinatedGraph(
        num_nodes=n + m,
        edge_i=np.concatenate([graph.edge_i, chain[:-1]]),
        edge_j=np.concatenate([graph.edge_j, chain[1:]]),
        weights=np.concatenate([w_old, _chain_weights(u, odom_cov)]),
        nodes_xy_m=nodes_xy,
    )


def hallucinated_d_optimality(
    graph: PoseGraph,
    path_xy_m: np.ndarray,
    unknown_fractions: np.ndarray,
    odom_cov: np.ndarray = ODOM_COV,
    nodes_per_cells: int = NODES_PER_CELLS,
    edge_weights: np.ndarray | None = None,
    log_tree_count: float | None = None,
) -> float:
    """Placed's reward of a path: (n · τ_w)^(1/n) of the graph grown along it, n = N + M.

    Equal to ``d_optimality(*hallucinated_graph(...)[:4])`` (tested), computed as
    exp((log n + log τ_w(graph) + Σ_k log w_k) / n), w_k the chain's edge weights.

    Args:
        graph, path_xy_m, unknown_fractions, odom_cov, nodes_per_cells: as
            ``hallucinated_graph``.
        edge_weights: (E,) ``edge_weight(graph.edge_info)``, if already computed (a caller
            scoring many paths on one graph pays for the eigenvalues once).
        log_tree_count: log τ_w of the graph with those weights
            (``log_spanning_tree_count``), if already computed; it is the one sparse LU.

    Returns:
        The reward (larger is better); 0.0 when the graph is disconnected (τ_w = 0).
    """
    _, u = _check_path(path_xy_m, unknown_fractions, nodes_per_cells)
    if log_tree_count is None:
        w_old = _graph_weights(graph, edge_weights)
        log_tree_count = log_spanning_tree_count(graph.num_nodes, graph.edge_i, graph.edge_j,
                                                 w_old)
    elif graph.num_nodes == 0:
        raise ValueError("the pose graph has no nodes")
    n = graph.num_nodes + len(u)
    t = float(log_tree_count) + float(np.sum(np.log(_chain_weights(u, odom_cov))))
    return float(np.exp((np.log(n) + t) / n))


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
