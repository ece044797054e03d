"""The figures the paper publishes, to set beside a sweep's (``report.paper_comparison``).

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
"""

from __future__ import annotations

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
