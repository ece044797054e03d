"""The report of a sweep, rebuilt from ``OUT/episodes.jsonl`` (and the PNGs under ``OUT/maps``):
``OUT/report.md`` with the figures of ``evaluate.plots`` beside it.

Rows: one per setting (map, robots, coordination, and every other setting that differs between
the folder's episodes: time, env settings; see ``variants``) and method, so two sweeps run into
one folder (``--append``) never pool into one row.

Statistics over seeds: mean ± sample std (ddof = 1) and a 95 % percentile bootstrap interval
of the mean (``scipy.stats.bootstrap``, seeded, so a rebuilt report is the same), which lies
within the seeds' own range and so within the quantity's (a share in [0, 1], a length >= 0);
with few seeds it is too narrow, as every interval from few samples is. For each pair of
methods in a setting a two-sided Mann-Whitney U test of final coverage
(``scipy.stats.mannwhitneyu``). With n1 and n2 seeds no exact p can be below
2 / C(n1 + n2, n1) (0.1 for 3 vs 3), which the report says wherever that is at least 0.05. A
claim "A covers more than B" holds in a setting when A's mean final coverage is higher; the
report says in how many settings, in how many of them the difference is significant
(p < 0.05), and in how many it is significantly reversed (B significantly ahead).
"""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import json
import math
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from acslam_env import metrics
from acslam_env.config import EnvConfig
from evaluate import plots
from evaluate.episode import FINAL_METRICS
from evaluate.paper_numbers import PAPER_NUMBERS
from evaluate.sweep import (
    IDENTITY_OPTIONS,
    SWEEP_FILE,
    EpisodeLog,
    describe_values,
    slug,
    truth_file,
)

ALPHA = 0.05
CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0  # the bootstrap's generator: a rebuilt report gives the same intervals
PAPER_REDUCTION = (0.65, 0.85)  # the paper's reported cut of frontier points
# The paper's two baselines, each as its public code ran it first, then this package's own
# version (mags on each robot's own frontiers; frontier: Yamauchi's nearest frontier).
PAPER_BASELINES = {"mags": ("mags:candidates=merged", "mags"),
                   "frontier": ("explore_lite", "frontier")}
PAPER_ORDER = ("acslam", *PAPER_BASELINES["mags"], *PAPER_BASELINES["frontier"])
# The range of each measure (the others are >= 0): bootstrap intervals stay inside it.
# coverage_paper has none above: it can exceed 1 (acslam_env.metrics.coverage_paper).
RANGES = {"coverage": (0.0, 1.0), "overlap_share": (0.0, 1.0), "ssim": (-1.0, 1.0),
          "acceptance_index": (0.0, 1.0), "ssim_paper_compat": (-1.0, 1.0),
          "ssim_paper_compat_cropped": (-1.0, 1.0), "points_reduction": (0.0, 1.0)}
# Simulated times [s] of the paper-coverage table: the paper's 20 minutes, and half of them.
PAPER_COVERAGE_TIMES_S = (600.0, 1200.0)
# Every env setting's default, through JSON as records hold them.
_SETTING_DEFAULTS = json.loads(json.dumps(
    {f.name: f.default for f in dataclasses.fields(EnvConfig)}, default=list))
# Settings that are axes of every table, not variants.
AXES = ("map", "num_robots", "coordination", "max_time_s")
# An env setting the episode's method declared (``settings.method_env``): not a variant.
DECLARED = "(the method's)"

# (map, robots, coordination, variant, method); the variant names the settings that differ
# between the folder's episodes ("" when none do), so that no two of them share a row.
Key = tuple[str, int, str, str, str]


# ------------------------------------------------------------------------------ stats
def value_range(name: str) -> tuple[float, float]:
    """(low, high) a measure can take: ``RANGES``, else [0, inf)."""
    return RANGES.get(name, (0.0, math.inf))


