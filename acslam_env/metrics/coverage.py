"""Coverage measures of an exploration run: pure functions on arrays.

- coverage = |F ∩ R| / |R|, F the FREE cells of the merged map, R the footprint-reachable free
  area of the ground truth (``world.reachable_free_mask``): the share of what the team could
  explore that its merged map knows to be free.
- explored area [m²] = |F| · res², res the cell side [m]: the team's own measure, no ground truth.
- T_c [s], time to coverage c: the first time the sampled coverage series reaches c, linearly
  interpolated between the two samples around the crossing (NaN when it never does).
- overlap [m²] = |{cells known (free or occupied) in at least two robots' maps}| · res², the
  maps placed in the world frame; overlap share = that count / |{cells known to any robot}|.
- paper coverage = (|F| + |O|) · res² / A, O the OCCUPIED cells of the merged map and A a fixed
  area of the world [m²]: the measure of the paper's plot script (Ahmed et al., MFI 2024;
  ``acslam_env.world.PAPER_AREAS_M2`` holds A of the two maps it ran on). It needs no ground
  truth, and it is not a share: walls count, the merged map may know cells (behind windows,
  outside the building, walls drawn thick by drift) that A leaves out, so it can exceed 1.
"""

from __future__ import annotations

import numpy as np

from acslam_env.world.grid import FREE, OCCUPIED


def coverage(merged_cells: np.ndarray, reachable: np.ndarray) -> float:
    """Share of the reachable free cells that the merged map marks FREE, in [0, 1]."""
    total = np.count_nonzero(reachable)
    if total == 0:
        return 0.0
    return np.count_nonzero((merged_cells == FREE) & reachable) / total


def coverage_paper(merged_cells: np.ndarray, resolution_m: float, area_m2: float | None) -> float:
    """The paper script's coverage: known (free + occupied) area of the merged map / ``area_m2``.

    Not clipped: it can exceed 1 (see the module).

    Args:
        merged_cells: int8 (H, W) merged map.
        resolution_m: cell side [m].
        area_m2: the world's fixed area [m²] (``acslam_env.world.paper_area_m2(map)``); None
            for a map without one, where the measure is undefined: the result is NaN.

    Raises:
        ValueError: ``area_m2`` is not a positive finite number.
    """
    if area_m2 is None:
        return float("nan")
    if not (
        isinstance(area_m2, (int, float, np.floating, np.integer))
        and np.isfinite(area_m2)
        and area_m2 > 0
    ):
        raise ValueError(f"area_m2 must be a positive area [m²], got {area_m2!r}")
    known = np.count_nonzero((merged_cells == FREE) | (merged_cells == OCCUPIED))
    return float(known) * resolution_m**2 / float(area_m2)


def explored_area_m2(merged_cells: np.ndarray, resolution_m: float) -> float:
    """Free area of a map [m²]."""
    return float(np.count_nonzero(merged_cells == FREE)) * resolution_m**2


def time_to_coverage_s(time_s: np.ndarray, coverage_series: np.ndarray, level: float) -> float:
    """First time [s] the coverage series reaches ``level`` (a share in [0, 1]).

    Linear interpolation between the last sample below ``level`` and the first at or above it;
    the first sample's time when it already reaches ``level``; NaN when no sample does.

    Args:
        time_s: (T,) increasing sample times [s].
        coverage_series: (T,) coverage at those times, in [0, 1].
        level: the coverage to reach, e.g. 0.9 for T90.
    """
    t = np.asarray(time_s, dtype=np.float64)
    c = np.asarray(coverage_series, dtype=np.float64)
    if t.shape != c.shape or t.ndim != 1:
        raise ValueError(
            f"time_s and coverage_series must be 1-D of one length, got {t.shape} and {c.shape}"
        )
    reached = np.flatnonzero(c >= level)
    if reached.size == 0:
        return float("nan")
    k = int(reached[0])
    if k == 0:
        return float(t[0])
    # c[k-1] < level <= c[k], so c[k] > c[k-1] and the division is safe.
    return float(t[k - 1] + (level - c[k - 1]) * (t[k] - t[k - 1]) / (c[k] - c[k - 1]))


def overlap_area_m2(known_masks: np.ndarray, resolution_m: float) -> float:
    """Area [m²] known (free or occupied) to more than one robot.

    Args:
        known_masks: bool (R, H, W): robot r's map knows cell (row, col), in the world frame.
        resolution_m: cell side [m].
    """
    counts = np.asarray(known_masks, dtype=bool).sum(axis=0)
    return float(np.count_nonzero(counts >= 2)) * resolution_m**2


def overlap_share(known_masks: np.ndarray) -> float:
    """Share of the cells known to any robot that more than one robot knows, in [0, 1]."""
    counts = np.asarray(known_masks, dtype=bool).sum(axis=0)
    known = np.count_nonzero(counts >= 1)
    return np.count_nonzero(counts >= 2) / known if known else 0.0
