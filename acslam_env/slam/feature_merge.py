"""Map merging without known initial poses: the relative pose of two robots' maps from image
features, as multirobot_map_merge does.

J. Hörner, "Map-merging for multi-robot system", Bachelor's thesis, Charles University in Prague,
2016; the ROS package m-explore/multirobot_map_merge (``combine_grids/merging_pipeline.cpp``,
``estimation_internal.h``), which runs OpenCV's stitching pipeline on the occupancy grids:

1. Each grid as an 8-bit image: its int8 data read as uint8, so FREE 0, OCCUPIED 100,
   UNKNOWN 255 (map_merge wraps ``grid.data`` in a ``CV_8UC1`` Mat without conversion).
2. Features (``cv::ORB::create()`` by default; AKAZE, or SURF when built with xfeatures2d) found
   on each image (``cv::detail::computeImageFeatures``).
3. Pairwise matching, ``cv::detail::AffineBestOf2NearestMatcher``: the two nearest descriptors in
   both directions, a match kept when the nearest is closer than ``1 - match_conf`` (0.7) times
   the second; at least 6 matches (``num_matches_thresh1``) before a transform is tried; then
   ``cv::estimateAffinePartial2D`` (RANSAC, 3 px reprojection threshold) for a rotation +
   translation + uniform scale, and the pair's confidence from M. Brown and D. Lowe, "Automatic
   Panoramic Image Stitching using Invariant Features", IJCV 2007:
   ``num_inliers / (8 + 0.3 * num_matches)``.
4. ``cv::detail::leaveBiggestComponent`` drops the pairs whose confidence is below
   ``estimation_confidence`` (1.0 by default): a map that does not overlap enough yet is left out
   of the merge.

Here two grids are matched (the pairwise step; map_merge's bundle adjustment only matters for
three or more maps). Additions, because a robot's map frame is metric and rigid: the
similarity's scale, in metres, must be ~1 (a map pair at the wrong scale is a false match); the
returned SE(2) pose is a least-squares rigid fit (2-D Kabsch) on the RANSAC inliers rather than
the similarity with its scale dropped, which would move the translation by the scale error times
the distance to the image origin; and ORB keypoints found on coarser pyramid levels get back the
half-pixel offset OpenCV's ORB leaves in them (see ``_keypoint_uv``). Matching is exact
(brute force) where OpenCV's stitching uses FLANN's LSH index for binary descriptors: the same
matches or better, deterministic, and fast enough for a few thousand keypoints.

Frames. The image is the grid array itself (row 0 = lowest y), not flipped as an image file
would be: pixel (u, v) = (col, row) with pixel centres at integers maps to world
``x = origin_x + (u + 0.5) * res``, ``y = origin_y + (v + 0.5) * res``, a scale and a shift with
no mirror, so a rotation found in pixel coordinates is the same rotation in metres (flipping one
image would flip the angle's sign).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from acslam_env.errors import ConfigError
from acslam_env.world.grid import OccupancyGrid

__all__ = ["DETECTORS", "MergeEstimate", "estimate_relative_pose"]

# OpenCV's stitching defaults for AffineBestOf2NearestMatcher.
_MATCH_CONF = 0.3  # ratio test: nearest < (1 - match_conf) x second nearest
_MIN_MATCHES = 6  # num_matches_thresh1: fewer matches -> no transform is tried
# cv::estimateAffinePartial2D defaults, as map_merge calls it.
_RANSAC_THRESHOLD_PX = 3.0  # reprojection error [px] for an inlier
_RANSAC_MAX_ITERS = 2000
_RANSAC_CONFIDENCE = 0.99
_RANSAC_REFINE_ITERS = 10
# Brown & Lowe's inlier-ratio model behind the pair confidence.
_CONF_ALPHA = 8.0
_CONF_BETA = 0.3


def _orb(max_features: int) -> cv2.Feature2D:
    return cv2.ORB.create(nfeatures=max_features)


def _akaze(max_features: int) -> cv2.Feature2D:
    # AKAZE has no feature cap; map_merge uses cv::AKAZE::create() as is.
    del max_features
    return cv2.AKAZE_create()  # type: ignore[attr-defined]  # absent from OpenCV 5's stubs


def _sift(max_features: int) -> cv2.Feature2D:
    return cv2.SIFT.create(nfeatures=max_features)


# name -> (factory, descriptor norm). AKAZE is in OpenCV 4's main modules but not in every
# OpenCV 5 build (the opencv-python-headless 5.1 wheel has no cv2.AKAZE_create), so it is listed
# only where the build has it; SIFT (in the main modules since OpenCV 4.4) is offered as the
# float-descriptor alternative, the role SURF has in map_merge.
_DETECTOR_TABLE = {
    "orb": (_orb, cv2.NORM_HAMMING),
    "akaze": (_akaze, cv2.NORM_HAMMING),
    "sift": (_sift, cv2.NORM_L2),
}
_AVAILABLE = {
    "orb": hasattr(cv2, "ORB"),
    "akaze": hasattr(cv2, "AKAZE_create"),
    "sift": hasattr(cv2, "SIFT"),
}
DETECTORS: tuple[str, ...] = tuple(name for name in _DETECTOR_TABLE if _AVAILABLE[name])
"""The feature detectors this OpenCV build offers, in order of preference."""


@dataclass(frozen=True)
class MergeEstimate:
    """The estimated relative pose of two maps and how well it is supported.

    Attributes:
        pose: float64 (3,) (x [m], y [m], yaw [rad]) of the *other* grid's frame in the
            *reference* grid's frame: a point p_other [m] of the other map lies at
            ``p_ref = R(yaw) p_other + (x, y)`` in the reference map
            (``acslam_env.geometry.transform_points(pose, p_other)``). yaw in [-pi, pi).
        confidence: Brown & Lowe's pair confidence, ``inliers / (8 + 0.3 * matches)``.
        inliers: RANSAC inliers among the matches.
        matches: feature matches that passed the ratio test (both directions).
        scale: the RANSAC similarity's scale in metres (1 for a correct match); the pose itself
            is rigid.
    """

    pose: np.ndarray
    confidence: float
    inliers: int
    matches: int
    scale: float


def _image(grid: OccupancyGrid) -> np.ndarray:
    # map_merge's view of the data: int8 reinterpreted as uint8 (UNKNOWN -1 -> 255).
    return np.ascontiguousarray(grid.cells).view(np.uint8)


def _pixel_to_metres(grid: OccupancyGrid, uv: np.ndarray) -> np.ndarray:
    """Keypoint coordinates (N, 2) as (col, row), centres at integers -> frame (x, y) [m]."""
    return np.asarray(grid.origin_xy_m, np.float64) + (uv + 0.5) * grid.resolution_m


def _keypoint_uv(keypoints: Sequence[cv2.KeyPoint], finder: cv2.Feature2D) -> np.ndarray:
    """Keypoint positions (N, 2) as (col, row) [px] of the full-resolution image.

    ORB finds a keypoint on pyramid level ``octave`` (scaled down by s = scaleFactor^octave) and
    reports it at ``pt * s``, but ``cv::resize`` puts that level's pixel x at ``(x + 0.5) s - 0.5``
    of the full image: half a level pixel of bias towards the image origin, which does not
    cancel between two maps rotated against each other (on the test maps it is most of the
    translation error). It is added back here.
    """
    uv = np.array([kp.pt for kp in keypoints], np.float64).reshape(-1, 2)
    if isinstance(finder, cv2.ORB):
        octave = np.array([kp.octave for kp in keypoints], np.float64)
        uv += (0.5 * (finder.getScaleFactor() ** octave - 1.0))[:, None]
    return uv


def _ratio_matches(desc_a: np.ndarray, desc_b: np.ndarray, norm: int) -> list[tuple[int, int]]:
    """OpenCV's CpuMatcher (stitching): ratio-tested 2-NN matches a->b, plus b->a not yet in.

    Returns (index in a, index in b) pairs, a->b ones first, as OpenCV orders them.
    """
    matcher = cv2.BFMatcher(norm)  # exact search: deterministic, and cheap at these sizes
    ratio = 1.0 - _MATCH_CONF
    pairs: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for knn in matcher.knnMatch(desc_a, desc_b, k=2):
        if len(knn) == 2 and knn[0].distance < ratio * knn[1].distance:
            pair = (knn[0].queryIdx, knn[0].trainIdx)
            pairs.append(pair)
            seen.add(pair)
    for knn in matcher.knnMatch(desc_b, desc_a, k=2):
        if len(knn) == 2 and knn[0].distance < ratio * knn[1].distance:
            pair = (knn[0].trainIdx, knn[0].queryIdx)
            if pair not in seen:
                pairs.append(pair)
    return pairs


def _rigid_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares SE(2) (2-D Kabsch, no scale) with dst ≈ R(yaw) src + t; returns (x, y, yaw)."""
    src_mean = src.mean(axis=0)
    dst_mean = dst.mean(axis=0)
    a = src - src_mean
    b = dst - dst_mean
    yaw = np.arctan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b))
    c, s = np.cos(yaw), np.sin(yaw)
    t = dst_mean - np.array([c * src_mean[0] - s * src_mean[1], s * src_mean[0] + c * src_mean[1]])
    return np.array([t[0], t[1], (yaw + np.pi) % (2.0 * np.pi) - np.pi])


