"""The statistics of a report, over the seeds of one setting and method.

Mean ± sample std (ddof = 1) and a 95 % percentile bootstrap interval of the mean
(``scipy.stats.bootstrap``, seeded, so a rebuilt report is the same), which lies within the
seeds' own range and so within the quantity's (a share in [0, 1], a length >= 0); with few seeds
it is too narrow, as every interval from few samples is. For a pair of methods a two-sided
Mann-Whitney U test (``scipy.stats.mannwhitneyu``). With n1 and n2 seeds no exact p can be below
2 / C(n1 + n2, n1) (0.1 for 3 vs 3), which the report says wherever that is at least 0.05.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

ALPHA = 0.05
CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0  # the bootstrap's generator: a rebuilt report gives the same intervals
# The range of each measure (the others are >= 0): bootstrap intervals stay inside it.
# coverage_paper has none above: it can exceed 1 (acslam_env.metrics.coverage_paper).
RANGES = {
    "coverage": (0.0, 1.0),
    "overlap_share": (0.0, 1.0),
    "ssim": (-1.0, 1.0),
    "acceptance_index": (0.0, 1.0),
    "ssim_paper_compat": (-1.0, 1.0),
    "ssim_paper_compat_cropped": (-1.0, 1.0),
    "points_reduction": (0.0, 1.0),
}


def value_range(name: str) -> tuple[float, float]:
    """(low, high) a measure can take: ``RANGES``, else [0, inf)."""
    return RANGES.get(name, (0.0, math.inf))


def summary(
    values: Sequence[float], bounds: tuple[float, float] = (-math.inf, math.inf), ci: bool = True
) -> dict[str, float]:
    """n, mean, std (ddof 1) and (``ci``) the 95 % percentile bootstrap interval of the mean,
    clipped to ``bounds`` (the quantity's range), else NaN; NaNs and None dropped."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    n = v.size
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "ci_low": math.nan, "ci_high": math.nan}
    mean = float(v.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": math.nan, "ci_low": math.nan, "ci_high": math.nan}
    low, high = bootstrap_ci(v) if ci else (math.nan, math.nan)
    return {
        "n": n,
        "mean": mean,
        "std": float(v.std(ddof=1)),
        "ci_low": min(max(low, bounds[0]), bounds[1]),
        "ci_high": min(max(high, bounds[0]), bounds[1]),
    }


def bootstrap_ci(values: np.ndarray) -> tuple[float, float]:
    """The 95 % percentile bootstrap interval of the mean of ``values`` (>= 2 of them),
    seeded. A percentile interval lies within [min, max] of the values."""
    if np.ptp(values) == 0:
        return float(values[0]), float(values[0])  # every resample has the same mean
    seeding = (
        "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"
    )  # scipy >= 1.15 names it rng
    result = stats.bootstrap(
        (values,),
        np.mean,
        n_resamples=BOOTSTRAP_RESAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        **{seeding: np.random.default_rng(BOOTSTRAP_SEED)},
    )
    interval = result.confidence_interval
    return float(interval.low), float(interval.high)


def mann_whitney(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """(U of a, two-sided p); NaNs when either side has no value."""
    if len(a) == 0 or len(b) == 0:
        return math.nan, math.nan
    result = stats.mannwhitneyu(a, b, alternative="two-sided")
    return float(result.statistic), float(result.pvalue)


def smallest_p(n1: int, n2: int) -> float:
    """The smallest two-sided p the exact Mann-Whitney test can give with n1 and n2 samples:
    the two most extreme orderings of C(n1 + n2, n1), so 2 / C(n1 + n2, n1) (3 vs 3: 0.1)."""
    if n1 < 1 or n2 < 1:
        return 1.0
    return min(1.0, 2.0 / math.comb(n1 + n2, n1))


def can_be_significant(n1: int, n2: int) -> bool:
    return smallest_p(n1, n2) < ALPHA


def finite(values: Sequence[float | None]) -> list[float]:
    return [v for v in values if v is not None and math.isfinite(v)]


def compare(
    a: Sequence[float | None], b: Sequence[float | None], higher_is_better: bool = True
) -> dict[str, Any]:
    """A against B: whether A is better on average, the test, and its verdict.

    ``verdict``: ``"significant"`` (A better, p < 0.05), ``"reversed"`` (B better, p < 0.05),
    ``"too few"`` (no p below 0.05 is possible with these n), or ``"n.s."``."""
    a, b = finite(a), finite(b)
    if not a or not b:
        return {
            "better": False,
            "p": math.nan,
            "n": (len(a), len(b)),
            "verdict": "n.s.",
            "diff": math.nan,
        }
    diff = float(np.mean(a) - np.mean(b))
    better = diff > 0 if higher_is_better else diff < 0
    worse = diff < 0 if higher_is_better else diff > 0
    _, p = mann_whitney(a, b)
    if p < ALPHA:
        verdict = "significant" if better else ("reversed" if worse else "n.s.")
    else:
        verdict = "n.s." if can_be_significant(len(a), len(b)) else "too few"
    return {"better": better, "p": p, "n": (len(a), len(b)), "verdict": verdict, "diff": diff}


VERDICT_TEXT = {
    "significant": "significant",
    "reversed": "**significantly reversed**",
    "n.s.": "not significant",
    "too few": "cannot be significant with these n",
}
