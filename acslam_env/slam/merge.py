"""The merged map: every robot's map placed in the world frame and fused.

With known initial poses (``map_merge="known"``), as multirobot_map_merge does when the robots'
start poses are given, each robot's map is warped into the world frame through the transform of
its start pose; with ``map_merge="estimated"``, each map's frame is found by feature matching
against robot_0's map (``feature_merge.estimate_relative_pose``), every ``merge_period_s``. The
log-odds of all placed maps are added (independent evidence fuses by addition).

``MapMerger`` keeps each map's warp and updates it on the world cells whose source cells
changed (``occupancy.ChangedBox``): it reads them through the warp's own lookup table, which
OpenCV's ``warpAffine`` itself gives (the warp of an image of cell indices), so the warp is the
same, bit for bit, as warping the whole map again.
"""

from __future__ import annotations

import cv2
import numpy as np

from acslam_env.config import EnvConfig
from acslam_env.geometry import compose
from acslam_env.slam.feature_merge import estimate_relative_pose
from acslam_env.slam.occupancy import ChangedBox, LogOddsMap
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


def _local_px_from_world_px(
    local: LogOddsMap,
    world_from_local: np.ndarray,
    world_resolution_m: float,
    world_origin_xy_m: tuple[float, float],
) -> np.ndarray:
    """3x3: for each world pixel, where to read in the local image (the inverse map OpenCV
    wants)."""
    world_px_to_m = _pixel_to_frame(world_resolution_m, world_origin_xy_m)
    local_px_to_m = _pixel_to_frame(local.resolution_m, local.origin_xy_m)
    return (
        np.linalg.inv(local_px_to_m) @ np.linalg.inv(_pose_matrix(world_from_local)) @ world_px_to_m
    )


def _warp(
    image: np.ndarray,
    local_px_from_world_px: np.ndarray,
    world_shape: tuple[int, int],
    outside: float,
) -> np.ndarray:
    """float32 ``image`` resampled (nearest pixel) onto the world grid; ``outside`` where a
    world pixel reads past the image."""
    return cv2.warpAffine(
        image,
        local_px_from_world_px[:2],
        (world_shape[1], world_shape[0]),
        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=outside,
    )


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
    return _warp(
        local.evidence.astype(np.float32),
        _local_px_from_world_px(local, world_from_local, world_resolution_m, world_origin_xy_m),
        world_shape,
        0.0,
    )