def summary(values: Sequence[float], bounds: tuple[float, float] = (-math.inf, math.inf),
            ci: bool = True) -> dict[str, float]:
    """n, mean, std (ddof 1) and (``ci``) the 95 % percentile bootstrap interval of the mean,
    clipped to ``bounds`` (the quantity's range), else NaN; NaNs and None dropped."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    n = v.size
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "ci_low": math.nan,
                "ci_high": math.nan}
    mean = float(v.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": math.nan, "ci_low": math.nan, "ci_high": math.nan}
    low, high = bootstrap_ci(v) if ci else (math.nan, math.nan)
    return {"n": n, "mean": mean, "std": float(v.std(ddof=1)),
            "ci_low": min(max(low, bounds[0]), bounds[1]),
            "ci_high": min(max(high, bounds[0]), bounds[1])}


def bootstrap_ci(values: np.ndarray) -> tuple[float, float]:
    """The 95 % percentile bootstrap interval of the mean of ``values`` (>= 2 of them),
    seeded. A percentile interval lies within [min, max] of the values."""
    if np.ptp(values) == 0:
        return float(values[0]), float(values[0])  # every resample has the same mean
    seeding = ("rng" if "rng" in inspect.signature(stats.bootstrap).parameters
               else "random_state")  # scipy >= 1.15 names it rng
    result = stats.bootstrap((values,), np.mean, n_resamples=BOOTSTRAP_RESAMPLES,
                             confidence_level=CONFIDENCE, method="percentile",
                             **{seeding: np.random.default_rng(BOOTSTRAP_SEED)})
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


def _finite(values: Sequence[float | None]) -> list[float]:
    return [v for v in values if v is not None and math.isfinite(v)]


def compare(a: Sequence[float | None], b: Sequence[float | None],
            higher_is_better: bool = True) -> dict[str, Any]:
    """A against B: whether A is better on average, the test, and its verdict.

    ``verdict``: ``"significant"`` (A better, p < 0.05), ``"reversed"`` (B better, p < 0.05),
    ``"too few"`` (no p below 0.05 is possible with these n), or ``"n.s."``."""
    a, b = _finite(a), _finite(b)
    if not a or not b:
        return {"better": False, "p": math.nan, "n": (len(a), len(b)), "verdict": "n.s.",
                "diff": math.nan}
    diff = float(np.mean(a) - np.mean(b))
    better = diff > 0 if higher_is_better else diff < 0
    worse = diff < 0 if higher_is_better else diff > 0
    _, p = mann_whitney(a, b)
    if p < ALPHA:
        verdict = "significant" if better else ("reversed" if worse else "n.s.")
    else:
        verdict = "n.s." if can_be_significant(len(a), len(b)) else "too few"
    return {"better": better, "p": p, "n": (len(a), len(b)), "verdict": verdict, "diff": diff}


VERDICT_TEXT = {"significant": "significant", "reversed": "**significantly reversed**",
                "n.s.": "not significant", "too few": "cannot be significant with these n"}


def _fmt(s: dict[str, float], scale: float = 1.0, digits: int = 2, ci: bool = True) -> str:
    if s["n"] == 0:
        return "–"
    text = f"{scale * s['mean']:.{digits}f}"
    if s["n"] > 1:
        text += f" ± {scale * s['std']:.{digits}f}"
        if ci:
            text += f" [{scale * s['ci_low']:.{digits}f}, {scale * s['ci_high']:.{digits}f}]"
    return text


def busy_time_s(intervals: Sequence[tuple[float, float]]) -> float:
    """Length [s] of the union of ``(start, end)`` intervals: the wall time during which at
    least one episode ran. For a sweep run in several invocations (an interrupted one
    resumed) it leaves out the gaps between them, which the first start to the last end does
    not."""
    total, reach = 0.0, -math.inf
    for start, end in sorted(intervals):
        if end > reach:
            total += end - max(start, reach)
            reach = end
    return total


def compute_line(records: Sequence[dict]) -> str:
    """One sentence on what the records cost: worker time, wall time, processes."""
    timings = [r["timing"] for r in records if r.get("timing", {}).get("started_at")]
    if not timings:
        return ""
    walls = [t["wall_s"] for t in timings]
    intervals = []
    for t in timings:
        start = datetime.fromisoformat(t["started_at"]).timestamp()
        intervals.append((start, start + t["wall_s"]))
    processes = {(t.get("host"), t.get("pid")) for t in timings}
    return (f"Compute: {sum(walls) / 3600:.2f} h of worker time ({np.median(walls):.0f} s "
            f"median, {min(walls):.0f}-{max(walls):.0f} s per episode) in "
            f"{len(processes)} worker processes; {busy_time_s(intervals) / 3600:.2f} h of wall "
            "time while episodes ran.")


# ----------------------------------------------------------------------------- loading
def load(out_dir: Path) -> tuple[list[dict], list[dict], list[str], dict[str, Any]]:
    """(ok records, failed records, warnings, sweep.json or {}) of an output folder."""
    contents = EpisodeLog(out_dir).read()
    records = list(contents.records.values())
    ok = [r for r in records if r.get("status") == "ok"]
    failed = [r for r in records if r.get("status") != "ok"]
    meta: dict[str, Any] = {}
    sweep_path = Path(out_dir) / SWEEP_FILE
    if sweep_path.exists():
        try:
            meta = json.loads(sweep_path.read_text())
        except ValueError:
            contents.warnings.append(f"{sweep_path} is not JSON; ignored")
    return ok, failed, contents.warnings, meta


def _env_settings(record: dict) -> dict[str, str]:
    """The settings an episode ran with beyond the table's axes, as JSON texts: its time and
    every env setting (the full config the record holds, else the job's overrides), but those
    its method declared (``settings.method_env``) are ``DECLARED``: they belong to the method,
    so they do not split its episodes from the other methods' of the same setting
    (``_varying`` passes them over; ``what_ran`` lists them)."""
    job = record["job"]
    settings = record.get("settings") or {}
    env = settings.get("env") or job.get("env") or {}
    if settings.get("env"):
        # A full config written before a setting existed ran as its default does (each new
        # setting's default keeps the behaviour it had), so it does not split the rows.
        env = {**_SETTING_DEFAULTS, **env}
    own = settings.get("method_env") or {}
    return {"time_s": f"{job['time_s']:g}",
            **{k: DECLARED if k in own else json.dumps(v, sort_keys=True)
               for k, v in env.items() if k not in AXES}}


def _method_settings(record: dict) -> dict[str, str]:
    """The coordinator's parameters, but its seed (which follows the episode's)."""
    params = (record.get("settings") or {}).get("method") or {}
    return {k: json.dumps(v, sort_keys=True) for k, v in params.items() if k != "seed"}


def _varying(records: Sequence[dict], settings_of: Callable[[dict], dict[str, str]]
             ) -> list[str]:
    """The names of the settings whose values are not the same in all ``records``."""
    settings = [settings_of(r) for r in records]
    names = set().union(*settings) if settings else set()
    varying = [n for n in names
               if len({s.get(n, "?") for s in settings} - {DECLARED}) > 1]
    return sorted(varying, key=lambda n: (n != "time_s", n))


def _describe(settings: dict[str, str], names: Sequence[str]) -> str:
    return ", ".join(f"{n}={settings.get(n, '?')}" for n in names)


def group(records: Sequence[dict]) -> dict[Key, list[dict]]:
    """Records by (map, robots, coordination, variant, method), seeds in order. The variant
    names every setting that differs between the records (time, env settings); a method
    whose parameters differ between its records gets them in its name."""
    env_names = _varying(records, _env_settings)
    by_method: dict[str, list[dict]] = defaultdict(list)
    for record in records:
        by_method[record["job"]["method"]].append(record)
    param_names = {m: _varying(rs, _method_settings) for m, rs in by_method.items()}
    keyed = []
    for record in records:
        job = record["job"]
        method = job["method"]
        if param_names[method]:
            method += f" ({_describe(_method_settings(record), param_names[method])})"
        key = (job["map_label"], job["robots"], job["coordination"],
               _describe(_env_settings(record), env_names), method)
        keyed.append((key, job["seed"], record))
    groups: dict[Key, list[dict]] = defaultdict(list)
    for key, _, record in sorted(keyed, key=lambda item: item[:2]):
        groups[key].append(record)
    return dict(groups)


def method_order(methods: Sequence[str]) -> list[str]:
    """The paper's methods first, in its order, then the others sorted."""
    present = set(methods)
    return [m for m in PAPER_ORDER if m in present] + sorted(present - set(PAPER_ORDER))


