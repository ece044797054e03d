"""The figures the paper publishes, to set beside a sweep's (``evaluate.paper_comparison``), and
the measures of its frontier management (Fig. 5, Tables I and II) as the report computes them.

M. F. Ahmed et al., "Efficient Frontier Management for Collaborative Active SLAM", MFI 2024,
section IV, in ``shared/reference/ahmed2024-efficient-frontier-management.tex``. The paper's
experiments ran on the real Willow Garage and AWS hospital maps, so the figures are keyed by the
labels of those map files (``willow_garage``, ``aws_hospital``); the built-in ``office`` and
``hospital`` presets are other buildings and get no comparison.

- ``per_unk_usage`` / ``rad_usage``: Tables I and II, 3 robots, async, the paper's method:
  shares of the requests at PER_UNK 60 / 50 / <= 40 % and at RAD 1.00 / 1.25 / >= 1.50 m (the
  RAD shares sum to 98.5 % and 89.8 % in the paper).
- ``quality``: Table III, 3 robots (the paper's method async; the coordination of the baselines
  is not stated): SSIM, "RMSE" (printed / 10) and AE of the paper's script, which
  ``metrics.map_quality.paper_compat_scores`` repeats. The paper's AE is on a scale the
  published script does not print (tens, where the script's sum is millions), so it is left
  out.
- ``points_cut``: the reductions of frontier points the text gives for the four settings of
  each map ("80 %, 78 %, 80 %, and 65 % for all the cases respectively in W.G. And that of
  85 %, 84 %, 72 % and 83 % for HOS"), without saying which setting is which: compared as a
  range.
- ``coverage_gain_pp``: "Our approach covers an average of 10 % and 7.5 % more area in W.G and
  HOS compared to MAGS and Frontier" (Fig. 3), in percentage points of the map.
- ``gain_3r_pp``: Fig. 4, W.G with 3 robots: "Our approach manages to explore 6.7 % and 13 %
  percentage more area than Frontier and MAGS" (the coordination is not stated; compared with
  async, the paper's method).
- ``PAPER_REDUCTION``: the range of those reductions; ``PAPER_BASELINES``: the paper's two
  baselines, each as its public code ran it first, then this package's own version.

The management measures, from the per-request records of the ``acslam`` coordinator
(``points_before``, ``points_after``, ``per_unk``, ``rad_m``):

- reduction = 1 - Σ_d after_d / Σ_d before_d over the requests d: the share of the merged
  frontier points that management removed (the paper reports 65-85 %).
- PER_UNK usage: share of the requests that ended at PER_UNK = p0, p0 - Δ, ..., and at
  ≤ p0 - (L-1)Δ (Table I: 60 %, 50 %, ≤ 40 %).
- RAD usage: share of the requests that ended at RAD = r0, r0 + δ, ..., and at ≥ r0 + (L-1)δ
  (Table II: 1.00, 1.25, ≥ 1.50 m).

Their levels start at the paper's PER_UNK / RAD and step as its rounds do
(``policies.management.PAPER_MANAGEMENT``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from policies.management import PAPER_MANAGEMENT

PAPER_REDUCTION = (0.65, 0.85)  # the paper's reported cut of frontier points
# The paper's two baselines, each as its public code ran it first, then this package's own
# version (mags on each robot's own frontiers; frontier: Yamauchi's nearest frontier).
PAPER_BASELINES = {
    "mags": ("mags:candidates=merged", "mags"),
    "frontier": ("explore_lite", "frontier"),
}
PAPER_ORDER = ("acslam", *PAPER_BASELINES["mags"], *PAPER_BASELINES["frontier"])
_TOL = 1e-6  # management levels are sums of the step sizes: compare with a tolerance

PAPER_NUMBERS: dict[str, dict] = {
    "willow_garage": {
        "name": "W.G",
        "per_unk_usage": (34.5, 1.4, 64.0),
        "rad_usage": (87.0, 1.8, 9.7),
        "quality": {"acslam": (0.74, 5.43), "mags": (0.86, 6.34), "frontier": (0.20, 10.04)},
        "points_cut": (80.0, 78.0, 80.0, 65.0),
        "coverage_gain_pp": 10.0,
        "gain_3r_pp": {"frontier": 6.7, "mags": 13.0},
    },
    "aws_hospital": {
        "name": "HOS",
        "per_unk_usage": (67.3, 4.3, 28.2),
        "rad_usage": (76.2, 5.1, 8.5),
        "quality": {"acslam": (0.74, 4.89), "mags": (0.72, 6.39), "frontier": (0.35, 12.67)},
        "points_cut": (85.0, 84.0, 72.0, 83.0),
        "coverage_gain_pp": 7.5,
    },
}


def points_reduction(points_before: Sequence[float], points_after: Sequence[float]) -> float:
    """1 - Σ after / Σ before, in [0, 1]; NaN when no point came in."""
    before = float(np.sum(points_before))
    return 1.0 - float(np.sum(points_after)) / before if before > 0 else float("nan")


def _usage(
    values: Sequence[float], levels: np.ndarray, labels: list[str], sign: float
) -> dict[str, float]:
    """Shares of ``values`` at each of ``levels``, the last level open-ended (≥ along ``sign``)."""
    v = sign * np.asarray(values, dtype=np.float64)
    lv = sign * levels
    if v.size == 0:
        return dict.fromkeys(labels, float("nan"))
    shares = [np.count_nonzero(np.abs(v - level) < _TOL) / v.size for level in lv[:-1]]
    shares.append(np.count_nonzero(v > lv[-1] - _TOL) / v.size)
    return dict(zip(labels, (float(s) for s in shares), strict=True))


def per_unk_usage(
    per_unk: Sequence[float],
    start: float = PAPER_MANAGEMENT.per_unk,
    step: float = PAPER_MANAGEMENT.per_unk_step,
    levels: int = 3,
) -> dict[str, float]:
    """Share of requests per final PER_UNK [%]: keys "60", "50", "<=40" for the defaults."""
    values = start - step * np.arange(levels)
    labels = [f"{v:g}" for v in values[:-1]] + [f"<={values[-1]:g}"]
    return _usage(per_unk, values, labels, sign=-1.0)


def rad_usage(
    rad_m: Sequence[float],
    start_m: float = PAPER_MANAGEMENT.rad_m,
    step_m: float = PAPER_MANAGEMENT.rad_step_m,
    levels: int = 3,
) -> dict[str, float]:
    """Share of requests per final RAD [m]: keys "1.00", "1.25", ">=1.50" for the defaults."""
    values = start_m + step_m * np.arange(levels)
    labels = [f"{v:.2f}" for v in values[:-1]] + [f">={values[-1]:.2f}"]
    return _usage(rad_m, values, labels, sign=1.0)
