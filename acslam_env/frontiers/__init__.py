"""Frontier detection on occupancy maps.

- :func:`detect_frontiers`: the OpenCV detector of Placed & Castellanos (IROS 2021), after
  rrt_exploration's ``getfrontier.py`` (Umari & Mukhopadhyay 2017).
- :class:`RRTFrontierDetector`: rrt_exploration's global and local RRT frontier detectors
  (Umari & Mukhopadhyay, IROS 2017).

- :func:`still_frontier`: whether stored points are still frontiers of the current map;
  :func:`unknown_fraction`: the unknown share of a disc around points (PER_UNK within RAD);
  :func:`occupied_fraction`: its occupied share.
- Placed's filter node: :func:`mean_shift` (flat-kernel mean shift, Comaniciu & Meer 2002),
  :func:`unknown_area_m2` (unknown area within a radius) and :func:`costmap_value` (the
  robot's costmap on costmap_2d's 0-100 scale).
"""

from acslam_env.frontiers.filter import (
    costmap_value,
    occupied_fraction,
    still_frontier,
    unknown_and_occupied_fractions,
    unknown_area_m2,
    unknown_fraction,
)
from acslam_env.frontiers.mean_shift import mean_shift
from acslam_env.frontiers.opencv_detector import detect_frontiers
from acslam_env.frontiers.rrt_detector import RRTFrontierDetector

__all__ = [
    "RRTFrontierDetector",
    "costmap_value",
    "detect_frontiers",
    "mean_shift",
    "occupied_fraction",
    "still_frontier",
    "unknown_and_occupied_fractions",
    "unknown_area_m2",
    "unknown_fraction",
]
