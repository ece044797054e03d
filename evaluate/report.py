"""The report of a sweep, rebuilt from ``OUT/episodes.jsonl`` (and the PNGs under ``OUT/maps``):
``OUT/report.md`` with the figures of ``evaluate.plots`` beside it.

Statistics over seeds: mean ± sample std (ddof = 1) and the 95 % confidence interval of the
mean, mean ± t_{0.975, n-1} · s / √n (Student's t, ``scipy.stats.t``); for each pair of methods
in a setting (map, robots, coordination) a two-sided Mann-Whitney U test of final coverage
(``scipy.stats.mannwhitneyu``). A claim "A covers more than B" holds in a setting when A's mean
final coverage is higher; the report says in how many settings, and in how many of them the
difference is significant (p < 0.05).
"""

from __future__ import annotations

import itertools
import json
import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from acslam_env import metrics
from evaluate import plots
from evaluate.episode import FINAL_METRICS
from evaluate.paper_numbers import PAPER_NUMBERS
from evaluate.sweep import SWEEP_FILE, EpisodeLog, slug, truth_file

ALPHA = 0.05
PAPER_REDUCTION = (0.65, 0.85)  # the paper's reported cut of frontier points
PAPER_ORDER = ("acslam", "mags", "frontier")

Key = tuple[str, int, str, str]  # (map, robots, coordination, method)


# ------------------------------------------------------------------------------ stats
def summary(values: Sequence[float]) -> dict[str, float]:
    """n, mean, std (ddof 1) and the 95 % t confidence interval of the mean; NaNs dropped."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    n = v.size
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "ci_low": math.nan,
                "ci_high": math.nan}
    mean = float(v.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": math.nan, "ci_low": math.nan, "ci_high": math.nan}
    std = float(v.std(ddof=1))
    half = float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci_low": mean - half, "ci_high": mean + half}


def mann_whitney(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """(U of a, two-sided p); NaNs when either side has no value."""
    if len(a) == 0 or len(b) == 0:
        return math.nan, math.nan
    result = stats.mannwhitneyu(a, b, alternative="two-sided")
    return float(result.statistic), float(result.pvalue)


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


def _key(record: dict) -> Key:
    job = record["job"]
    return (job["map_label"], job["robots"], job["coordination"], job["method"])


def group(records: Sequence[dict]) -> dict[Key, list[dict]]:
    groups: dict[Key, list[dict]] = defaultdict(list)
    for record in sorted(records, key=lambda r: (_key(r), r["job"]["seed"])):
        groups[_key(record)].append(record)
    return dict(groups)


def method_order(methods: Sequence[str]) -> list[str]:
    """The paper's methods first, in its order, then the others sorted."""
    present = set(methods)
    return [m for m in PAPER_ORDER if m in present] + sorted(present - set(PAPER_ORDER))


def _values(records: Sequence[dict], name: str) -> list[float]:
    return [r["metrics"].get(name) for r in records]


def _mean(groups: dict[Key, list[dict]], key: Key, name: str) -> float:
    return summary(_values(groups.get(key, []), name))["mean"]


# ------------------------------------------------------------------------------ tables
def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return [*lines, ""]


def _setting_cells(key: Key) -> list[str]:
    return [key[0], str(key[1]), key[2], key[3]]


def _cells(records: Sequence[dict], columns: Sequence[tuple]) -> list[str]:
    """One formatted summary per (metric, scale, digits, with CI) column."""
    return [_fmt(summary(_values(records, name)), scale, digits, ci)
            for name, scale, digits, ci in columns]


COVERAGE_COLUMNS = (("coverage", 100, 1, True), ("t50_s", 1, 0, False), ("t90_s", 1, 0, False),
                    ("distance_m", 1, 0, False), ("overlap_share", 100, 1, False),
                    ("team_ate_m", 1, 3, False), ("loop_closures", 1, 1, False),
                    ("points_evaluated", 1, 0, False))
