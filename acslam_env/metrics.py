"""Measures of an exploration run: pure functions on arrays, with their formulas.

- coverage = |{merged-map FREE cells} ∩ R| / |R|, R the footprint-reachable free area of the
  ground truth (``world.reachable_free_mask``): the share of what the team could explore that
  its merged map knows to be free.
- explored area [m²] = (number of FREE cells of the merged map) · resolution²: the team's own
  measure, needing no ground truth.
- ATE (absolute trajectory error, Sturm et al., IROS 2012, without re-alignment since every
  robot's frame is known): sqrt(mean_k |p̂_k - p_k|²) over keyframes k, estimated position p̂ in
  the world frame against the true p.
"""

from __future__ import annotations

import numpy as np

from acslam_env.world.grid import FREE


def coverage(merged_cells: np.ndarray, reachable: np.ndarray) -> float:
    """Share of the reachable free cells that the merged map marks FREE, in [0, 1]."""
    total = np.count_nonzero(reachable)
    if total == 0:
        return 0.0
    return np.count_nonzero((merged_cells == FREE) & reachable) / total


def explored_area_m2(merged_cells: np.ndarray, resolution_m: float) -> float:
    """Free area of a map [m²]."""
    return float(np.count_nonzero(merged_cells == FREE)) * resolution_m**2


def absolute_trajectory_error_m(position_errors_m: np.ndarray) -> float:
    """RMS of per-keyframe position errors [m]; 0 for an empty trajectory."""
    errors = np.asarray(position_errors_m, dtype=np.float64)
    return float(np.sqrt(np.mean(errors**2))) if errors.size else 0.0