def estimate_relative_pose(
    reference: OccupancyGrid,
    other: OccupancyGrid,
    detector: str = "orb",
    confidence_threshold: float = 1.0,
    rng_seed: int = 0,
    *,
    max_features: int = 2000,
    max_scale_error: float = 0.05,
) -> MergeEstimate | None:
    """The pose of ``other``'s map frame in ``reference``'s, from matched image features.

    Args:
        reference: the map whose frame the pose is expressed in.
        other: the map to place; its resolution may differ from the reference's.
        detector: one of :data:`DETECTORS` (``"orb"``, map_merge's default, always; ``"akaze"``
            where this OpenCV build has it; ``"sift"``).
        confidence_threshold: pairs with a confidence below this are rejected (map_merge's
            ``estimation_confidence``, 1.0 by default); >= 0.
        rng_seed: seed of OpenCV's generator, set before RANSAC so the result is reproducible
            whichever generator the OpenCV build draws from. (With OpenCV 5.1 the result does
            not depend on it: its RANSAC draws from a generator of its own with a fixed seed.)
            This resets OpenCV's thread-local generator (``cv::theRNG``).
        max_features: most keypoints per image (ORB's and SIFT's ``nfeatures``; OpenCV's
            default of 500 is thin for a building-sized map); >= 1.
        max_scale_error: the similarity's scale, in metres, must be within ``1 ± max_scale_error``;
            in (0, 1).

    Returns:
        The estimate, or None when either map yields too few features, fewer than 6 matches
        survive the ratio test, RANSAC finds no transform, the scale is off, or the confidence is
        below ``confidence_threshold``.

    Raises:
        ConfigError: unknown or unavailable ``detector``, or a setting out of range.
    """
    if detector not in DETECTORS:
        raise ConfigError(
            f"unknown feature detector {detector!r}; valid detectors in this OpenCV "
            f"({cv2.__version__}) build: {', '.join(DETECTORS)}"
        )
    if not confidence_threshold >= 0.0:
        raise ConfigError(f"confidence_threshold must be >= 0, got {confidence_threshold}")
    if not max_features >= 1:
        raise ConfigError(f"max_features must be >= 1, got {max_features}")
    if not 0.0 < max_scale_error < 1.0:
        raise ConfigError(f"max_scale_error must be in (0, 1), got {max_scale_error}")

    factory, norm = _DETECTOR_TABLE[detector]
    finder = factory(max_features)
    kp_ref, desc_ref = finder.detectAndCompute(_image(reference), None)
    kp_oth, desc_oth = finder.detectAndCompute(_image(other), None)
    # knnMatch with k=2 needs two candidates on each side.
    if desc_ref is None or desc_oth is None or len(kp_ref) < 2 or len(kp_oth) < 2:
        return None

    # other -> reference, as map_merge's (src, dst) = (image i, image j) with H mapping src to dst.
    pairs = _ratio_matches(desc_oth, desc_ref, norm)
    if len(pairs) < _MIN_MATCHES:
        return None
    idx = np.asarray(pairs, np.int64)
    uv_oth = _keypoint_uv(kp_oth, finder)[idx[:, 0]]
    uv_ref = _keypoint_uv(kp_ref, finder)[idx[:, 1]]

    cv2.setRNGSeed(int(rng_seed))
    M, inlier_mask = cv2.estimateAffinePartial2D(
        uv_oth.astype(np.float32),
        uv_ref.astype(np.float32),
        method=cv2.RANSAC,
        ransacReprojThreshold=_RANSAC_THRESHOLD_PX,
        maxIters=_RANSAC_MAX_ITERS,
        confidence=_RANSAC_CONFIDENCE,
        refineIters=_RANSAC_REFINE_ITERS,
    )
    if M is None or inlier_mask is None:
        return None
    inliers = inlier_mask.ravel().astype(bool)
    num_inliers = int(np.count_nonzero(inliers))
    confidence = num_inliers / (_CONF_ALPHA + _CONF_BETA * len(pairs))
    if confidence < confidence_threshold or num_inliers < 2:
        return None

    # M maps other pixels to reference pixels; in metres its linear part is scaled by the ratio
    # of the resolutions, and must then be a rotation.
    scale_px = float(np.sqrt(abs(np.linalg.det(M[:, :2]))))
    scale_m = scale_px * reference.resolution_m / other.resolution_m
    if abs(scale_m - 1.0) > max_scale_error:
        return None

    pose = _rigid_fit(
        _pixel_to_metres(other, uv_oth[inliers]), _pixel_to_metres(reference, uv_ref[inliers])
    )
    return MergeEstimate(
        pose=pose,
        confidence=float(confidence),
        inliers=num_inliers,
        matches=len(pairs),
        scale=scale_m,
    )