def baseline(groups: dict[Key, list[dict]], setting: tuple, paper_name: str) -> str | None:
    """The method that stands for the paper's baseline ``paper_name`` ("mags" or "frontier")
    in ``setting``: the first of ``PAPER_BASELINES[paper_name]`` the sweep ran there."""
    return next((m for m in PAPER_BASELINES[paper_name] if (*setting, m) in groups), None)


def _baselines_present(groups: dict[Key, list[dict]]) -> list[str]:
    present = {k[-1] for k in groups}
    return [m for names in PAPER_BASELINES.values() for m in names if m in present]


def _values(records: Sequence[dict], name: str) -> list[float]:
    return [r["metrics"].get(name) for r in records]


def _mean(groups: dict[Key, list[dict]], key: Key, name: str) -> float:
    values = _finite(_values(groups.get(key, []), name))
    return float(np.mean(values)) if values else math.nan


def _settings(groups: dict[Key, list[dict]]) -> list[tuple[str, int, str, str]]:
    """The settings (a key less its method), sorted."""
    return sorted({k[:-1] for k in groups})


# ------------------------------------------------------------------------------ tables
def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return [*lines, ""]


def _head(groups: dict[Key, list[dict]]) -> list[str]:
    """The setting's columns: a "settings" column only when some settings differ."""
    varies = any(k[3] for k in groups)
    return ["map", "robots", "coord.", *(["settings"] if varies else []), "method"]


def _setting_cells(key: Key, groups: dict[Key, list[dict]]) -> list[str]:
    varies = any(k[3] for k in groups)
    return [key[0], str(key[1]), key[2], *([key[3] or "–"] if varies else []), key[4]]


def _cells(records: Sequence[dict], columns: Sequence[tuple]) -> list[str]:
    """One formatted summary per (metric, scale, digits, with CI) column."""
    return [_fmt(summary(_values(records, name), value_range(name), ci), scale, digits, ci)
            for name, scale, digits, ci in columns]


COVERAGE_COLUMNS = (("coverage", 100, 1, True),
                    ("t50_s", 1, 0, False), ("t90_s", 1, 0, False),
                    ("distance_m", 1, 0, False), ("overlap_share", 100, 1, False),
                    ("team_ate_m", 1, 3, False), ("loop_closures", 1, 1, False),
                    ("requests", 1, 1, False), ("merge_timeouts", 1, 1, False),
                    ("points_evaluated", 1, 0, False))
QUALITY_COLUMNS = (("ssim", 1, 3, True), ("rmse", 1, 3, True), ("alignment_error_m", 1, 3, True),
                   ("acceptance_index", 1, 3, False), ("ssim_paper_compat", 1, 2, False),
                   ("rmse_paper_compat", 0.1, 2, False),  # / 10, as the script prints it
                   ("alignment_error_paper_compat", 1, 0, False),
                   ("ssim_paper_compat_cropped", 1, 2, False),
                   ("rmse_paper_compat_cropped", 0.1, 2, False))


def coverage_table(groups: dict[Key, list[dict]]) -> list[str]:
    header = [*_head(groups), "n [seeds]", "coverage [%]", "T50 [s]", "T90 [s]",
              "distance [m]", "overlap [%]", "team ATE [m]", "loop closures [count]",
              "requests [count]", "merge timeouts [count]", "points evaluated [count]",
              "T90 reached [seeds]"]
    rows = []
    for key, records in groups.items():
        reached = sum(v is not None for v in _values(records, "t90_s"))
        rows.append([*_setting_cells(key, groups), str(len(records)),
                     *_cells(records, COVERAGE_COLUMNS), f"{reached}/{len(records)}"])
    return _table(header, rows)


def series_at(record: dict, name: str, time_s: float) -> float | None:
    """Series ``name`` of an episode at ``time_s`` [s], linearly interpolated between its
    samples (every 10 s); its last value when the episode ended sooner (terminated: its map
    stays as it is). None when the episode's time limit is below ``time_s``, or it has no such
    series (``coverage_paper`` is only on the paper's maps)."""
    series = record.get("series") or {}
    if record["job"]["time_s"] < time_s - 1e-9 or not series.get(name):
        return None
    values = [math.nan if v is None else v for v in series[name]]
    return float(np.interp(time_s, series["time_s"], values))