QUALITY_COLUMNS = (("ssim", 1, 3, True), ("rmse", 1, 3, True), ("alignment_error_m", 1, 3, True),
                   ("acceptance_index", 1, 3, False), ("ssim_paper_compat", 1, 2, False),
                   ("rmse_paper_compat", 0.1, 2, False),  # / 10, as the script prints it
                   ("alignment_error_paper_compat", 1, 0, False))


def coverage_table(groups: dict[Key, list[dict]]) -> list[str]:
    header = ["map", "robots", "coord.", "method", "n", "coverage [%]", "T50 [s]", "T90 [s]",
              "distance [m]", "overlap [%]", "team ATE [m]", "loop closures",
              "points evaluated", "T90 reached"]
    rows = []
    for key, records in groups.items():
        reached = sum(v is not None for v in _values(records, "t90_s"))
        rows.append([*_setting_cells(key), str(len(records)),
                     *_cells(records, COVERAGE_COLUMNS), f"{reached}/{len(records)}"])
    return _table(header, rows)


def map_quality_table(groups: dict[Key, list[dict]]) -> list[str]:
    header = ["map", "robots", "coord.", "method", "SSIM", "RMSE", "AE [m]",
              "acceptance index", "SSIM (paper_compat)", "RMSE (paper_compat) / 10",
              "AE (paper_compat)"]
    rows = [[*_setting_cells(key), *_cells(records, QUALITY_COLUMNS)]
            for key, records in groups.items()]
    return _table(header, rows)


def _pooled(managed: Sequence[dict], name: str) -> list[float]:
    return [v for m in managed for v in m[name]]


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
    points, per_unk, rad = [], [], []
    for key, records in groups.items():
        managed = _managed(records)
        if not managed:
            continue
        before, after = _pooled(managed, "points_before"), _pooled(managed, "points_after")
        share = _points_cut(managed)
        cut = "–" if share is None else f"{100 * share:.0f} %"
        points.append([*_setting_cells(key), str(len(before)),
                       _fmt(summary(before), digits=1, ci=False),
                       _fmt(summary(after), digits=1, ci=False), cut])
        shares = metrics.per_unk_usage(_pooled(managed, "per_unk")).values()
        per_unk.append([*_setting_cells(key), *(f"{100 * s:.1f} %" for s in shares)])
        shares = metrics.rad_usage(_pooled(managed, "rad_m")).values()
        rad.append([*_setting_cells(key), *(f"{100 * s:.1f} %" for s in shares)])
    if not points:
        return ["No method in this sweep records frontier management (run `acslam`).", ""]
    head = ["map", "robots", "coord.", "method"]
    return ["Frontier points per request (Fig. 5):", "",
            *_table([*head, "requests", "before", "after", "cut"], points),
            "PER_UNK usage, share of requests by the PER_UNK they ended at (Table I):", "",
            *_table([*head, "60 %", "50 %", "≤ 40 %"], per_unk),
            "RAD usage, share of requests by the RAD they ended at (Table II):", "",
            *_table([*head, "1.00 m", "1.25 m", "≥ 1.50 m"], rad)]


def mann_whitney_table(groups: dict[Key, list[dict]]) -> list[str]:
    rows = []
    settings = sorted({k[:3] for k in groups})
    for setting in settings:
        methods = method_order([k[3] for k in groups if k[:3] == setting])
        for a, b in itertools.combinations(methods, 2):
            ca = _values(groups[(*setting, a)], "coverage")
            cb = _values(groups[(*setting, b)], "coverage")
            u, p = mann_whitney(ca, cb)
            diff = 100 * (np.mean(ca) - np.mean(cb))
            rows.append([setting[0], str(setting[1]), setting[2], f"{a} vs {b}",
                         f"{diff:+.1f}", f"{u:.1f}", f"{p:.3g}",
                         "yes" if p < ALPHA else "no"])
    if not rows:
        return ["Only one method per setting: no pair to test.", ""]
    return _table(["map", "robots", "coord.", "pair", "Δ mean coverage [pp]", "U", "p",
                   f"p < {ALPHA}"], rows)


