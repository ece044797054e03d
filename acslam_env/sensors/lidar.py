"""2-D lidar: exact grid ray casting against the ground truth, batched over robots and beams.

Each beam is traversed cell by cell with the voxel-traversal algorithm of Amanatides & Woo,
"A Fast Voxel Traversal Algorithm for Ray Tracing" (Eurographics 1987), the cell walk of
:mod:`acslam_env.world.raycast`, so the first occupied cell a beam enters is found exactly, never
skipped at a corner. The range is the distance from the sensor to the boundary of that cell (the
wall's surface), plus Gaussian range noise. Anything outside the grid counts as a wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from acslam_env.world.grid import OccupancyGrid
from acslam_env.world.raycast import next_cell, start_walk


@dataclass(frozen=True)
class LidarSpec:
    """A planar lidar. Angles are measured from the robot's heading, counter-clockwise.

    Attributes:
        beams: number of beams, spread evenly over the field of view.
        fov_rad: field of view [rad]; 2*pi is a full turn (no duplicate beam at +pi).
        range_m: maximum range [m]; a beam that hits nothing reports this and ``hit=False``.
        noise_std_m: standard deviation of the Gaussian range noise [m].
    """

    beams: int = 360
    fov_rad: float = 2.0 * np.pi
    range_m: float = 8.0
    noise_std_m: float = 0.01

    def beam_angles_rad(self) -> np.ndarray:
        """(beams,) angles [rad] relative to the heading."""
        if np.isclose(self.fov_rad, 2.0 * np.pi):
            return -np.pi + np.arange(self.beams) * (2.0 * np.pi / self.beams)
        return np.linspace(-self.fov_rad / 2.0, self.fov_rad / 2.0, self.beams)


@njit(cache=True)
def _cast(occupied, resolution_m, origin_x, origin_y, poses, angles, range_m, ranges, hits):
    rows, cols = occupied.shape
    for r in range(poses.shape[0]):
        # Sensor position in cell units (x along columns, y along rows).
        px = (poses[r, 0] - origin_x) / resolution_m
        py = (poses[r, 1] - origin_y) / resolution_m
        max_t = range_m / resolution_m
        for b in range(angles.shape[0]):
            theta = poses[r, 2] + angles[b]
            # A unit direction: t is the distance travelled [cells].
            walk = start_walk(px, py, np.cos(theta), np.sin(theta))
            t = 0.0
            hit = False
            while t <= max_t:
                if (
                    walk.x < 0
                    or walk.y < 0
                    or walk.x >= cols
                    or walk.y >= rows
                    or occupied[walk.y, walk.x]
                ):
                    hit = True
                    break
                walk, t = next_cell(walk)
            if hit and t <= max_t:
                ranges[r, b] = t * resolution_m
                hits[r, b] = True
            else:
                ranges[r, b] = range_m
                hits[r, b] = False


def cast_rays(
    occupied: np.ndarray,
    resolution_m: float,
    origin_xy_m: tuple[float, float],
    poses: np.ndarray,
    angles_rad: np.ndarray,
    range_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free ranges of every beam of every robot.

    Args:
        occupied: bool (H, W) ground-truth walls, row = y (row 0 lowest).
        resolution_m: cell size [m].
        origin_xy_m: world (x, y) of the lower-left grid corner [m].
        poses: (R, 3) sensor poses (x [m], y [m], yaw [rad]) in the grid's frame.
        angles_rad: (B,) beam angles relative to the yaw [rad].
        range_m: maximum range [m].

    Returns:
        ranges_m (R, B) float64 and hit (R, B) bool (False: nothing within range).
    """
    poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
    angles = np.ascontiguousarray(angles_rad, dtype=np.float64)
    ranges = np.empty((poses.shape[0], angles.shape[0]), dtype=np.float64)
    hits = np.empty(ranges.shape, dtype=np.bool_)
    _cast(
        np.ascontiguousarray(occupied, dtype=np.bool_),
        float(resolution_m),
        float(origin_xy_m[0]),
        float(origin_xy_m[1]),
        poses,
        angles,
        float(range_m),
        ranges,
        hits,
    )
    return ranges, hits


class Lidar:
    """A lidar mounted on every robot, casting against one ground-truth grid."""

    def __init__(self, world: OccupancyGrid, spec: LidarSpec) -> None:
        self.spec = spec
        self.angles_rad = spec.beam_angles_rad()
        self._occupied = np.ascontiguousarray(world.occupied_mask())
        self._resolution_m = world.resolution_m
        self._origin_xy_m = world.origin_xy_m

    def scan(
        self, true_poses: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Noisy ranges (R, B) [m] and hit flags (R, B) for robots at ``true_poses`` (R, 3)."""
        ranges, hits, _ = self.scan_with_truth(true_poses, rng)
        return ranges, hits

    def scan_with_truth(
        self, true_poses: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``scan`` (the same draws from ``rng``) and the noise-free ranges (R, B) [m] of the
        same beams: the scan's true geometry."""
        true_ranges, hits = cast_rays(
            self._occupied,
            self._resolution_m,
            self._origin_xy_m,
            true_poses,
            self.angles_rad,
            self.spec.range_m,
        )
        ranges = true_ranges
        if self.spec.noise_std_m > 0:
            noise = rng.normal(0.0, self.spec.noise_std_m, size=ranges.shape)
            ranges = np.where(hits, np.clip(ranges + noise, 0.0, self.spec.range_m), ranges)
        return ranges, hits, true_ranges

    def line_of_sight(self, a_xy_m: np.ndarray, b_xy_m: np.ndarray) -> bool:
        """Whether the straight segment from a to b [m] crosses no wall."""
        d = np.asarray(b_xy_m, dtype=np.float64) - np.asarray(a_xy_m, dtype=np.float64)
        gap = float(np.hypot(d[0], d[1]))
        ray = np.array([[a_xy_m[0], a_xy_m[1], np.arctan2(d[1], d[0])]])
        _, hit = cast_rays(
            self._occupied, self._resolution_m, self._origin_xy_m, ray, np.zeros(1), max(gap, 1e-9)
        )
        return not hit[0, 0]


def reference_first_hit_cells(
    occupied: np.ndarray,
    resolution_m: float,
    origin_xy_m: tuple[float, float],
    pose: np.ndarray,
    angles_rad: np.ndarray,
    range_m: float,
    step_cells: float = 0.01,
) -> np.ndarray:
    """Dense brute-force reference: march every beam in tiny steps and report the first wall cell.

    Returns (B, 2) int (row, col) of the first occupied (or out-of-grid) cell, (-1, -1) when the
    beam reaches ``range_m`` without a hit. Slow on purpose; used to check ``cast_rays``.
    """
    t = np.arange(0.0, range_m / resolution_m, step_cells)
    px = (pose[0] - origin_xy_m[0]) / resolution_m
    py = (pose[1] - origin_xy_m[1]) / resolution_m
    theta = pose[2] + np.asarray(angles_rad)[:, None]
    cols = np.floor(px + t[None, :] * np.cos(theta)).astype(np.int64)
    rows = np.floor(py + t[None, :] * np.sin(theta)).astype(np.int64)
    inside = (rows >= 0) & (rows < occupied.shape[0]) & (cols >= 0) & (cols < occupied.shape[1])
    wall = ~inside
    wall[inside] = occupied[rows[inside], cols[inside]]
    first = np.argmax(wall, axis=1)
    found = wall[np.arange(wall.shape[0]), first]
    out = np.stack([rows[np.arange(len(first)), first], cols[np.arange(len(first)), first]], 1)
    out[~found] = -1
    return out
