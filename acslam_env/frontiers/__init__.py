"""Frontier detection on occupancy maps.

- :func:`detect_frontiers`: the OpenCV detector of Placed & Castellanos (IROS 2021), after
  rrt_exploration's ``getfrontier.py`` (Umari & Mukhopadhyay 2017).

An RRT-based detector (Umari & Mukhopadhyay 2017) is planned beside it, in its own module.
"""

from acslam_env.frontiers.opencv_detector import detect_frontiers

__all__ = ["detect_frontiers"]
