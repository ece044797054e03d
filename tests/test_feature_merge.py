"""Map merging without known initial poses (acslam_env.slam.feature_merge).

Two robots' partial maps are cut from a real building map: two crops that overlap by 70 %, each
seen as a robot would (free space, the wall faces next to it, the rest UNKNOWN). The second is
then re-expressed in a frame of its own, rotated and shifted by a known SE(2) pose, by
nearest-neighbour warping into a new grid with its own origin (and resolution), and the
estimator must recover that pose.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from acslam_env.errors import ConfigError
from acslam_env.geometry import inverse, transform_points, wrap_angle
from acslam_env.slam.feature_merge import DETECTORS, MergeEstimate, estimate_relative_pose
from acslam_env.world import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    load_world,
    make_preset,
    shipped_maps,
)

TOL_XY_M = 0.1
TOL_YAW_RAD = np.deg2rad(1.0)
# Pose of the second map's frame in the first's: p_first = R(yaw) p_second + (x, y).
TRUE_POSE = np.array([2.3, -1.1, np.deg2rad(30.0)])


def _as_seen(cells: np.ndarray) -> np.ndarray:
    """Ground truth -> a robot's view of it: free cells, the walls touching them, else UNKNOWN."""
    free = (cells == FREE).astype(np.uint8)
    next_to_free = cv2.dilate(free, np.ones((3, 3), np.uint8)) > 0
    seen = np.full(cells.shape, UNKNOWN, np.int8)
    seen[cells == FREE] = FREE
    seen[(cells != FREE) & next_to_free] = OCCUPIED
    return seen


def _two_partial_maps(truth: OccupancyGrid, overlap: float = 0.7):
    """Two crops along the longer axis sharing ``overlap`` of their length, in the map's frame."""
    length = max(truth.shape)
    crop = round(length / (2.0 - overlap))
    start_b = length - crop
    res = truth.resolution_m
    ox, oy = truth.origin_xy_m
    if truth.shape[1] >= truth.shape[0]:
        a = OccupancyGrid(_as_seen(truth.cells[:, :crop]), res, (ox, oy))
        b = OccupancyGrid(_as_seen(truth.cells[:, start_b:]), res, (ox + start_b * res, oy))
    else:
        a = OccupancyGrid(np.ascontiguousarray(_as_seen(truth.cells[:crop])), res, (ox, oy))
        b = OccupancyGrid(
            np.ascontiguousarray(_as_seen(truth.cells[start_b:])), res, (ox, oy + start_b * res)
        )
    return a, b


def _pixel_to_metres(resolution_m: float, origin_xy_m) -> np.ndarray:
    """3x3: pixel (col, row), centres at integers -> frame metres."""
    return np.array(
        [
            [resolution_m, 0.0, origin_xy_m[0] + 0.5 * resolution_m],
            [0.0, resolution_m, origin_xy_m[1] + 0.5 * resolution_m],
            [0.0, 0.0, 1.0],
        ]
    )


def _in_new_frame(
    grid: OccupancyGrid, pose: np.ndarray, resolution_m: float | None = None
) -> OccupancyGrid:
    """``grid``'s content in a new frame N whose pose in ``grid``'s frame is ``pose``.

    The new grid has its own origin (chosen to hold the rotated content with a 1 m margin) and
    resolution; cells are read nearest-neighbour, UNKNOWN outside the source.
    """
    res_new = grid.resolution_m if resolution_m is None else resolution_m
    rows, cols = grid.shape
    corners = np.array([[0, 0], [cols, 0], [0, rows], [cols, rows]]) * grid.resolution_m
    corners_in_new = transform_points(inverse(pose), corners + grid.origin_xy_m)
    low = corners_in_new.min(axis=0) - 1.0
    high = corners_in_new.max(axis=0) + 1.0
    shape = np.ceil((high - low) / res_new).astype(int)  # (cols, rows)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    old_from_new = np.array([[c, -s, pose[0]], [s, c, pose[1]], [0.0, 0.0, 1.0]])
    # For each new pixel, the old pixel to read (OpenCV's inverse map).
    src_px_from_dst_px = (
        np.linalg.inv(_pixel_to_metres(grid.resolution_m, grid.origin_xy_m))
        @ old_from_new
        @ _pixel_to_metres(res_new, low)
    )
    warped = cv2.warpAffine(
        grid.cells.view(np.uint8),
        src_px_from_dst_px[:2],
        (int(shape[0]), int(shape[1])),
        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=255,  # UNKNOWN (-1) read as uint8
    )
    return OccupancyGrid(warped.view(np.int8).copy(), res_new, (float(low[0]), float(low[1])))


def _assert_pose_close(est: MergeEstimate | None, expected: np.ndarray) -> None:
    assert est is not None, "no estimate for overlapping maps"
    assert est.pose.shape == (3,)
    assert np.hypot(*(est.pose[:2] - expected[:2])) < TOL_XY_M, (est.pose, expected)
    assert abs(wrap_angle(est.pose[2] - expected[2])) < TOL_YAW_RAD, (est.pose, expected)
    assert est.confidence >= 1.0
    assert est.inliers <= est.matches
    assert abs(est.scale - 1.0) < 0.05


