"""Frontier-management measures (Ahmed et al., MFI 2024, Fig. 5 and Tables I and II), from the
per-request records of the ``acslam`` coordinator (``points_before``, ``points_after``,
``per_unk``, ``rad_m``).

- reduction = 1 - Σ_d after_d / Σ_d before_d over the requests d: the share of the merged
  frontier points that management removed (the paper reports 65-85 %).
- PER_UNK usage: share of the requests that ended at PER_UNK = p0, p0 - Δ, ..., and at
  ≤ p0 - (L-1)Δ (Table I: 60 %, 50 %, ≤ 40 %).
- RAD usage: share of the requests that ended at RAD = r0, r0 + δ, ..., and at ≥ r0 + (L-1)δ
  (Table II: 1.00, 1.25, ≥ 1.50 m).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_TOL = 1e-6  # values are sums of the step sizes: compare with a tolerance
# The default levels start at the paper's PER_UNK / RAD and step as its rounds do: those of
# policies.management.PAPER_MANAGEMENT, which acslam_env cannot import (policies builds on it);
# tests/test_policies.py checks that they agree.


def points_reduction(points_before: Sequence[float], points_after: Sequence[float]) -> float:
    """1 - Σ after / Σ before, in [0, 1]; NaN when no point came in."""
    before = float(np.sum(points_before))
    return 1.0 - float(np.sum(points_after)) / before if before > 0 else float("nan")


def _usage(values: Sequence[float], levels: np.ndarray, labels: list[str],
           sign: float) -> dict[str, float]:
    """Shares of ``values`` at each of ``levels``, the last level open-ended (≥ along ``sign``)."""
    v = sign * np.asarray(values, dtype=np.float64)
    lv = sign * levels
    if v.size == 0:
        return dict.fromkeys(labels, float("nan"))
    shares = [np.count_nonzero(np.abs(v - level) < _TOL) / v.size for level in lv[:-1]]
    shares.append(np.count_nonzero(v > lv[-1] - _TOL) / v.size)
    return dict(zip(labels, (float(s) for s in shares), strict=True))


def per_unk_usage(per_unk: Sequence[float], start: float = 60.0, step: float = 10.0,
                  levels: int = 3) -> dict[str, float]:
    """Share of requests per final PER_UNK [%]: keys "60", "50", "<=40" for the defaults."""
    values = start - step * np.arange(levels)
    labels = [f"{v:g}" for v in values[:-1]] + [f"<={values[-1]:g}"]
    return _usage(per_unk, values, labels, sign=-1.0)


def rad_usage(rad_m: Sequence[float], start_m: float = 1.0, step_m: float = 0.25,
              levels: int = 3) -> dict[str, float]:
    """Share of requests per final RAD [m]: keys "1.00", "1.25", ">=1.50" for the defaults."""
    values = start_m + step_m * np.arange(levels)
    labels = [f"{v:.2f}" for v in values[:-1]] + [f">={values[-1]:.2f}"]
    return _usage(rad_m, values, labels, sign=1.0)
