"""Trajectory error of the robots' localization.

ATE (absolute trajectory error, Sturm et al., IROS 2012, without re-alignment since every
robot's frame is known): sqrt(mean_k |p̂_k - p_k|²) over keyframes k, estimated position p̂ in
the world frame against the true p.
"""

from __future__ import annotations

import numpy as np


def absolute_trajectory_error_m(position_errors_m: np.ndarray) -> float:
    """RMS of per-keyframe position errors [m]; 0 for an empty trajectory."""
    errors = np.asarray(position_errors_m, dtype=np.float64)
    return float(np.sqrt(np.mean(errors**2))) if errors.size else 0.0
