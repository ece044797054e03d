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
from acslam_env.slam.merge import merge_logodds, warp_to_world
from acslam_env.slam.occupancy import LogOddsMap, classify
from acslam_env.slam.pose_graph import OptimizationResult, PoseGraph

__all__ = [
    "GraphSLAM",
    "LogOddsMap",
    "OptimizationResult",
    "PoseGraph",
    "SlamSpec",
    "classify",
    "d_optimality",
    "edge_weight",
    "graph_d_optimality",
    "log_spanning_tree_count",
    "merge_logodds",
    "warp_to_world",
    "weighted_laplacian",
]
