"""Localization and mapping: occupancy grids, the pose graph and its SLAM front end,
D-optimality, and map merging."""

from acslam_env.slam.merge import merge_logodds, warp_to_world
from acslam_env.slam.occupancy import LogOddsMap, classify

__all__ = [
    "LogOddsMap",
    "classify",
    "merge_logodds",
    "warp_to_world",
]
