"""The server's reward: Placed's D-optimality of the pose graph hallucinated along each path.

References:
    J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying
    Graph Structure", IROS 2021 (the reward and its public code).
    M. F. Ahmed et al., "Efficient Frontier Management for Collaborative Active SLAM", MFI 2024
    (the reward matrix R = [reward, x, y], and the multi-robot code's entropy variant).

One entry point, ``reward_matrix(robot, navigator, plan, xy_m, spec)``, with its settings in one
``RewardSpec``. The modules, in the order a reward is computed:

- ``spec``: ``RewardSpec`` and the public code's constants (``ODOM_COV``, ...).
- ``matrix``: the entry point: paths, unknown fractions, the rewards of a set of points.
- ``chain``: the hallucinated chain along a path and the D-optimality of the grown graph.
- ``closures``: the hallucinated loop closures (optional), and ``footprint``, the sensor
  footprints whose overlap decides them.
- ``entropy``: the multi-robot code's variant (ray entropy and distance terms).

The graph maths under it (edge weights, weighted Laplacian, spanning-tree counts) is a property
of any pose graph and stays in ``acslam_env.slam.d_optimality``; the env's uncertainty term uses
it too.
"""

from acslam_env.reward.chain import (
    GraphCache,
    HallucinatedGraph,
    HallucinatedReward,
    graph_cache,
    hallucinated_graph,
    hallucinated_node_indices,
    hallucinated_reward,
    path_node_indices,
)
from acslam_env.reward.closures import first_edge_information, hallucinated_loop_closures
from acslam_env.reward.entropy import entropy_variant_reward, mean_ray_entropy, ray_cells
from acslam_env.reward.footprint import footprint_overlap_area
from acslam_env.reward.matrix import RewardMatrix, reward_matrix
from acslam_env.reward.spec import (
    DEFAULT_SPEC,
    INFO_RADIUS_M,
    ODOM_COV,
    PATH_POINTS_PER_NODE,
    REWARD_VARIANTS,
    RewardSpec,
)

__all__ = [
    "DEFAULT_SPEC",
    "INFO_RADIUS_M",
    "ODOM_COV",
    "PATH_POINTS_PER_NODE",
    "REWARD_VARIANTS",
    "GraphCache",
    "HallucinatedGraph",
    "HallucinatedReward",
    "RewardMatrix",
    "RewardSpec",
    "entropy_variant_reward",
    "first_edge_information",
    "footprint_overlap_area",
    "graph_cache",
    "hallucinated_graph",
    "hallucinated_loop_closures",
    "hallucinated_node_indices",
    "hallucinated_reward",
    "mean_ray_entropy",
    "path_node_indices",
    "ray_cells",
    "reward_matrix",
]