def paper_coverage_table(groups: dict[Key, list[dict]]) -> list[str]:
    """This package's coverage beside the paper script's (``coverage_paper``) at
    ``PAPER_COVERAGE_TIMES_S`` and at the end, for the settings whose episodes record it (on
    ``willow_garage`` and ``aws_hospital``); [] when none do."""
    rows = []
    for key, records in groups.items():
        if not any("coverage_paper" in (r.get("metrics") or {}) for r in records):
            continue
        cells = [*_setting_cells(key, groups), str(len(records))]
        for time_s in PAPER_COVERAGE_TIMES_S:
            for name in ("coverage", "coverage_paper"):
                values = [series_at(r, name, time_s) for r in records]
                cells.append(_fmt(summary(values, value_range(name), ci=False), 100, 1, False))
        cells += _cells(records, (("coverage", 100, 1, False), ("coverage_paper", 100, 1, False)))
        rows.append(cells)
    if not rows:
        return []
    header = [*_head(groups), "n [seeds]"]
    for time_s in PAPER_COVERAGE_TIMES_S:
        header += [f"coverage at {time_s:g} s [%]", f"paper coverage at {time_s:g} s [%]"]
    header += ["coverage at the end [%]", "paper coverage at the end [%]"]
    return ["Coverage as the paper's plot script computes it (`coverage_paper`: the free and "
            "occupied area of the merged map over a fixed area of the world, 2071.95 m² for "
            "Willow Garage and 1243.37 m² for the hospital; "
            "`acslam_env.world.PAPER_AREAS_M2`), beside this package's (the share of the "
            "reachable free area the merged map marks free), mean ± std over seeds; '–' where "
            "the episodes ran shorter. The paper's counts walls and any cell the merged map "
            "knows beyond the fixed area, so it is not clipped and can exceed 100 %.", "",
            *_table(header, rows)]


def map_quality_table(groups: dict[Key, list[dict]]) -> list[str]:
    header = [*_head(groups), "SSIM [–]", "RMSE [occupancy, 0-1]", "AE [m]",
              "acceptance index [–]", "SSIM (paper_compat) [–]",
              "RMSE (paper_compat) / 10 [grey levels / 10]",
              "AE (paper_compat) [grey-level sum, paper script units]",
              "SSIM (paper_compat, cropped) [–]",
              "RMSE (paper_compat, cropped) / 10 [grey levels / 10]"]
    rows = [[*_setting_cells(key, groups), *_cells(records, QUALITY_COLUMNS)]
            for key, records in groups.items()]
    return _table(header, rows)


def _pooled(managed: Sequence[dict], name: str, answered_only: bool = False) -> list[float]:
    """``name`` of every request, pooled; ``answered_only``: leaving out the requests whose
    merge-points call timed out (they are logged with PER_UNK = RAD = 0, as the real runs)."""
    if not answered_only:
        return [v for m in managed for v in m[name]]
    return [v for m in managed
            for v, out in zip(m[name], m.get("merge_timeout") or [False] * len(m[name]),
                              strict=True) if not out]


def _timed_out(managed: Sequence[dict]) -> int:
    return sum(bool(out) for m in managed for out in (m.get("merge_timeout") or []))


def _managed(records: Sequence[dict]) -> list[dict]:
    """The frontier-management records of the episodes that have one."""
    return [r["management"] for r in records if r.get("management")]


def _points_cut(managed: Sequence[dict]) -> float | None:
    """Share of the points management removed, pooled over requests; None without points."""
    before = _pooled(managed, "points_before")
    return (metrics.points_reduction(before, _pooled(managed, "points_after"))
            if sum(before) else None)


def management_tables(groups: dict[Key, list[dict]]) -> list[str]:
    """Points before / after and their cut, PER_UNK usage (Table I), RAD usage (Table II)."""
    points, per_unk, rad, per_unk_answered, rad_answered = [], [], [], [], []
    timed_out = 0
    for key, records in groups.items():
        managed = _managed(records)
        if not managed:
            continue
        before, after = _pooled(managed, "points_before"), _pooled(managed, "points_after")
        share = _points_cut(managed)
        cut = "–" if share is None else f"{100 * share:.0f} %"
        points.append([*_setting_cells(key, groups), str(len(before)),
                       str(_timed_out(managed)),
                       _fmt(summary(before, ci=False), digits=1, ci=False),
                       _fmt(summary(after, ci=False), digits=1, ci=False), cut])
        timed_out += _timed_out(managed)
        for rows, answered in ((per_unk, False), (per_unk_answered, True)):
            shares = metrics.per_unk_usage(_pooled(managed, "per_unk", answered)).values()
            rows.append([*_setting_cells(key, groups), *(f"{100 * s:.1f} %" for s in shares)])
        for rows, answered in ((rad, False), (rad_answered, True)):
            shares = metrics.rad_usage(_pooled(managed, "rad_m", answered)).values()
            rows.append([*_setting_cells(key, groups), *(f"{100 * s:.1f} %" for s in shares)])
    if not points:
        return ["No method in this sweep records frontier management (run `acslam`).", ""]
    head = _head(groups)
    per_unk_head, rad_head = [*head, "60 %", "50 %", "≤ 40 %"], [*head, "1.00 m", "1.25 m",
                                                                 "≥ 1.50 m"]
    lines = ["Frontier points per request (Fig. 5); timed out: requests whose merge-points call "
             "timed out (``merge_timeout_share``), logged with PER_UNK = RAD = 0 as the real "
             "runs log them:", "",
             *_table([*head, "requests [count]", "timed out [count]", "before [points]",
                      "after [points]", "cut [%]"], points),
             "PER_UNK usage, share of requests by the PER_UNK they ended at (Table I):", "",
             *_table(per_unk_head, per_unk),
             "RAD usage, share of requests by the RAD they ended at (Table II):", "",
             *_table(rad_head, rad)]
    if timed_out:
        lines += ["Tables I and II without the timed-out requests:", "",
                  *_table(per_unk_head, per_unk_answered), *_table(rad_head, rad_answered)]
    return lines


