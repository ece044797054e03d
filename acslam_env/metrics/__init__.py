"""Measures of an exploration run: pure functions on numpy arrays, each documented with its
formula in its module.

- ``coverage``: coverage, explored area, time to a coverage level, overlap between robots, and
  the paper script's coverage (``coverage_paper``).
- ``map_quality``: SSIM, RMSE, alignment error and acceptance index of a map against the ground
  truth, and the paper script's ``*_paper_compat`` variants.
- ``trajectory``: absolute trajectory error.
"""

from acslam_env.metrics.coverage import (
    coverage,
    coverage_paper,
    explored_area_m2,
    overlap_area_m2,
    overlap_share,
    time_to_coverage_s,
)
from acslam_env.metrics.map_quality import (
    acceptance_index,
    alignment_error_m,
    bounding_walls,
    evaluation_region,
    known_bounding_box,
    map_quality_scores,
    map_saver_image,
    occupancy_rmse,
    occupancy_values,
    paper_compat_scores,
    ssim,
)
from acslam_env.metrics.trajectory import absolute_trajectory_error_m

__all__ = [
    "absolute_trajectory_error_m",
    "acceptance_index",
    "alignment_error_m",
    "bounding_walls",
    "coverage",
    "coverage_paper",
    "evaluation_region",
    "explored_area_m2",
    "known_bounding_box",
    "map_quality_scores",
    "map_saver_image",
    "occupancy_rmse",
    "occupancy_values",
    "overlap_area_m2",
    "overlap_share",
    "paper_compat_scores",
    "ssim",
    "time_to_coverage_s",
]
