"""SE(2) poses (x [m], y [m], yaw [rad]) and the frame transforms built from them.

A pose ``a`` of frame B in frame A maps points of B into A: p_A = R(a.yaw) p_B + a.xy.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


def _poses(x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(..., 3) poses from their components (of one shape): ``np.stack(..., axis=-1)``
    without its per-call overhead, which dominated these small arrays (one pose per call in
    the ticks)."""
    out = np.empty((*np.shape(x), 3))
    out[..., 0] = x
    out[..., 1] = y
    out[..., 2] = yaw
    return out


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ⊕ b: pose b, given in a's frame, expressed in a's parent frame; broadcasts (..., 3)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return _poses(x, y, wrap_angle(a[..., 2] + b[..., 2]))


def inverse(a: np.ndarray) -> np.ndarray:
    """⊖a: the parent frame seen from a."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return _poses(x, y, wrap_angle(-a[..., 2]))


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """⊖a ⊕ b: pose b seen from pose a (both in one frame)."""
    return compose(inverse(a), b)


def transform_points(pose: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Points (N, 2) of the frame ``pose`` -> points in its parent frame."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack(
        [pose[0] + c * xy[:, 0] - s * xy[:, 1], pose[1] + s * xy[:, 0] + c * xy[:, 1]], axis=-1
    )
