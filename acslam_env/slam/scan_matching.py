"""Open Karto's sequential scan matcher as a measurement model: how much a scan match between
two consecutive keyframes knows about their relative pose, from the geometry of the scan.

The paper's ROS system runs Open Karto, which matches every new scan against the recent ones
(``reference/ahmed2024-real-system.md``, SLAM): a keyframe edge is then a scan-match measurement,
the true relative pose plus the matcher's error, and that error is small where the walls in view
fix the pose and as large as the odometry's where they do not (a corridor fixes nothing along its
axis). This module gives that error's covariance; ``GraphSLAM`` draws the measurement from it
(``keyframe_edges="scan_match"``).

Information of the scan's geometry: point-to-line ICP's Fisher information, as in A. Censi, "An
accurate closed-form estimate of ICP's covariance", ICRA 2007, and O. Bengtsson, A.-J. Baerveldt,
"Robot localization based on scan-matching - estimating the covariance matrix for the IDC
algorithm", Robotics and Autonomous Systems 44(1), 2003. Beam i hits a wall at p_i (the scan's
frame) whose unit normal there is n_i; its residual n_iᵀ (R(θ) p_i + t - m_i) against the
reference has variance σ_r² and, at the solution, the gradient g_i = (n_i, p_i × n_i) with
respect to (t_x, t_y, θ), where p × n = p_x n_y - p_y n_x is the lever arm of a rotation. So

    H = Σ_i g_i g_iᵀ / σ_r²,

singular along any motion that slides every wall along itself (all normals parallel: the corridor
axis). σ_r is the lidar's range noise (``lidar_noise_std_m``), at least ``MIN_RANGE_STD_M``.
Normals are fitted to the scan itself (``scan_normals``): the principal axis of the hit points
within ``NORMAL_RADIUS_M`` among the ``NORMAL_MAX_OFFSET`` beams on either side. The simulation
gives the scan's noise-free ranges for this (its true geometry), so a straight wall's normals
are exact and a corridor exactly degenerate; normals fitted to noisy ranges would scatter and
make up information along the corridor.

Fusion with odometry (``scan_match_covariance``): Karto's matcher searches around the odometry's
guess and penalises distance from it (``DistanceVariancePenalty``, ``AngleVariancePenalty`` in
Open Karto's ``Mapper.cpp``), so a match never knows less than the odometry did: the information
is Ω_odo + H. Its answer is a cell of the fine search's grid, whose steps are Open Karto's
defaults (``Mapper.cpp``, ``ScanMatcher::MatchScan``: the fine pass steps the correlation grid's
resolution, ``CorrelationSearchSpaceResolution`` = 0.01 m, and ``FineSearchAngleOffset`` = 0.2°
in angle), so the uniform rounding of a step adds step²/12 to each variance:

    Σ = (Ω_odo + H)⁻¹ + diag(0.01², 0.01², (0.2°)²) / 12.

Karto matches against a buffer of recent scans, not the last keyframe's alone; here each
keyframe edge's error is drawn independently, from the new scan's geometry alone (a buffer would
see more walls, and correlate consecutive errors).
"""

from __future__ import annotations

import numpy as np

# Normals: the hit points of beams at most NORMAL_MAX_OFFSET indices away and within
# NORMAL_RADIUS_M of a hit point make its neighbourhood (two points, a segment, are enough);
# one whose spread across its principal axis holds more than NORMAL_MAX_CURVATURE of the total
# (a corner, a gap between two walls) gives no normal. 0.25 m spans 5 cells of the 0.05 m grid,
# enough to read a staircase drawn in the grid as the straight wall it stands for.
NORMAL_RADIUS_M = 0.25
NORMAL_MAX_OFFSET = 10
NORMAL_MAX_CURVATURE = 0.05
# Below a 1 mm range noise the match is limited by the search grid (0.01 m), not by the lidar.
MIN_RANGE_STD_M = 1e-3
# Open Karto's fine search steps (Mapper.cpp defaults): CorrelationSearchSpaceResolution [m]
# and FineSearchAngleOffset (0.2°) [rad]; the rounding to them, step²/12 per variance.
KARTO_SEARCH_RESOLUTION_M = 0.01
KARTO_FINE_ANGLE_RESOLUTION_RAD = np.deg2rad(0.2)
SEARCH_QUANTISATION_COV = (
    np.diag(
        [
            KARTO_SEARCH_RESOLUTION_M**2,
            KARTO_SEARCH_RESOLUTION_M**2,
            KARTO_FINE_ANGLE_RESOLUTION_RAD**2,
        ]
    )
    / 12.0
)