class _MapWarp:
    """One map's warp onto the world grid, updated where the map changed.

    In a new frame the map is warped whole (``warp_to_world``). After that, the world pixels
    whose source cells changed (the map's ``ChangedBox``) are read again through the warp's
    lookup table ``_source``: for each world pixel, the flat index of the local cell it reads
    (-1: none), made by warping images of the row and column indices with the same transform
    (exact in float32 below 2**24 cells a side), so that the values are ``warp_to_world``'s.
    The table is made at the first update in a frame (a map warped once in a frame, as an
    estimated frame may be, costs one warp).
    """

    def __init__(self, local: LogOddsMap, world: OccupancyGrid) -> None:
        self.map = local
        self._changed: ChangedBox = local.watch()
        self._world = world
        self._frame: bytes | None = None
        self._matrix = np.eye(3)  # local pixel from world pixel, and its inverse
        self._world_px_from_local_px: np.ndarray = np.eye(3)
        self._source: np.ndarray | None = None
        self.warped: np.ndarray = np.zeros(world.shape, dtype=np.float32)

    def update(
        self, local: LogOddsMap, world_from_local: np.ndarray
    ) -> tuple[int, int, int, int] | None:
        """Bring ``warped`` up to date with the map in the frame ``world_from_local``; returns
        the box (r0, c0, r1, c1) of world pixels it may have changed (None: none)."""
        box = self._changed.take(local.version)
        world = self._world
        if world_from_local.tobytes() != self._frame:
            self._frame = world_from_local.tobytes()
            self._matrix = _local_px_from_world_px(
                local, world_from_local, world.resolution_m, world.origin_xy_m
            )
            self._world_px_from_local_px = np.linalg.inv(self._matrix)
            self._source = None
            self.warped = _warp(local.evidence.astype(np.float32), self._matrix, world.shape, 0.0)
            return (0, 0, *world.shape)
        if box is None:
            return None
        if self._source is None:
            rows, cols = local.evidence.shape
            row_image = np.repeat(np.arange(rows, dtype=np.float32)[:, None], cols, axis=1)
            col_image = np.repeat(np.arange(cols, dtype=np.float32)[None, :], rows, axis=0)
            src_row = _warp(row_image, self._matrix, world.shape, -1.0).astype(np.int32)
            src_col = _warp(col_image, self._matrix, world.shape, -1.0).astype(np.int32)
            self._source = np.where(src_row >= 0, src_row * cols + src_col, -1)
        wr0, wc0, wr1, wc1 = world_box = self._world_box(box)
        if wr0 >= wr1 or wc0 >= wc1:  # the changed cells all land off the world grid
            return None
        source = self._source[wr0:wr1, wc0:wc1]
        values = local.evidence.ravel()[source]  # -1 reads the last cell: masked next
        self.warped[wr0:wr1, wc0:wc1] = np.where(source >= 0, values, 0)
        return world_box

    def _world_box(self, box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        """The world pixels that may read a local cell of ``box`` (r0, c0, r1, c1): a world
        pixel reads the local pixel nearest to where the transform takes it (to within OpenCV's
        1/1024 px fixed point), so one that reads a cell of the box lands within half a pixel
        of it; the box's corners one pixel wider, taken back to the world, bound them."""
        r0, c0, r1, c1 = box
        corners = np.array(
            [[c0 - 1, r0 - 1, 1], [c1, r0 - 1, 1], [c0 - 1, r1, 1], [c1, r1, 1]], dtype=np.float64
        )
        world_px = (self._world_px_from_local_px @ corners.T)[:2]
        (x0, y0), (x1, y1) = np.floor(world_px.min(axis=1)), np.ceil(world_px.max(axis=1))
        rows, cols = self._world.shape
        # Clipped to the grid; a box wholly off it comes out empty (r0 >= r1 or c0 >= c1).
        return (
            int(min(max(y0 - 1, 0), rows)),
            int(min(max(x0 - 1, 0), cols)),
            int(max(min(y1 + 2, rows), 0)),
            int(max(min(x1 + 2, cols), 0)),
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
            pose.copy() if i == 0 or not estimated else None for i, pose in enumerate(start_poses)
        ]
        self._next_estimate_s = 0.0
        self._warps: dict[int, _MapWarp] = {}  # robot -> its map's warp
        self._merged: np.ndarray | None = None  # the sum of the warps of ``_placed``
        self._placed: list[int] = []

    def merged_logodds(self, maps: list[LogOddsMap], time_s: float) -> np.ndarray:
        """The merged evidence at ``time_s``, after re-estimating the frames when that is due."""
        if self.config.map_merge == "estimated" and time_s >= self._next_estimate_s:
            self._next_estimate_s = time_s + self.config.merge_period_s
            self._estimate_frames(maps)
        return self.merged_logodds_in_current_frames(maps)

    def merged_logodds_in_current_frames(self, maps: list[LogOddsMap]) -> np.ndarray:
        """The merged evidence with the frames as they stand (``merge_logodds`` of the maps in
        those frames, bit for bit, as a new array; changes nothing but a cache). Each map's warp
        is updated on the cells that changed since its last update (``_MapWarp``), and warped
        whole again only when its frame changed; the sum is updated where the warps changed."""
        placed, changed = [], []
        for i, pose in enumerate(self.merge_from_local):
            if pose is None:
                continue
            warp = self._warps.get(i)
            if warp is None or warp.map is not maps[i]:
                warp = self._warps[i] = _MapWarp(maps[i], self.world)
            placed.append(warp)
            changed.append(warp.update(maps[i], pose))
        if self._merged is None or [id(w) for w in placed] != self._placed:
            self._placed = [id(w) for w in placed]
            changed = [(0, 0, *self.world.shape)]
            self._merged = np.zeros(self.world.shape, dtype=np.float32)
        for box in changed:
            if box is None:
                continue
            r0, c0, r1, c1 = box
            # The sum in robot order, from zero, as merge_logodds adds.
            total = np.zeros((r1 - r0, c1 - c0), dtype=np.float32)
            for warp in placed:
                total += warp.warped[r0:r1, c0:c1]
            self._merged[r0:r1, c0:c1] = total
        return self._merged.copy()

    def _estimate_frames(self, maps: list[LogOddsMap]) -> None:
        """Place every other robot's map on robot_0's by feature matching; a map whose match
        is not confident enough keeps its last frame (or stays out of the merge)."""

        def seen(lmap: LogOddsMap) -> OccupancyGrid:
            return lmap.crop_grid(lmap.crop_box(SEEN_MARGIN_CELLS))

        reference = seen(maps[0])
        for i in range(1, len(maps)):
            found = estimate_relative_pose(
                reference, seen(maps[i]), confidence_threshold=self.config.merge_confidence
            )
            if found is not None:
                anchor = self.merge_from_local[0]
                assert anchor is not None  # robot_0's frame is known from the start
                self.merge_from_local[i] = compose(anchor, found.pose)