# ------------------------------------------------------------------------------ claims
def _verdict(wins: int, total: int) -> str:
    if total == 0:
        return "not tested"
    if wins == total:
        return "holds"
    return "does not hold" if wins == 0 else f"holds in {wins} of {total}"


def _covers_more(groups: dict[Key, list[dict]], pairs: Sequence[tuple[Key, Key]]
                 ) -> tuple[int, int, int, list[str]]:
    """Over (A, B) pairs of groups: (A higher, pairs, of them significant, details)."""
    wins = significant = 0
    details = []
    for a, b in pairs:
        ca, cb = _values(groups[a], "coverage"), _values(groups[b], "coverage")
        more = np.mean(ca) > np.mean(cb)
        _, p = mann_whitney(ca, cb)
        wins += more
        significant += more and p < ALPHA
        details.append(f"{100 * np.mean(ca):.1f} vs {100 * np.mean(cb):.1f} % (p = {p:.2g})")
    return wins, len(pairs), significant, details


def claims(groups: dict[Key, list[dict]]) -> list[str]:
    """The paper's claims, each with its verdict on this sweep's numbers."""
    settings = sorted({k[:3] for k in groups})
    lines = []

    def claim(text: str, pairs: list[tuple[Key, Key]], where: Callable[[Key], str]) -> None:
        wins, total, sig, details = _covers_more(groups, pairs)
        detail = "; ".join(f"{where(a)}: {d}" for (a, _), d in zip(pairs, details, strict=True))
        verdict = _verdict(wins, total)
        suffix = f" ({sig} of {wins} significant, p < {ALPHA})" if wins else ""
        if total:
            delta = np.mean([np.mean(_values(groups[a], "coverage"))
                             - np.mean(_values(groups[b], "coverage")) for a, b in pairs])
            suffix += f"; mean difference over the settings {100 * delta:+.1f} pp"
        lines.append(f"- **{text}**: {verdict}{' here' if total else ''}{suffix}."
                     + (f" {detail}." if detail else " (the sweep lacks the methods)"))

    def at(key: Key) -> str:
        return f"{key[0]} {key[1]}R {key[2]}"

    for other in ("mags", "frontier"):
        claim(f"acslam covers more than {other}",
              [((*s, "acslam"), (*s, other)) for s in settings
               if (*s, "acslam") in groups and (*s, other) in groups], at)
    claim("async covers more than sync",
          [((m, r, "async", meth), (m, r, "sync", meth))
           for (m, r, c, meth) in groups if c == "async" and (m, r, "sync", meth) in groups],
          lambda k: f"{k[0]} {k[1]}R {k[3]}")

    cuts, in_range, above = [], 0, 0
    for key, records in groups.items():
        cut = _points_cut(_managed(records))
        if cut is None:
            continue
        in_range += PAPER_REDUCTION[0] <= cut <= PAPER_REDUCTION[1]
        above += cut > PAPER_REDUCTION[1]
        cuts.append(f"{at(key)} {key[3]}: {100 * cut:.0f} %")
    lo, hi = (round(100 * v) for v in PAPER_REDUCTION)
    beyond = (f" (above {hi} % in {above}, below {lo} % in {len(cuts) - in_range - above})"
              if len(cuts) > in_range else "")
    lines.append(f"- **management cuts points by {lo}-{hi} %**: "
                 f"{_verdict(in_range, len(cuts))}{' here' if cuts else ''}{beyond}"
                 + (f". {'; '.join(cuts)}." if cuts else " (no acslam episodes)."))

    for other in ("mags", "frontier"):
        pairs = [((*s, "acslam"), (*s, other)) for s in settings
                 if (*s, "acslam") in groups and (*s, other) in groups]
        if not pairs:
            continue
        parts = []
        for name, label, sign in (("ssim", "higher SSIM", 1), ("rmse", "lower RMSE", -1),
                                  ("alignment_error_m", "lower AE", -1)):
            better = significant = 0
            for a, b in pairs:
                va, vb = _values(groups[a], name), _values(groups[b], name)
                wins = sign * (np.mean(va) - np.mean(vb)) > 0
                better += wins
                significant += wins and mann_whitney(va, vb)[1] < ALPHA
            parts.append(f"{label} in {better} of {len(pairs)} ({significant} significant)")
        lines.append(f"- **acslam maps better than {other}** (the paper's Table III text: "
                     f"lower RMSE and AE, higher SSIM): {'; '.join(parts)}.")

    pairs = [((*s, "frontier"), (*s, "mags")) for s in settings
             if (*s, "frontier") in groups and (*s, "mags") in groups]
    wins, total, sig, _ = _covers_more(groups, pairs)
    worse = sum(_mean(groups, f, "ssim") < _mean(groups, m, "ssim")
                and _mean(groups, f, "rmse") > _mean(groups, m, "rmse")
                and _mean(groups, f, "alignment_error_m") > _mean(groups, m, "alignment_error_m")
                for f, m in pairs)
    details = "; ".join(
        f"{at(f)}: coverage {100 * _mean(groups, f, 'coverage'):.1f} vs "
        f"{100 * _mean(groups, m, 'coverage'):.1f} %, SSIM {_mean(groups, f, 'ssim'):.3f} vs "
        f"{_mean(groups, m, 'ssim'):.3f}, RMSE {_mean(groups, f, 'rmse'):.3f} vs "
        f"{_mean(groups, m, 'rmse'):.3f}, AE {_mean(groups, f, 'alignment_error_m'):.3f} vs "
        f"{_mean(groups, m, 'alignment_error_m'):.3f} m" for f, m in pairs)
    lines.append(f"- **frontier covers more than mags**: {_verdict(wins, total)}"
                 f"{' here' if total else ''}"
                 + (f" ({sig} of {wins} significant)" if wins else "")
                 + f"; **with worse map quality** (lower SSIM, higher RMSE and AE): "
                 f"{_verdict(worse, total)}{' here' if total else ''}."
                 + (f" {details}." if details else ""))
    return [*lines, ""]


