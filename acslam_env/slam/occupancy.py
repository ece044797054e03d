"""Log-odds occupancy mapping (Moravec & Elfes 1985; Thrun, Burgard & Fox, *Probabilistic
Robotics*, ch. 9, inverse sensor model).

Each beam lowers the log-odds of the cells it crosses (free) and raises the cell it ends in
(occupied) when it hit something. Beams are traversed exactly (Amanatides & Woo), so one scan
touches only the cells under it: the cost of an update does not grow with the map.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

L_OCC = 0.85  # log(0.7 / 0.3): a hit
L_FREE = -0.4  # log(0.4 / 0.6): a pass-through
L_CLAMP = 5.0  # |log-odds| cap, so a changed cell can be re-learnt
OCC_THRESHOLD = 0.5  # log-odds above: OCCUPIED (p > 0.62)
FREE_THRESHOLD = -0.2  # log-odds below: FREE (p < 0.45); one pass-through suffices


@njit(cache=True)
def _integrate(logodds, resolution_m, origin_x, origin_y, pose, angles, ranges, hits, bbox):
    rows, cols = logodds.shape
    px = (pose[0] - origin_x) / resolution_m
    py = (pose[1] - origin_y) / resolution_m
    big = 1e30
    for b in range(angles.shape[0]):
        theta = pose[2] + angles[b]
        dx = np.cos(theta)
        dy = np.sin(theta)
        # A hit is pushed half a cell past the measured surface so that it lands in the wall
        # cell that stopped the beam rather than in the free cell in front of it.
        t_end = ranges[b] / resolution_m + (0.5 if hits[b] else 0.0)
        cx = int(np.floor(px))
        cy = int(np.floor(py))
        step_x = 1 if dx > 0 else -1
        step_y = 1 if dy > 0 else -1
        if dx != 0.0:
            t_max_x = ((cx + 1.0 if dx > 0 else float(cx)) - px) / dx
            t_delta_x = abs(1.0 / dx)
        else:
            t_max_x = big
            t_delta_x = big
        if dy != 0.0:
            t_max_y = ((cy + 1.0 if dy > 0 else float(cy)) - py) / dy
            t_delta_y = abs(1.0 / dy)
        else:
            t_max_y = big
            t_delta_y = big
        while True:
            t_next = min(t_max_x, t_max_y)
            inside = 0 <= cx < cols and 0 <= cy < rows
            last = t_next >= t_end
            if inside:
                if last and hits[b]:
                    logodds[cy, cx] = min(logodds[cy, cx] + L_OCC, L_CLAMP)
                else:
                    logodds[cy, cx] = max(logodds[cy, cx] + L_FREE, -L_CLAMP)
                bbox[0] = min(bbox[0], cy)
                bbox[1] = min(bbox[1], cx)
                bbox[2] = max(bbox[2], cy + 1)
                bbox[3] = max(bbox[3], cx + 1)
            if last:
                break
            if t_max_x < t_max_y:
                t_max_x += t_delta_x
                cx += step_x
            else:
                t_max_y += t_delta_y
                cy += step_y


def classify(logodds: np.ndarray) -> np.ndarray:
    """Log-odds (H, W) -> int8 cells FREE / OCCUPIED / UNKNOWN."""
    cells = np.full(logodds.shape, UNKNOWN, dtype=np.int8)
    cells[logodds < FREE_THRESHOLD] = FREE
    cells[logodds > OCC_THRESHOLD] = OCCUPIED
    return cells


class LogOddsMap:
    """One robot's occupancy map in its own frame, as log-odds, with the box of cells it has seen.

    Attributes:
        logodds: float32 (H, W), 0 = unknown.
        resolution_m: cell size [m].
        origin_xy_m: lower-left corner of cell (0, 0) in the robot's frame [m].
        seen_box: (row0, col0, row1, col1), half-open box around every cell a scan touched;
            row1 <= row0 while nothing has been seen.
    """

    def __init__(
        self, shape: tuple[int, int], resolution_m: float, origin_xy_m: tuple[float, float]
    ) -> None:
        self.logodds = np.zeros(shape, dtype=np.float32)
        self.resolution_m = float(resolution_m)
        self.origin_xy_m = (float(origin_xy_m[0]), float(origin_xy_m[1]))
        self.seen_box = np.array([shape[0], shape[1], 0, 0], dtype=np.int64)

    def clear(self) -> None:
        self.logodds[:] = 0.0
        self.seen_box[:] = (self.logodds.shape[0], self.logodds.shape[1], 0, 0)

    def integrate(
        self, pose: np.ndarray, angles_rad: np.ndarray, ranges_m: np.ndarray, hits: np.ndarray
    ) -> None:
        """Fuse one scan taken at ``pose`` (x, y, yaw) in this map's frame."""
        _integrate(
            self.logodds,
            self.resolution_m,
            self.origin_xy_m[0],
            self.origin_xy_m[1],
            np.asarray(pose, dtype=np.float64),
            np.asarray(angles_rad, dtype=np.float64),
            np.asarray(ranges_m, dtype=np.float64),
            np.asarray(hits, dtype=np.bool_),
            self.seen_box,
        )

    def to_grid(self) -> OccupancyGrid:
        return OccupancyGrid(classify(self.logodds), self.resolution_m, self.origin_xy_m)
