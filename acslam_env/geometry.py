"""SE(2) poses (x [m], y [m], yaw [rad]) and the frame transforms built from them.

A pose ``a`` of frame B in frame A maps points of B into A: p_A = R(a.yaw) p_B + a.xy.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np

_TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(angle_rad: float) -> float: ...
@overload
def wrap_angle(angle_rad: np.ndarray) -> np.ndarray: ...
def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi): a float (NumPy scalar) for a float, an array for an array."""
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


def _one_pose(a: object) -> bool:
    """Whether ``a`` is a single float64 pose, for which plain floats beat NumPy's per-call
    overhead (the ticks compose one pose per robot): the same IEEE operations in the same
    order, so the same bits as the array path (tests/test_geometry.py checks it)."""
    return isinstance(a, np.ndarray) and a.shape == (3,) and a.dtype == np.float64


def _wrap(angle_rad: float) -> float:
    """``wrap_angle`` of one float (Python's ``%`` on floats is NumPy's ``remainder``)."""
    return (angle_rad + math.pi) % _TWO_PI - math.pi


def _compose_floats(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> np.ndarray:
    c, s = math.cos(a2), math.sin(a2)
    return np.array((a0 + c * b0 - s * b1, a1 + s * b0 + c * b1, _wrap(a2 + b2)))


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ⊕ b: pose b, given in a's frame, expressed in a's parent frame; broadcasts (..., 3)."""
    if _one_pose(a) and _one_pose(b):
        return _compose_floats(*a.tolist(), *b.tolist())
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return _poses(x, y, wrap_angle(a[..., 2] + b[..., 2]))


def _inverse_floats(a0: float, a1: float, a2: float) -> tuple[float, float, float]:
    c, s = math.cos(a2), math.sin(a2)
    return -c * a0 - s * a1, s * a0 - c * a1, _wrap(-a2)


def inverse(a: np.ndarray) -> np.ndarray:
    """⊖a: the parent frame seen from a."""
    if _one_pose(a):
        return np.array(_inverse_floats(*a.tolist()))
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return _poses(x, y, wrap_angle(-a[..., 2]))


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """⊖a ⊕ b: pose b seen from pose a (both in one frame)."""
    if _one_pose(a) and _one_pose(b):
        return _compose_floats(*_inverse_floats(*a.tolist()), *b.tolist())
    return compose(inverse(a), b)


def transform_points(pose: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Points (N, 2) of the frame ``pose`` -> points in its parent frame."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack(
        [pose[0] + c * xy[:, 0] - s * xy[:, 1], pose[1] + s * xy[:, 0] + c * xy[:, 1]], axis=-1
    )