def _overlapping_pair(truth: OccupancyGrid, pose: np.ndarray = TRUE_POSE, **kwargs):
    a, b = _two_partial_maps(truth)
    return a, _in_new_frame(b, pose, **kwargs)


@pytest.fixture(scope="module")
def hospital() -> OccupancyGrid:
    return make_preset("hospital")


@pytest.mark.parametrize(
    "pose",
    [
        TRUE_POSE,
        np.array([-4.0, 6.5, np.deg2rad(-100.0)]),
        np.array([10.0, 3.0, np.deg2rad(179.0)]),
        np.zeros(3),
    ],
    ids=["30deg", "-100deg", "179deg", "identity"],
)
def test_recovers_known_transform_on_preset(hospital, pose):
    reference, other = _overlapping_pair(hospital, pose)
    _assert_pose_close(estimate_relative_pose(reference, other), pose)


@pytest.mark.parametrize("name", shipped_maps())
def test_recovers_known_transform_on_shipped_maps(name):
    reference, other = _overlapping_pair(load_world(name))
    _assert_pose_close(estimate_relative_pose(reference, other), TRUE_POSE)


def test_pose_direction_and_content(hospital):
    """The pose maps the other map onto the reference: free cells land on free cells, and
    swapping the two maps gives the inverse pose."""
    reference, other = _overlapping_pair(hospital)
    est = estimate_relative_pose(reference, other)
    _assert_pose_close(est, TRUE_POSE)

    free_xy = other.cell_to_world(np.argwhere(other.cells == FREE))
    rc = reference.world_to_cell(transform_points(est.pose, free_xy))
    inside = reference.contains(rc)
    landed = reference.cells[rc[inside, 0], rc[inside, 1]]
    known = landed != UNKNOWN
    assert known.sum() > 0.5 * len(free_xy)  # a 70 % overlap
    assert np.mean(landed[known] == FREE) > 0.95

    _assert_pose_close(estimate_relative_pose(other, reference), inverse(TRUE_POSE))


def test_different_resolution_and_origin(hospital):
    reference, other_b = _two_partial_maps(hospital)
    shift = np.array([-7.5, 3.25])  # the reference frame's origin is not the map's corner
    reference = OccupancyGrid(reference.cells, reference.resolution_m, tuple(shift))
    other_b = OccupancyGrid(
        other_b.cells, other_b.resolution_m, tuple(np.asarray(other_b.origin_xy_m) + shift)
    )
    other = _in_new_frame(other_b, TRUE_POSE, resolution_m=0.075)
    assert other.resolution_m != reference.resolution_m
    _assert_pose_close(estimate_relative_pose(reference, other), TRUE_POSE)


@pytest.mark.parametrize("detector", ["orb", "akaze", "sift"])
def test_detectors(hospital, detector):
    if detector not in DETECTORS:
        pytest.skip(f"{detector} is not in this OpenCV build ({cv2.__version__})")
    reference, other = _overlapping_pair(hospital)
    _assert_pose_close(estimate_relative_pose(reference, other, detector=detector), TRUE_POSE)


def test_deterministic(hospital):
    reference, other = _overlapping_pair(hospital)
    first = estimate_relative_pose(reference, other, rng_seed=3)
    second = estimate_relative_pose(reference, other, rng_seed=3)
    assert first is not None and second is not None
    np.testing.assert_array_equal(first.pose, second.pose)
    assert (first.inliers, first.matches) == (second.inliers, second.matches)


def test_unrelated_places_are_rejected(hospital):
    reference, _ = _two_partial_maps(hospital)
    # Another hospital of the same generator: the same kind of rooms and doors, another layout.
    _, elsewhere = _two_partial_maps(make_preset("hospital", seed=123))
    elsewhere = _in_new_frame(elsewhere, TRUE_POSE)
    assert estimate_relative_pose(reference, elsewhere) is None
    # What rejects it is the confidence (even with the scale check relaxed).
    loose = estimate_relative_pose(
        reference, elsewhere, confidence_threshold=0.0, max_scale_error=0.99
    )
    assert loose is None or loose.confidence < 1.0


def test_nearly_empty_map_is_rejected(hospital):
    reference, _ = _two_partial_maps(hospital)
    room = np.full((200, 300), UNKNOWN, np.int8)
    room[50:150, 80:220] = OCCUPIED
    room[52:148, 82:218] = FREE
    room = OccupancyGrid(room, 0.05)
    assert estimate_relative_pose(reference, room) is None
    blank = OccupancyGrid(np.full((300, 300), UNKNOWN, np.int8), 0.05)
    assert estimate_relative_pose(reference, blank) is None


def test_confidence_threshold_filters(hospital):
    reference, other = _overlapping_pair(hospital)
    est = estimate_relative_pose(reference, other, confidence_threshold=0.0)
    assert est is not None
    assert est.confidence == pytest.approx(est.inliers / (8 + 0.3 * est.matches))
    above = estimate_relative_pose(reference, other, confidence_threshold=est.confidence + 0.01)
    assert above is None


def test_bad_settings():
    grid = OccupancyGrid(np.zeros((10, 10), np.int8), 0.05)
    with pytest.raises(ConfigError, match="orb"):
        estimate_relative_pose(grid, grid, detector="surf")
    with pytest.raises(ValueError, match="confidence_threshold"):
        estimate_relative_pose(grid, grid, confidence_threshold=-1.0)