def mann_whitney_table(groups: dict[Key, list[dict]]) -> list[str]:
    rows = []
    for setting in _settings(groups):
        methods = method_order([k[-1] for k in groups if k[:-1] == setting])
        for a, b in itertools.combinations(methods, 2):
            ca = _finite(_values(groups[(*setting, a)], "coverage"))
            cb = _finite(_values(groups[(*setting, b)], "coverage"))
            u, p = mann_whitney(ca, cb)
            result = compare(ca, cb)
            significant = {"significant": "yes", "reversed": "yes",
                           "too few": "cannot (too few seeds)"}.get(result["verdict"], "no")
            rows.append([*_setting_cells((*setting, ""), groups)[:-1], f"{a} vs {b}",
                         f"{len(ca)} vs {len(cb)}", f"{100 * result['diff']:+.1f}",
                         f"{u:.1f}", f"{p:.3g}", f"{smallest_p(len(ca), len(cb)):.3g}",
                         significant])
    if not rows:
        return ["Only one method per setting: no pair to test.", ""]
    return _table([*_head(groups)[:-1], "pair", "n [seeds]", "Δ mean coverage [pp]",
                   "U [pairs]", "p [–]", "smallest possible p [–]", f"p < {ALPHA}"], rows)


# ------------------------------------------------------------------------------ claims
def _verdict(wins: int, total: int) -> str:
    if total == 0:
        return "not tested"
    if wins == total:
        return "holds"
    return "does not hold" if wins == 0 else f"holds in {wins} of {total}"


def _where(key: Key) -> str:
    return f"{key[0]} {key[1]}R {key[2]}" + (f" [{key[3]}]" if key[3] else "")


def _tally(results: Sequence[dict[str, Any]]) -> str:
    """``"1 significant, 1 significantly reversed, 2 cannot be significant with these n"``."""
    counts = {v: sum(r["verdict"] == v for r in results) for v in VERDICT_TEXT}
    parts = [f"{counts['significant']} significant"]
    if counts["reversed"]:
        parts.append(f"**{counts['reversed']} significantly reversed**")
    else:
        parts.append("0 significantly reversed")
    if counts["too few"]:
        parts.append(f"{counts['too few']} cannot be significant with these n")
    return ", ".join(parts)


def _covers_more(groups: dict[Key, list[dict]], pairs: Sequence[tuple[Key, Key]]
                 ) -> tuple[int, list[dict[str, Any]], list[str]]:
    """Over (A, B) pairs of groups: (A higher, the comparisons, details)."""
    results, details = [], []
    for a, b in pairs:
        ca, cb = _values(groups[a], "coverage"), _values(groups[b], "coverage")
        result = compare(ca, cb)
        results.append(result)
        details.append(f"{100 * _mean(groups, a, 'coverage'):.1f} vs "
                       f"{100 * _mean(groups, b, 'coverage'):.1f} % (p = {result['p']:.2g}, "
                       f"{VERDICT_TEXT[result['verdict']]})")
    return sum(r["better"] for r in results), results, details


def significance_note(groups: dict[Key, list[dict]]) -> list[str]:
    """What n allows: the smallest p of the seed counts compared, when it is >= 0.05."""
    counts = sorted({(len(groups[(*s, a)]), len(groups[(*s, b)]))
                     for s in _settings(groups)
                     for a, b in itertools.combinations(
                         [k[-1] for k in groups if k[:-1] == s], 2)})
    if not counts:
        return []
    blocked = [(n1, n2) for n1, n2 in counts if not can_be_significant(n1, n2)]
    if not blocked:
        return []
    which = ", ".join(f"{n1} vs {n2} seeds: smallest possible p = {smallest_p(n1, n2):.3g}"
                      for n1, n2 in blocked)
    every = "no comparison in this sweep" if len(blocked) == len(counts) else "some comparisons"
    return [f"Significance is a two-sided Mann-Whitney U test over seeds, p < {ALPHA}. With n1 "
            "and n2 seeds the smallest p it can give is 2 / C(n1 + n2, n1) "
            f"({which}), so {every} can reach p < {ALPHA}: \"not significant\" there says "
            "nothing either way. Five seeds a side can reach p = "
            f"{smallest_p(5, 5):.3g}.", ""]


