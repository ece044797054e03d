"""The OpenCV frontier detector of Placed & Castellanos (IROS 2021).

J. A. Placed and J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying
Graph Structure", IROS 2021. Their public detector (``frontier_opencv_detector.py``, called MAGS
when run on several robots) derives from ``getfrontier.py`` of rrt_exploration (H. Umari and
S. Mukhopadhyay, "Autonomous robotic exploration based on multiple rapidly-exploring randomized
trees", IROS 2017). The steps, as in that code:

1. The map as a grey image: occupied 0, free 255, unknown 205.
2. ``cv2.Canny(img, 0, 255)``: the grey-level changes as edges (free|unknown, free|occupied,
   unknown|occupied); free|unknown steps are weak edges there, kept only where they join strong
   ones (a quirk of the original kept here: see ``canny_thresholds``).
3. The obstacle mask ``cv2.inRange(img, 0, 1)``, grown by drawing its own contours 5 px thick,
   inverted and AND-ed with the edges: edges next to obstacles go, free|unknown edges stay.
4. The contours of what is left are drawn 2 px thick (joining broken edge pieces) and found again.
5. A contour is a frontier when the radius of its minimum enclosing circle is above
   ``min_radius_px`` (5 px in the original); its point is the contour's centroid (image moments).

The image is the grid array itself, so OpenCV's "row 0 at the top" is the grid's row 0 (lowest y):
the steps are symmetric under that flip, and results are returned in the grid's own (row, col).
"""

from __future__ import annotations

import cv2
import numpy as np

from acslam_env.errors import ConfigError
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN

__all__ = ["detect_frontiers"]

# Grey levels of the map image (as the original): occupied 0, unknown 205, free 255.
_IMG_OCCUPIED = 0
_IMG_UNKNOWN = 205
_IMG_FREE = 255
_OBSTACLE_GROW_PX = 5  # thickness [px] the obstacle contours are drawn with
_FRONTIER_JOIN_PX = 2  # thickness [px] the frontier contours are drawn with before re-finding


# The grey level of each int8 cell value, read through its byte (any value other than FREE /
# UNKNOWN is an obstacle: the original's image starts black).
_GREY_OF_BYTE = np.full(256, _IMG_OCCUPIED, np.uint8)
_GREY_OF_BYTE[np.uint8(FREE)] = _IMG_FREE
_GREY_OF_BYTE[np.uint8(UNKNOWN)] = _IMG_UNKNOWN


def _map_image(cells: np.ndarray) -> np.ndarray:
    if cells.dtype != np.int8:  # other integer maps: FREE and UNKNOWN kept, the rest obstacles
        cells = np.where((cells == FREE) | (cells == UNKNOWN), cells, OCCUPIED).astype(np.int8)
    return cv2.LUT(np.ascontiguousarray(cells).view(np.uint8), _GREY_OF_BYTE)


def detect_frontiers(
    cells: np.ndarray,
    min_radius_px: float = 5.0,
    *,
    keep_holes: bool = False,
    canny_thresholds: tuple[float, float] = (0.0, 255.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Frontier points of an occupancy map, one per frontier contour.

    Args:
        cells: int8 (H, W) map, values FREE / OCCUPIED / UNKNOWN (row 0 = lowest y).
        min_radius_px: a contour is kept when its minimum enclosing circle's radius [cells] is
            strictly above this (the original's ``radius > 5``); >= 0.
        keep_holes: the original retrieves every contour (``RETR_LIST``), so a frontier that
            closes on itself (free space all round an unknown patch) is reported twice, by its
            outer and its inner boundary. By default (False) only outer boundaries are kept
            (``RETR_CCOMP``, holes dropped); True reproduces the original's points and count.
        canny_thresholds: (low, high) hysteresis thresholds of ``cv2.Canny``, the original's
            (0, 255) by default. With them a free|unknown step (Sobel L1 magnitude 4 x 50 = 200)
            is only a *weak* edge: it is kept where it joins a strong one (an obstacle boundary,
            or a corner of the boundary, where the magnitude exceeds 255). On ragged lidar maps
            this filters speckle, but a straight free|unknown line between two wall stubs (an
            unseen doorway) can be lost entirely; a high threshold under 200 keeps every
            free|unknown boundary.

    Returns:
        ``(centroids_rc, radii_px)``: float64 (N, 2) frontier centroids as fractional (row, col)
        in cell units (integer values are cell centres, so ``cell_to_world`` applies to them
        directly), and float64 (N,) their enclosing-circle radii [cells]. Both (0, 2) / (0,) when
        there is no frontier. The order is OpenCV's contour order from ``cv2.findContours``
        (deterministic for a given map and OpenCV version; in practice contours whose first
        pixel comes later in row-major order come first).
    """
    cells = np.asarray(cells)
    if cells.ndim != 2:
        raise ValueError(f"cells must be a 2-D array, got shape {cells.shape}")
    if not min_radius_px >= 0:
        raise ConfigError(f"min_radius_px must be >= 0, got {min_radius_px}")

    img = _map_image(cells)

    obstacles = cv2.inRange(img, 0, 1)
    contours = cv2.findContours(obstacles, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)[-2]
    cv2.drawContours(obstacles, contours, -1, 255, _OBSTACLE_GROW_PX)
    not_near_obstacle = cv2.bitwise_not(obstacles)

    edges = cv2.Canny(img, float(canny_thresholds[0]), float(canny_thresholds[1]))
    frontier = cv2.bitwise_and(not_near_obstacle, edges)

    contours = cv2.findContours(frontier, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)[-2]
    cv2.drawContours(frontier, contours, -1, 255, _FRONTIER_JOIN_PX)

    mode = cv2.RETR_LIST if keep_holes else cv2.RETR_CCOMP
    contours, hierarchy = cv2.findContours(frontier, mode, cv2.CHAIN_APPROX_SIMPLE)[-2:]

    centroids: list[tuple[float, float]] = []
    radii: list[float] = []
    for i, contour in enumerate(contours):
        if not keep_holes and hierarchy[0, i, 3] != -1:
            continue  # a hole (inner boundary) of a frontier contour already listed
        _, radius = cv2.minEnclosingCircle(contour)
        if not radius > min_radius_px:
            continue
        m = cv2.moments(contour)
        # The original floors the centroid to integer pixels (and then places it on the cell's
        # lower-left corner): up to a cell of bias, dropped here as it only costs accuracy.
        if m["m00"] > 0:
            col, row = m["m10"] / m["m00"], m["m01"] / m["m00"]
        else:  # a degenerate (zero-area) contour: the mean of its points
            col, row = contour.reshape(-1, 2).mean(axis=0)
        centroids.append((float(row), float(col)))
        radii.append(float(radius))

    if not centroids:
        return np.zeros((0, 2), np.float64), np.zeros(0, np.float64)
    return np.asarray(centroids, np.float64), np.asarray(radii, np.float64)