# ------------------------------------------------------------------- against the paper
def paper_comparison(groups: dict[Key, list[dict]]) -> list[str]:
    """The paper's published figures (``evaluate.paper_numbers``) beside this sweep's, for
    the maps the paper used; [] when the sweep has none of them."""
    rows = []

    def share_text(shares: Sequence[float]) -> str:
        return " / ".join(f"{v:.1f}" for v in shares) + " %"

    for label, paper in PAPER_NUMBERS.items():
        name = f"{label} ({paper['name']})"
        settings = sorted({k[:3] for k in groups if k[0] == label})
        if not settings:
            continue
        gains = [100 * (_mean(groups, (*s, "acslam"), "coverage")
                        - np.mean([_mean(groups, (*s, m), "coverage")
                                   for m in ("mags", "frontier")]))
                 for s in settings
                 if all((*s, m) in groups for m in ("acslam", "mags", "frontier"))]
        if gains:
            rows.append([name, "acslam coverage - mean of mags and frontier, mean over "
                         f"{len(gains)} settings [pp]", f"{paper['coverage_gain_pp']:+.1f}",
                         f"{np.mean(gains):+.1f}"])
        for other, gain in paper.get("gain_3r_pp", {}).items():
            a, b = (label, 3, "async", "acslam"), (label, 3, "async", other)
            if a in groups and b in groups:
                here = 100 * (_mean(groups, a, "coverage") - _mean(groups, b, "coverage"))
                rows.append([name, f"acslam coverage - {other}, 3R async (Fig. 4) [pp]",
                             f"{gain:+.1f}", f"{here:+.1f}"])
        cuts = [100 * cut for s in settings
                if (cut := _points_cut(_managed(groups.get((*s, "acslam"), [])))) is not None]
        if cuts:
            rows.append([name, f"frontier points cut by management, range over {len(cuts)} "
                         "settings", f"{min(paper['points_cut']):.0f}-"
                         f"{max(paper['points_cut']):.0f} %",
                         f"{min(cuts):.0f}-{max(cuts):.0f} %"])
        managed = _managed(groups.get((label, 3, "async", "acslam"), []))
        if managed:
            per_unk = metrics.per_unk_usage(_pooled(managed, "per_unk")).values()
            rad = metrics.rad_usage(_pooled(managed, "rad_m")).values()
            rows.append([name, "PER_UNK usage 60 / 50 / <= 40 %, 3R async (Table I)",
                         share_text(paper["per_unk_usage"]),
                         share_text([100 * v for v in per_unk])])
            rows.append([name, "RAD usage 1.00 / 1.25 / >= 1.50 m, 3R async (Table II)",
                         share_text(paper["rad_usage"]), share_text([100 * v for v in rad])])
        for method, (ssim_value, rmse_value) in paper["quality"].items():
            key = (label, 3, "async", method)
            if key not in groups:
                continue
            rows.append([name, f"{method} SSIM / RMSE (paper_compat, / 10), 3R async "
                         "(Table III)", f"{ssim_value:.2f} / {rmse_value:.2f}",
                         f"{_mean(groups, key, 'ssim_paper_compat'):.2f} / "
                         f"{_mean(groups, key, 'rmse_paper_compat') / 10:.2f}"])
    if not rows:
        return []
    envs = [r["settings"]["env"] for records in groups.values() for r in records
            if "settings" in r]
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
    methods = method_order([k[3] for k in groups])
    lines = ["# Evaluation report", ""]
    if meta:
        command = " ".join(["python -m evaluate", *meta.get("argv", [])])
        lines += [f"Sweep `{meta.get('preset', '?')}` (`{command}`)."]
    lines += [f"{len(ok)} episodes finished, {len(failed)} failed; rebuilt from "
              f"`{log_path.name}` by `python -m evaluate report {out_dir}`."]
    lines += [compute_line(ok + failed), ""]
    for problem in meta.get("map_errors", []):
        lines.append(f"- map `{problem['map']}` did not load and was left out: "
                     f"{problem['error']}")
    for warning in warnings:
        lines.append(f"- warning: {warning}")
    if meta.get("map_errors") or warnings:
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
                  "", "Mean ± std [95 % CI] over seeds; T50 / T90 the time to 50 / 90 % "
                  "coverage, over the seeds that reached it; overlap the share of the known "
                  "area that more than one robot mapped.", ""]
        lines += coverage_table(groups)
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
                  "with its Table III, not to rely on.", ""]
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
        rows: dict[tuple[int, str], dict[str, str]] = {}
        for key, records in groups.items():
            if key[0] != map_label:
                continue
            saved = [r for r in records if r.get("map_file") and (out_dir / r["map_file"]).exists()]
            if saved:
                rows.setdefault((key[1], key[2]), {})[key[3]] = saved[0]["map_file"]
        if not rows:
            continue
        truth = truth_file(map_label)
        figure = f"maps_{slug(map_label)}.png"
        plots.merged_maps(out_dir, map_label, truth if (out_dir / truth).exists() else None,
                          [(f"{robots}R {coordination}", files)
                           for (robots, coordination), files in sorted(rows.items())],
                          [m for m in methods if any(m in f for f in rows.values())],
                          out_dir / figure)
        lines += [f"![merged maps, {map_label}]({figure})", ""]
    return lines
