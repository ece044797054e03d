"""Frontier detection on occupancy maps.

- :func:`detect_frontiers`: the OpenCV detector of Placed & Castellanos (IROS 2021), after
  rrt_exploration's ``getfrontier.py`` (Umari & Mukhopadhyay 2017).
- :class:`RRTFrontierDetector`: rrt_exploration's global and local RRT frontier detectors
  (Umari & Mukhopadhyay, IROS 2017).

- :func:`still_frontier`: whether stored points are still frontiers of the current map;
  :func:`unknown_fraction`: the unknown share of a disc around points (PER_UNK within RAD).
"""

from acslam_env.frontiers.filter import still_frontier, unknown_fraction
from acslam_env.frontiers.opencv_detector import detect_frontiers
from acslam_env.frontiers.rrt_detector import RRTFrontierDetector

__all__ = ["RRTFrontierDetector", "detect_frontiers", "still_frontier", "unknown_fraction"]
