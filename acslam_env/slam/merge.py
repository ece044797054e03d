"""The merged map: every robot's map placed in the world frame and fused.

With known initial poses (``map_merge="known"``), as multirobot_map_merge does when the robots'
start poses are given, each robot's map is warped into the world frame through the transform of
its start pose; with ``map_merge="estimated"``, each map's frame is found by feature matching
against robot_0's map (``feature_merge.estimate_relative_pose``), every ``merge_period_s``. The
log-odds of all placed maps are added (independent evidence fuses by addition).
"""

from __future__ import annotations

import cv2
import numpy as np

from acslam_env.config import EnvConfig
from acslam_env.geometry import compose
from acslam_env.slam.feature_merge import estimate_relative_pose
from acslam_env.slam.occupancy import LogOddsMap
from acslam_env.world import OccupancyGrid

SEEN_MARGIN_CELLS = 2  # unknown room around a map's seen box for feature matching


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


class MapMerger:
    """The frames of the merged map and the merge itself, for one episode.

    Args:
        config: ``map_merge``, ``merge_period_s``, ``merge_confidence``.
        world: the ground truth, whose grid the merged map shares.
        start_poses: (R, 3) the robots' start poses in the world frame.

    Attributes:
        merge_from_local: per robot, its map's frame in the merged map: the known start pose,
            or the estimated one (robot_0's frame anchors the world), None until one is found.
    """

    def __init__(self, config: EnvConfig, world: OccupancyGrid, start_poses: np.ndarray) -> None:
        self.config = config
        self.world = world
        estimated = config.map_merge == "estimated"
        self.merge_from_local: list[np.ndarray | None] = [
            pose.copy() if i == 0 or not estimated else None for i, pose in enumerate(start_poses)]
        self._next_estimate_s = 0.0
        self._warped: dict[int, tuple] = {}  # robot -> ((map, version, frame), its warp)

    def merged_logodds(self, maps: list[LogOddsMap], time_s: float) -> np.ndarray:
        """The merged evidence at ``time_s``, after re-estimating the frames when that is due."""
        if self.config.map_merge == "estimated" and time_s >= self._next_estimate_s:
            self._next_estimate_s = time_s + self.config.merge_period_s
            self._estimate_frames(maps)
        return self.merged_logodds_in_current_frames(maps)

    def merged_logodds_in_current_frames(self, maps: list[LogOddsMap]) -> np.ndarray:
        """The merged evidence with the frames as they stand (``merge_logodds`` of the maps in
        those frames; changes nothing but a cache). Each map is warped again only when it or its
        frame changed since its last warp: the sum of exact integers is the same whatever was
        kept."""
        world = self.world
        merged = np.zeros(world.shape, dtype=np.float32)
        for i, pose in enumerate(self.merge_from_local):
            if pose is None:
                continue
            key = (id(maps[i]), maps[i].version, pose.tobytes())
            cached = self._warped.get(i)
            if cached is None or cached[0] != key:
                cached = (key, warp_to_world(maps[i], pose, world.shape, world.resolution_m,
                                             world.origin_xy_m))
                self._warped[i] = cached
            merged += cached[1]
        return merged

    def _estimate_frames(self, maps: list[LogOddsMap]) -> None:
        """Place every other robot's map on robot_0's by feature matching; a map whose match
        is not confident enough keeps its last frame (or stays out of the merge)."""

        def seen(lmap: LogOddsMap) -> OccupancyGrid:
            return lmap.crop_grid(lmap.crop_box(SEEN_MARGIN_CELLS))

        reference = seen(maps[0])
        for i in range(1, len(maps)):
            found = estimate_relative_pose(reference, seen(maps[i]),
                                           confidence_threshold=self.config.merge_confidence)
            if found is not None:
                anchor = self.merge_from_local[0]
                assert anchor is not None  # robot_0's frame is known from the start
                self.merge_from_local[i] = compose(anchor, found.pose)
