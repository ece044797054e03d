"""Localization and mapping: occupancy grids, the pose graph and its SLAM front end,
D-optimality, and map merging."""

from acslam_env.slam.d_optimality import (
    d_optimality,
    edge_weight,
    graph_d_optimality,
    log_spanning_tree_count,
    weighted_laplacian,
)
from acslam_env.slam.graph_slam import GraphSLAM, SlamSpec
from acslam_env.slam.hallucination import (
    ODOM_COV,
    entropy_variant_reward,
    hallucinated_d_optimality,
    hallucinated_graph,
    hallucinated_loop_closures,
    mean_ray_entropy,
)
from acslam_env.slam.merge import merge_logodds, warp_to_world
from acslam_env.slam.occupancy import LogOddsMap, classify
from acslam_env.slam.pose_graph import OptimizationResult, PoseGraph

__all__ = [
    "ODOM_COV",
    "GraphSLAM",
    "LogOddsMap",
    "OptimizationResult",
    "PoseGraph",
    "SlamSpec",
    "classify",
    "d_optimality",
    "edge_weight",
    "entropy_variant_reward",
    "graph_d_optimality",
    "hallucinated_d_optimality",
    "hallucinated_graph",
    "hallucinated_loop_closures",
    "log_spanning_tree_count",
    "mean_ray_entropy",
    "merge_logodds",
    "warp_to_world",
    "weighted_laplacian",
]