def claims(groups: dict[Key, list[dict]]) -> list[str]:
    """The paper's claims, each with its verdict on this sweep's numbers."""
    settings = _settings(groups)
    lines = [*significance_note(groups)]

    def claim(text: str, pairs: list[tuple[Key, Key]], where: Callable[[Key], str]) -> None:
        wins, results, details = _covers_more(groups, pairs)
        detail = "; ".join(f"{where(a)}: {d}" for (a, _), d in zip(pairs, details, strict=True))
        verdict = _verdict(wins, len(pairs))
        suffix = ""
        if pairs:
            suffix = f" ({_tally(results)})"
            delta = np.mean([_mean(groups, a, "coverage") - _mean(groups, b, "coverage")
                             for a, b in pairs])
            suffix += f"; mean difference over the settings {100 * delta:+.1f} pp"
        lines.append(f"- **{text}**: {verdict}{' here' if pairs else ''}{suffix}."
                     + (f" {detail}." if detail else " (the sweep lacks the methods)"))

    for other in _baselines_present(groups):
        claim(f"acslam covers more than {other}",
              [((*s, "acslam"), (*s, other)) for s in settings
               if (*s, "acslam") in groups and (*s, other) in groups], _where)
    claim("async covers more than sync",
          [((m, r, "async", v, meth), (m, r, "sync", v, meth))
           for (m, r, c, v, meth) in groups
           if c == "async" and (m, r, "sync", v, meth) in groups],
          lambda k: _where(k).replace(f" {k[2]}", "", 1) + f" {k[4]}")

    cuts, in_range, above = [], 0, 0
    for key, records in groups.items():
        cut = _points_cut(_managed(records))
        if cut is None:
            continue
        in_range += PAPER_REDUCTION[0] <= cut <= PAPER_REDUCTION[1]
        above += cut > PAPER_REDUCTION[1]
        cuts.append(f"{_where(key)} {key[4]}: {100 * cut:.0f} %")
    lo, hi = (round(100 * v) for v in PAPER_REDUCTION)
    beyond = (f" (above {hi} % in {above}, below {lo} % in {len(cuts) - in_range - above})"
              if len(cuts) > in_range else "")
    lines.append(f"- **management cuts points by {lo}-{hi} %**: "
                 f"{_verdict(in_range, len(cuts))}{' here' if cuts else ''}{beyond}"
                 + (f". {'; '.join(cuts)}." if cuts else " (no acslam episodes)."))

    for other in _baselines_present(groups):
        pairs = [((*s, "acslam"), (*s, other)) for s in settings
                 if (*s, "acslam") in groups and (*s, other) in groups]
        if not pairs:
            continue
        parts = []
        for name, label, higher in (("ssim", "higher SSIM", True), ("rmse", "lower RMSE", False),
                                    ("alignment_error_m", "lower AE", False)):
            results = [compare(_values(groups[a], name), _values(groups[b], name), higher)
                       for a, b in pairs]
            better = sum(r["better"] for r in results)
            parts.append(f"{label} in {better} of {len(pairs)} ({_tally(results)})")
        lines.append(f"- **acslam maps better than {other}** (the paper's Table III text: "
                     f"lower RMSE and AE, higher SSIM): {'; '.join(parts)}.")

    # The paper's two baselines as it ran them, where the sweep has them.
    pairs = [((*s, f), (*s, m)) for s in settings
             if (f := baseline(groups, s, "frontier")) and (m := baseline(groups, s, "mags"))]
    names = sorted({f"{f[-1]} vs {m[-1]}" for f, m in pairs})
    wins, results, _ = _covers_more(groups, pairs)
    worse = sum(_mean(groups, f, "ssim") < _mean(groups, m, "ssim")
                and _mean(groups, f, "rmse") > _mean(groups, m, "rmse")
                and _mean(groups, f, "alignment_error_m") > _mean(groups, m, "alignment_error_m")
                for f, m in pairs)
    details = "; ".join(
        f"{_where(f)}: coverage {100 * _mean(groups, f, 'coverage'):.1f} vs "
        f"{100 * _mean(groups, m, 'coverage'):.1f} %, SSIM {_mean(groups, f, 'ssim'):.3f} vs "
        f"{_mean(groups, m, 'ssim'):.3f}, RMSE {_mean(groups, f, 'rmse'):.3f} vs "
        f"{_mean(groups, m, 'rmse'):.3f}, AE {_mean(groups, f, 'alignment_error_m'):.3f} vs "
        f"{_mean(groups, m, 'alignment_error_m'):.3f} m" for f, m in pairs)
    lines.append(f"- **frontier covers more than mags** ({', '.join(names) or 'none ran'}): "
                 f"{_verdict(wins, len(pairs))}"
                 f"{' here' if pairs else ''}"
                 + (f" ({_tally(results)})" if pairs else "")
                 + f"; **with worse map quality** (lower SSIM, higher RMSE and AE): "
                 f"{_verdict(worse, len(pairs))}{' here' if pairs else ''}."
                 + (f" {details}." if details else ""))
    return [*lines, ""]


# ------------------------------------------------------------------- against the paper
def _paper_rows(groups: dict[Key, list[dict]], label: str, variant: str,
                paper: dict[str, Any]) -> list[list[str]]:
    """The comparison rows of one map (and variant of the settings)."""
    rows: list[list[str]] = []
    name = f"{label} ({paper['name']})" + (f" [{variant}]" if variant else "")
    settings = [s for s in _settings(groups) if s[0] == label and s[3] == variant]

    def share_text(shares: Sequence[float]) -> str:
        return " / ".join(f"{v:.1f}" for v in shares) + " %"

    # acslam against the paper's two baselines, each as it ran them where the sweep has it.
    trios = [(s, (baseline(groups, s, "mags"), baseline(groups, s, "frontier")))
             for s in settings if (*s, "acslam") in groups]
    trios = [(s, pair) for s, pair in trios if all(pair)]
    used = " and ".join(sorted({" and ".join(pair) for _, pair in trios})) or "mags and frontier"

    def gain(s: tuple, pair: tuple[str, str], measure: str) -> float:
        return 100 * (_mean(groups, (*s, "acslam"), measure)
                      - np.mean([_mean(groups, (*s, m), measure) for m in pair]))

    gains = [gain(s, pair, "coverage") for s, pair in trios]
    if gains:
        rows.append([name, f"acslam coverage - mean of {used}, mean over "
                     f"{len(gains)} settings [pp]", f"{paper['coverage_gain_pp']:+.1f}",
                     f"{np.mean(gains):+.1f}"])
    paper_gains = [g for s, pair in trios if math.isfinite(g := gain(s, pair, "coverage_paper"))]
    if paper_gains:
        rows.append([name, "the same, by the paper script's coverage (coverage_paper), mean "
                     f"over {len(paper_gains)} settings [pp]",
                     f"{paper['coverage_gain_pp']:+.1f}", f"{np.mean(paper_gains):+.1f}"])
    for other, paper_gain in paper.get("gain_3r_pp", {}).items():
        setting = (label, 3, "async", variant)
        method = baseline(groups, setting, other)
        if (*setting, "acslam") in groups and method:
            here = 100 * (_mean(groups, (*setting, "acslam"), "coverage")
                          - _mean(groups, (*setting, method), "coverage"))
            rows.append([name, f"acslam coverage - {method}, 3R async (Fig. 4) [pp]",
                         f"{paper_gain:+.1f}", f"{here:+.1f}"])
    cuts = [100 * cut for s in settings
            if (cut := _points_cut(_managed(groups.get((*s, "acslam"), [])))) is not None]
    if cuts:
        rows.append([name, f"frontier points cut by management, range over {len(cuts)} "
                     "settings", f"{min(paper['points_cut']):.0f}-"
                     f"{max(paper['points_cut']):.0f} %",
                     f"{min(cuts):.0f}-{max(cuts):.0f} %"])
    managed = _managed(groups.get((label, 3, "async", variant, "acslam"), []))
    if managed:
        per_unk = metrics.per_unk_usage(_pooled(managed, "per_unk")).values()
        rad = metrics.rad_usage(_pooled(managed, "rad_m")).values()
        rows.append([name, "PER_UNK usage 60 / 50 / <= 40 %, 3R async (Table I)",
                     share_text(paper["per_unk_usage"]),
                     share_text([100 * v for v in per_unk])])
        rows.append([name, "RAD usage 1.00 / 1.25 / >= 1.50 m, 3R async (Table II)",
                     share_text(paper["rad_usage"]), share_text([100 * v for v in rad])])
    for paper_method, (ssim_value, rmse_value) in paper["quality"].items():
        setting = (label, 3, "async", variant)
        method = (paper_method if paper_method not in PAPER_BASELINES
                  else baseline(groups, setting, paper_method))
        key = (*setting, method)
        if key not in groups:
            continue
        rows.append([name, f"{method} SSIM / RMSE (paper_compat, / 10), 3R async "
                     "(Table III)", f"{ssim_value:.2f} / {rmse_value:.2f}",
                     f"{_mean(groups, key, 'ssim_paper_compat'):.2f} / "
                     f"{_mean(groups, key, 'rmse_paper_compat') / 10:.2f}"])
        if math.isfinite(_mean(groups, key, "ssim_paper_compat_cropped")):
            rows.append([name, f"{method} SSIM / RMSE (paper_compat, cropped to the known "
                         "box, / 10), 3R async (Table III)",
                         f"{ssim_value:.2f} / {rmse_value:.2f}",
                         f"{_mean(groups, key, 'ssim_paper_compat_cropped'):.2f} / "
                         f"{_mean(groups, key, 'rmse_paper_compat_cropped') / 10:.2f}"])
    return rows


