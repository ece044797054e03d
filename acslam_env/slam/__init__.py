"""Localization and mapping: occupancy grids, localization back-ends, map merging."""

from acslam_env.slam.localization import LOCALIZATION, OdometryLocalization, PerfectLocalization
from acslam_env.slam.merge import merge_logodds, warp_to_world
from acslam_env.slam.occupancy import LogOddsMap, classify

__all__ = [
    "LOCALIZATION",
    "LogOddsMap",
    "OdometryLocalization",
    "PerfectLocalization",
    "classify",
    "merge_logodds",
    "warp_to_world",
]
