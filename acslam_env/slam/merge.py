"""Map merging with known initial poses, as multirobot_map_merge does when the robots' start
poses are given: each robot's map is warped into the world frame through the transform of its
start pose, and the log-odds of all robots are added (independent evidence fuses by addition).
"""

from __future__ import annotations

import cv2
import numpy as np

from acslam_env.slam.occupancy import LogOddsMap


def _pixel_to_frame(resolution_m: float, origin_xy_m: tuple[float, float]) -> np.ndarray:
    """3x3 map from OpenCV pixel coordinates (col, row; centres at integers) to frame metres."""
    return np.array(
        [
            [resolution_m, 0.0, origin_xy_m[0] + 0.5 * resolution_m],
            [0.0, resolution_m, origin_xy_m[1] + 0.5 * resolution_m],
            [0.0, 0.0, 1.0],
        ]
    )


def _pose_matrix(pose: np.ndarray) -> np.ndarray:
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([[c, -s, pose[0]], [s, c, pose[1]], [0.0, 0.0, 1.0]])


def warp_to_world(
    local: LogOddsMap,
    world_from_local: np.ndarray,
    world_shape: tuple[int, int],
    world_resolution_m: float,
    world_origin_xy_m: tuple[float, float],
) -> np.ndarray:
    """One robot's evidence (log-odds units, ``occupancy.LOGODDS_UNIT``) resampled (nearest
    cell) onto the world grid as float32 (exact integers); 0 where it saw nothing.

    Args:
        world_from_local: (3,) pose of the robot's map frame in the world frame.
    """
    world_px_to_m = _pixel_to_frame(world_resolution_m, world_origin_xy_m)
    local_px_to_m = _pixel_to_frame(local.resolution_m, local.origin_xy_m)
    # For each world pixel, where to read in the local image (the inverse map OpenCV wants).
    local_px_from_world_px = (
        np.linalg.inv(local_px_to_m) @ np.linalg.inv(_pose_matrix(world_from_local)) @ world_px_to_m
    )
    return cv2.warpAffine(
        local.evidence.astype(np.float32),
        local_px_from_world_px[:2],
        (world_shape[1], world_shape[0]),
        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )


def merge_logodds(
    maps: list[LogOddsMap],
    world_from_local: list[np.ndarray],
    world_shape: tuple[int, int],
    world_resolution_m: float,
    world_origin_xy_m: tuple[float, float],
) -> np.ndarray:
    """Sum of every robot's evidence (log-odds units) in the world frame, float32 (H, W);
    ``occupancy.classify`` reads it."""
    merged = np.zeros(world_shape, dtype=np.float32)
    for local, pose in zip(maps, world_from_local, strict=True):
        merged += warp_to_world(local, pose, world_shape, world_resolution_m, world_origin_xy_m)
    return merged