def paper_comparison(groups: dict[Key, list[dict]]) -> list[str]:
    """The paper's published figures (``evaluate.paper_numbers``) beside this sweep's, for
    the maps the paper used; [] when the sweep has none of them."""
    rows = []
    for label, paper in PAPER_NUMBERS.items():
        for variant in sorted({k[3] for k in groups if k[0] == label}):
            rows += _paper_rows(groups, label, variant, paper)
    if not rows:
        return []
    envs = [r["settings"]["env"] for records in groups.values() for r in records
            if (r.get("settings") or {}).get("env")]
    detectors = sorted({d for env in envs for d in env["frontier_detectors"]})
    caps = sorted({env["max_candidates"] for env in envs})
    lists = (f" This sweep's candidate lists come from the {', '.join(detectors)} detector(s) "
             f"and hold at most {', '.join(map(str, caps))} points (`max_candidates`); the "
             "paper's came from its OpenCV and RRT detectors with no cap stated, so they can be "
             "longer: a longer list raises RAD more often and lowers PER_UNK less often." if envs
             else "")
    return ["## Against the paper's published figures", "",
            "Means of this sweep beside the figures of the paper's section IV "
            f"(`evaluate/paper_numbers.py` says where each comes from).{lists}", "",
            *_table(["map", "figure", "paper", "here"], rows)]