def scan_points(angles_rad: np.ndarray, ranges_m: np.ndarray) -> np.ndarray:
    """(B, 2) beam end points [m] in the scan's frame."""
    angles = np.asarray(angles_rad, dtype=np.float64)
    ranges = np.asarray(ranges_m, dtype=np.float64)
    return np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], axis=-1)


def scan_normals(
    angles_rad: np.ndarray, ranges_m: np.ndarray, hits: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wall normals at the hit points of one scan, from the scan's own points.

    Args:
        angles_rad: (B,) beam angles [rad] in the scan's frame, in beam order.
        ranges_m: (B,) ranges [m].
        hits: (B,) bool, the beams that hit a wall.

    Returns:
        points (B, 2) [m], unit normals (B, 2) (sign arbitrary) and valid (B,) bool: the hits
        whose neighbourhood is a straight piece of wall.
    """
    points = scan_points(angles_rad, ranges_m)
    hits = np.asarray(hits, dtype=bool)
    beams = len(points)
    offsets = np.arange(-NORMAL_MAX_OFFSET, NORMAL_MAX_OFFSET + 1)
    index = np.arange(beams)[:, None] + offsets[None, :]
    inside = (index >= 0) & (index < beams)
    index = np.clip(index, 0, beams - 1)
    # (B, W) neighbours relative to the point itself.
    dx = points[index, 0] - points[:, 0, None]
    dy = points[index, 1] - points[:, 1, None]
    member = inside & hits[index] & hits[:, None] & (dx * dx + dy * dy <= NORMAL_RADIUS_M**2)
    count = member.sum(axis=1)
    weight = member / np.maximum(count, 1)[:, None]
    dx -= (weight * dx).sum(axis=1)[:, None]
    dy -= (weight * dy).sum(axis=1)[:, None]
    sxx = (weight * dx * dx).sum(axis=1)
    syy = (weight * dy * dy).sum(axis=1)
    sxy = (weight * dx * dy).sum(axis=1)
    # The principal axis of the 2x2 scatter is at ½ atan2(2 sxy, sxx - syy); the normal is
    # perpendicular to it, and the smaller eigenvalue is the spread across the wall.
    axis = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    normals = np.stack([-np.sin(axis), np.cos(axis)], axis=-1)
    total = sxx + syy
    across = 0.5 * total - np.sqrt((0.5 * (sxx - syy)) ** 2 + sxy**2)
    valid = hits & (count >= 2) & (total > 1e-12) & (across <= NORMAL_MAX_CURVATURE * total)
    return points, normals, valid


def scan_information(
    angles_rad: np.ndarray, ranges_m: np.ndarray, hits: np.ndarray, range_std_m: float
) -> np.ndarray:
    """3x3 Fisher information of a point-to-line match of one scan on (t_x, t_y, θ), in the
    scan's own frame [1/m², 1/(m rad), 1/rad²]: Σ g gᵀ / σ_r², g = (n, p × n) per beam with a
    valid normal (``scan_normals``), σ_r = max(``range_std_m``, ``MIN_RANGE_STD_M``)."""
    points, normals, valid = scan_normals(angles_rad, ranges_m, hits)
    p, n = points[valid], normals[valid]
    g = np.column_stack([n, p[:, 0] * n[:, 1] - p[:, 1] * n[:, 0]])
    return g.T @ g / max(float(range_std_m), MIN_RANGE_STD_M) ** 2


def scan_match_covariance(
    scan_info: np.ndarray, odometry_cov: np.ndarray, relative_yaw_rad: float = 0.0
) -> np.ndarray:
    """3x3 covariance of a sequential scan match's relative pose, in the reference keyframe's
    frame: (Ω_odo + T H Tᵀ)⁻¹ + ``SEARCH_QUANTISATION_COV``.

    Args:
        scan_info: H, ``scan_information`` of the new scan (its own frame).
        odometry_cov: the odometry's covariance of the same relative pose (reference frame,
            positive definite).
        relative_yaw_rad: the new scan's yaw in the reference frame: T = diag(R(yaw), 1) turns
            the information's translation part into that frame.
    """
    c, s = np.cos(relative_yaw_rad), np.sin(relative_yaw_rad)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    information = np.linalg.inv(odometry_cov) + turn @ scan_info @ turn.T
    cov = np.linalg.inv(information) + SEARCH_QUANTISATION_COV
    return 0.5 * (cov + cov.T)


def draw_scan_match(
    true_relative: np.ndarray, covariance: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """A scan match's measured relative pose: ``true_relative`` + N(0, ``covariance``), the yaw
    wrapped to [-π, π) (three standard normal draws from ``rng``)."""
    z = np.asarray(true_relative, dtype=np.float64) + (
        np.linalg.cholesky(covariance) @ rng.standard_normal(3)
    )
    z[2] = (z[2] + np.pi) % (2.0 * np.pi) - np.pi
    return z
