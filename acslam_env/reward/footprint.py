"""The sensor footprint of a pose graph node, and the area two footprints share.

Reference: J. A. Placed, J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the
Underlying Graph Structure", IROS 2021; its public code (``weighted_pose_graph_class.py``,
``find_overlapping_neighbors``), which builds the footprint as a shapely polygon and tests its
overlap for the hallucinated loop closures (``acslam_env.reward.closures``). Here the overlap is
a compiled Sutherland-Hodgman clip of two convex polygons.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["FOOTPRINT_AREA_M2", "FOOTPRINT_RANGE_M", "footprint_overlap_area"]

FOOTPRINT_RANGE_M = 6.0  # the footprint's radius ("laser_range = 6") [m]
_FOOTPRINT_STEP_RAD = 0.785398  # its vertices' angle step, as the code writes π/4 [rad]


def _footprint_local() -> np.ndarray:
    """The public code's footprint polygon at the origin, heading 0: the node, then 6 m at
    0, 45, 90, 135 and 180 degrees (a half-octagon on the node's left), counter-clockwise."""
    c, s = math.cos(_FOOTPRINT_STEP_RAD), math.sin(_FOOTPRINT_STEP_RAD)
    r = FOOTPRINT_RANGE_M
    return np.array([[0.0, 0.0], [r, 0.0], [r * c, r * s], [0.0, r], [-r * s, r * c], [-r, 0.0]])


_FOOTPRINT = _footprint_local()
_FOOTPRINT.setflags(write=False)
FOOTPRINT_AREA_M2 = 0.5 * abs(
    float(
        np.sum(
            _FOOTPRINT[:, 0] * np.roll(_FOOTPRINT[:, 1], -1)
            - np.roll(_FOOTPRINT[:, 0], -1) * _FOOTPRINT[:, 1]
        )
    )
)


def footprint_overlap_area(
    x1: np.ndarray,
    y1: np.ndarray,
    theta1: np.ndarray,
    x2: np.ndarray,
    y2: np.ndarray,
    theta2: np.ndarray,
) -> np.ndarray:
    """(K,) area [m²] common to the footprints of pairs of poses, as
    ``find_overlapping_neighbors`` computes it with shapely: each footprint the polygon of
    ``_footprint_local`` rotated counter-clockwise by the pose's heading about it and moved
    to it; both are convex, so their intersection is one polygon clipped by the other
    (Sutherland-Hodgman), its area by the shoelace formula. The footprint's own area is
    4 · ½ · 6² · sin 45° = 50.9 m².
    """
    xa, ya, ta, xb, yb, tb = (
        np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1))
        for a in (x1, y1, theta1, x2, y2, theta2)
    )
    return _overlap_kernel(xa, ya, ta, xb, yb, tb, _FOOTPRINT)


@njit(cache=True)
def _overlap_kernel(x1, y1, t1, x2, y2, t2, local):  # pragma: no cover - compiled
    k_count = x1.shape[0]
    nv = local.shape[0]
    out = np.zeros(k_count)
    cap = 4 * nv + 4
    ax = np.empty(cap)
    ay = np.empty(cap)
    bx = np.empty(cap)
    by = np.empty(cap)
    cx = np.empty(nv)
    cy = np.empty(nv)
    for k in range(k_count):
        c1, s1 = np.cos(t1[k]), np.sin(t1[k])
        c2, s2 = np.cos(t2[k]), np.sin(t2[k])
        n = nv
        for i in range(nv):  # the subject: footprint 1
            ax[i] = x1[k] + c1 * local[i, 0] - s1 * local[i, 1]
            ay[i] = y1[k] + s1 * local[i, 0] + c1 * local[i, 1]
            cx[i] = x2[k] + c2 * local[i, 0] - s2 * local[i, 1]  # the clip: footprint 2
            cy[i] = y2[k] + s2 * local[i, 0] + c2 * local[i, 1]
        for e in range(nv):
            if n == 0:
                break
            ex0, ey0 = cx[e], cy[e]
            ex1, ey1 = cx[(e + 1) % nv], cy[(e + 1) % nv]
            dx, dy = ex1 - ex0, ey1 - ey0
            m = 0
            for i in range(n):
                px, py = ax[i], ay[i]
                qx, qy = ax[(i + 1) % n], ay[(i + 1) % n]
                sp = dx * (py - ey0) - dy * (px - ex0)  # >= 0: inside (left of the edge)
                sq = dx * (qy - ey0) - dy * (qx - ex0)
                if sp >= 0.0:
                    bx[m] = px
                    by[m] = py
                    m += 1
                    if sq < 0.0:
                        f = sp / (sp - sq)
                        bx[m] = px + f * (qx - px)
                        by[m] = py + f * (qy - py)
                        m += 1
                elif sq >= 0.0:
                    f = sp / (sp - sq)
                    bx[m] = px + f * (qx - px)
                    by[m] = py + f * (qy - py)
                    m += 1
            for i in range(m):
                ax[i] = bx[i]
                ay[i] = by[i]
            n = m
        area = 0.0
        for i in range(n):
            j = (i + 1) % n
            area += ax[i] * ay[j] - ax[j] * ay[i]
        out[k] = 0.5 * abs(area)
    return out