# ------------------------------------------------------------------------------ report
def build_report(out_dir: Path) -> Path:
    """Write ``out_dir/report.md`` and its figures from the folder's records; returns the path.

    Raises:
        FileNotFoundError: the folder has no ``episodes.jsonl``.
    """
    out_dir = Path(out_dir)
    log_path = EpisodeLog(out_dir).path
    if not log_path.exists():
        raise FileNotFoundError(f"no {log_path.name} in {out_dir}: run a sweep into it first "
                                "(python -m evaluate --out DIR)")
    ok, failed, warnings, meta = load(out_dir)
    groups = group(ok)
    methods = method_order([k[-1] for k in groups])
    lines = ["# Evaluation report", "", *what_ran(meta, ok + failed, groups)]
    lines += [f"{len(ok)} episodes finished, {len(failed)} failed; rebuilt from "
              f"`{log_path.name}` by `python -m evaluate report {out_dir}`."]
    lines += [compute_line(ok + failed), ""]
    map_errors = [e for sweep in _sweeps(meta) for e in sweep.get("map_errors", [])]
    for problem in map_errors:
        lines.append(f"- map `{problem['map']}` did not load and was left out: "
                     f"{problem['error']}")
    for warning in warnings:
        lines.append(f"- warning: {warning}")
    if map_errors or warnings:
        lines.append("")

    if groups:
        lines += ["## Claims of the paper, on these numbers", "", *claims(groups)]
        lines += paper_comparison(groups)
        plots.coverage_over_time(groups, methods, out_dir / "coverage_over_time.png")
        plots.final_coverage(groups, methods, out_dir / "final_coverage.png")
        lines += ["## Coverage", "",
                  "Coverage over time (mean ± std over seeds; solid async, dashed sync), as the "
                  "paper's Figs. 3 and 4:", "", "![coverage over time](coverage_over_time.png)",
                  "", "Final coverage (Fig. 3):", "", "![final coverage](final_coverage.png)",
                  "", "Mean ± std [95 % bootstrap interval of the mean] over seeds (with few "
                  "seeds the interval is narrow: it cannot reach beyond the seeds' own "
                  "values); T50 / T90 the time to 50 / 90 % coverage, over the seeds that "
                  "reached it; overlap the share of the known area that more than one robot "
                  "mapped.", ""]
        lines += coverage_table(groups)
        lines += paper_coverage_table(groups)
        lines += ["Mann-Whitney U tests of final coverage, each pair of methods per setting:",
                  "", *mann_whitney_table(groups)]
        lines += ["## Frontier management", "", *management_tables(groups)]
        if plots.frontier_points(groups, out_dir / "frontier_points.png"):
            lines += ["![frontier points](frontier_points.png)", ""]
        lines += ["## Map quality (Table III)", "",
                  "Against the ground truth in the world frame, over the reachable free area "
                  "and the walls bounding it (`acslam_env.metrics.map_quality`): SSIM with a "
                  "7 x 7 uniform window and data range 1 on occupancy values (free 0, unknown "
                  "0.5, wall 1); RMSE of those values; AE the mean distance from the true walls "
                  "the map knows to the nearest mapped wall. The `paper_compat` columns repeat "
                  "the paper's published script (binarised at grey level 100, so unknown "
                  "counts as free; no registration; uint8 differences that wrap; 'RMSE' the "
                  "absolute mean difference, shown / 10 as the script prints it) to compare "
                  "with its Table III, not to rely on. Their units are the script's: SSIM "
                  "none, 'RMSE' grey levels (0-255), AE a sum of uint8 grey-level differences "
                  "over the image's pixels (255 for each wall pixel the map has and the truth "
                  "lacks, 1 for each it misses), which the paper prints on another, unstated "
                  "scale. The `cropped` columns (on the paper's maps only) crop the merged map "
                  "to the bounding box of its known cells before the resize, as the script's "
                  "saved map, whose extent grows with exploration, is; the others compare the "
                  "whole world-frame map. [–]: no unit.", ""]
        lines += map_quality_table(groups)
        lines += _map_figures(out_dir, groups, methods)
    if failed:
        lines += ["## Failed episodes", ""]
        lines += _table(["map", "robots", "coord.", "method", "seed", "error"],
                        [[str(r["job"]["map_label"]), str(r["job"]["robots"]),
                          r["job"]["coordination"], r["job"]["method"], str(r["job"]["seed"]),
                          str(r.get("error", "")).replace("|", "/").replace("\n", " ")]
                         for r in failed])
    lines += ["## Measures", "", *[f"- `{k}`: {v}" for k, v in FINAL_METRICS.items()], ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path


def _map_figures(out_dir: Path, groups: dict[Key, list[dict]], methods: list[str]) -> list[str]:
    lines = ["## Final merged maps (Figs. 2 and 7)", ""]
    for map_label in sorted({k[0] for k in groups}):
        rows: dict[tuple[int, str, str], dict[str, str]] = {}
        for key, records in groups.items():
            if key[0] != map_label:
                continue
            saved = [r for r in records if r.get("map_file") and (out_dir / r["map_file"]).exists()]
            if saved:
                rows.setdefault(key[1:4], {})[key[4]] = saved[0]["map_file"]
        if not rows:
            continue
        truth = truth_file(map_label)
        figure = f"maps_{slug(map_label)}.png"
        plots.merged_maps(out_dir, map_label, truth if (out_dir / truth).exists() else None,
                          [(f"{robots}R {coordination}" + (f" [{variant}]" if variant else ""),
                            files)
                           for (robots, coordination, variant), files in sorted(rows.items())],
                          [m for m in methods if any(m in f for f in rows.values())],
                          out_dir / figure)
        lines += [f"![merged maps, {map_label}]({figure})", ""]
    return lines


# ------------------------------------------------------------------------------ header
def _sweeps(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The sweeps ``sweep.json`` records (format 2), or the one a format-1 file describes."""
    if isinstance(meta.get("sweeps"), list):
        return [s for s in meta["sweeps"] if isinstance(s, dict)]
    return [meta] if meta else []


def what_ran(meta: dict[str, Any], records: Sequence[dict],
             groups: dict[Key, list[dict]]) -> list[str]:
    """The header: each sweep's actual options, where they came from, its command; the code
    versions that ran the episodes."""
    lines = []
    sweeps = _sweeps(meta)
    if len(sweeps) > 1:
        lines += [f"This folder holds {len(sweeps)} sweeps (run into it with `--append`); "
                  "the tables keep their episodes apart by every setting that differs.", ""]
    for sweep in sweeps:
        identity = sweep.get("identity")
        command = " ".join(["python -m evaluate", *sweep.get("argv", [])])
        if identity is None:
            source = sweep.get("note", "a sweep that recorded no identity")
            lines.append(f"- {source[0].upper()}{source[1:]} ({sweep.get('episodes', '?')} "
                         "episodes" + (f"; `{command}`)." if sweep.get("argv") else ")."))
            continue
        options = "; ".join(f"{flag.lstrip('-')} {describe_values(name, identity[name])}"
                            for name, flag in IDENTITY_OPTIONS.items() if name in identity)
        given = sweep.get("options_given")
        preset = sweep.get("preset")
        if preset is None:
            source = "run by `evaluate.sweep.run_sweep`"
        elif given is None:
            source = f"preset `{preset}`"
        elif not given:
            source = f"the `{preset}` preset as it is"
        elif len(given) == len(IDENTITY_OPTIONS):
            source = "every option given on the command line"
        else:
            source = f"the `{preset}` preset with {', '.join(given)} given"
        lines.append(f"- Sweep ({source}): {options}."
                     + (f" Command: `{command}`." if "argv" in sweep else ""))
    versions = Counter((r.get("settings") or {}).get("code_version", "not recorded")
                       for r in records)
    if versions:
        lines.append("- Code: " + "; ".join(f"{v} ({n} episodes)"
                                            for v, n in sorted(versions.items())) + ".")
    declared = sorted({(r["job"]["method"], name, json.dumps(value))
                       for r in records
                       for name, value in ((r.get("settings") or {}).get("method_env")
                                           or {}).items()})
    if declared:
        lines.append("- Env settings the methods declare and ran with (not set by the sweep): "
                     + "; ".join(f"{method} `{name}={value}`"
                                 for method, name, value in declared) + ".")
    varies = sorted({k[3] for k in groups if k[3]})
    if varies:
        lines.append("- Settings that differ between the episodes, kept apart in every table: "
                     + "; ".join(f"`{v}`" for v in varies) + ".")
    return [*lines, ""] if lines else []
