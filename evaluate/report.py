"""The report of a sweep, rebuilt from ``OUT/episodes.jsonl`` (and the PNGs under
``OUT/map_images``): ``OUT/report.md`` with the figures of ``evaluate.plots`` beside it.

Its parts: the header (what ran, what it cost), the paper's claims and figures
(``evaluate.paper_comparison``), the tables (``evaluate.tables``) over the rows of
``evaluate.records`` with the statistics of ``evaluate.statistics``, the calibration against the
public runs (``evaluate.calibration``), and the figures.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from . import plots
from .episode import FINAL_METRICS
from .jobs import IDENTITY_OPTIONS, describe_values
from .paper_comparison import claims, paper_comparison
from .records import Key, group, load, method_order
from .store import EpisodeLog, slug, truth_file
from .tables import (
    calibration_table,
    coverage_table,
    learned_vs_best_table,
    management_tables,
    mann_whitney_table,
    map_quality_table,
    markdown_table,
    paper_coverage_table,
    time_breakdown_table,
)


# ------------------------------------------------------------------------------ report
def build_report(out_dir: Path) -> Path:
    """Write ``out_dir/report.md`` and its figures from the folder's records; returns the path.

    Raises:
        FileNotFoundError: the folder has no ``episodes.jsonl``.
    """
    out_dir = Path(out_dir)
    log_path = EpisodeLog(out_dir).path
    if not log_path.exists():
        raise FileNotFoundError(
            f"no {log_path.name} in {out_dir}: run a sweep into it first "
            "(python -m evaluate --out DIR)"
        )
    ok, failed, warnings, meta = load(out_dir)
    groups = group(ok)
    methods = method_order([k[-1] for k in groups])
    lines = ["# Evaluation report", "", *what_ran(meta, ok + failed, groups)]
    lines += [
        f"{len(ok)} episodes finished, {len(failed)} failed; rebuilt from "
        f"`{log_path.name}` by `python -m evaluate report {out_dir}`."
    ]
    lines += [compute_line(ok + failed), ""]
    map_errors = [e for sweep in _sweeps(meta) for e in sweep.get("map_errors", [])]
    for problem in map_errors:
        lines.append(f"- map `{problem['map']}` did not load and was left out: {problem['error']}")
    for warning in warnings:
        lines.append(f"- warning: {warning}")
    if map_errors or warnings:
        lines.append("")

    if groups:
        lines += ["## Claims of the paper, on these numbers", "", *claims(groups)]
        lines += paper_comparison(groups)
        learned = learned_vs_best_table(groups)
        if learned:
            lines += ["## Learned coordinators against the best scripted method", "", *learned]
        plots.coverage_over_time(groups, methods, out_dir / "coverage_over_time.png")
        plots.final_coverage(groups, methods, out_dir / "final_coverage.png")
        lines += [
            "## Coverage",
            "",
            "Coverage over time (mean ± std over seeds; solid async, dashed sync), as the "
            "paper's Figs. 3 and 4:",
            "",
            "![coverage over time](coverage_over_time.png)",
            "",
            "Final coverage (Fig. 3):",
            "",
            "![final coverage](final_coverage.png)",
            "",
            "Mean ± std [95 % bootstrap interval of the mean] over seeds (with few "
            "seeds the interval is narrow: it cannot reach beyond the seeds' own "
            "values); T50 / T90 the time to 50 / 90 % coverage, over the seeds that "
            "reached it; overlap the share of the known area that more than one robot "
            "mapped.",
            "",
        ]
        lines += coverage_table(groups)
        lines += paper_coverage_table(groups)
        lines += [
            "Mann-Whitney U tests of final coverage, each pair of methods per setting:",
            "",
            *mann_whitney_table(groups),
        ]
        lines += ["## Frontier management", "", *management_tables(groups)]
        if plots.frontier_points(groups, out_dir / "frontier_points.png"):
            lines += ["![frontier points](frontier_points.png)", ""]
        lines += _calibration(out_dir, groups)
        lines += [
            "## Map quality (Table III)",
            "",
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
            "whole world-frame map. [–]: no unit.",
            "",
        ]
        lines += map_quality_table(groups)
        lines += _map_figures(out_dir, groups, methods)
    if failed:
        lines += ["## Failed episodes", ""]
        lines += markdown_table(
            ["map", "robots", "coord.", "method", "seed", "error"],
            [
                [
                    str(r["job"]["map_label"]),
                    str(r["job"]["robots"]),
                    r["job"]["coordination"],
                    r["job"]["method"],
                    str(r["job"]["seed"]),
                    str(r.get("error", "")).replace("|", "/").replace("\n", " "),
                ]
                for r in failed
            ],
        )
    lines += ["## Measures", "", *[f"- `{k}`: {v}" for k, v in FINAL_METRICS.items()], ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path


def _calibration(out_dir: Path, groups: dict[Key, list[dict]]) -> list[str]:
    """The "Calibration" section: the figures of ``evaluate.calibration`` beside the public
    runs, and the robots' time breakdown with its figure; empty when no record holds them."""
    table = calibration_table(groups)
    breakdown = time_breakdown_table(groups)
    if not table and not breakdown:
        return []
    lines = ["## Calibration", ""]
    if table:
        lines += [
            "The figures of the public runs of the paper's ROS system "
            '(`shared/reference/ahmed2024-real-system.md`, "Observed behaviour of the real '
            'runs"; Willow Garage, per 1000 s of wall clock), computed per 1000 s of simulated '
            "time for each episode: mean (lowest-highest) over the episodes. Distance: the "
            "mean over a team's robots; requests: the team's requests that used the server "
            "(timed-out merges included); rounds (sync): the decisions at which some robot's "
            "request used the server, from the management records; points before / after "
            "management: each episode's median over those requests; merge timeouts: their "
            "share of the requests. At the head of each Willow Garage setting, the public "
            "runs' ranges (sync runs count rounds, not requests); *vs public runs* says "
            "whether each mean is in, above or below its range (within half a unit of the "
            "range's ends counts as in: the reference gives whole numbers).",
            "",
            *table,
        ]
    if breakdown:
        plots.time_breakdown(groups, out_dir / "time_breakdown.png")
        lines += [
            "The robots' time by activity (`robots.activity_s`), mean share over the episodes [%]:",
            "",
            *breakdown,
            "![time breakdown](time_breakdown.png)",
            "",
        ]
    return lines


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
        plots.merged_maps(
            out_dir,
            map_label,
            truth if (out_dir / truth).exists() else None,
            [
                (f"{robots}R {coordination}" + (f" [{variant}]" if variant else ""), files)
                for (robots, coordination, variant), files in sorted(rows.items())
            ],
            [m for m in methods if any(m in f for f in rows.values())],
            out_dir / figure,
        )
        lines += [f"![merged maps, {map_label}]({figure})", ""]
    return lines


# ------------------------------------------------------------------------------ header
def _sweeps(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The sweeps ``sweep.json`` records (format 2), or the one a format-1 file describes."""
    if isinstance(meta.get("sweeps"), list):
        return [s for s in meta["sweeps"] if isinstance(s, dict)]
    return [meta] if meta else []


def what_ran(
    meta: dict[str, Any], records: Sequence[dict], groups: dict[Key, list[dict]]
) -> list[str]:
    """The header: each sweep's actual options, where they came from, its command; the code
    versions that ran the episodes."""
    lines = []
    sweeps = _sweeps(meta)
    if len(sweeps) > 1:
        lines += [
            f"This folder holds {len(sweeps)} sweeps (run into it with `--append`); "
            "the tables keep their episodes apart by every setting that differs.",
            "",
        ]
    for sweep in sweeps:
        identity = sweep.get("identity")
        command = " ".join(["python -m evaluate", *sweep.get("argv", [])])
        if identity is None:
            source = sweep.get("note", "a sweep that recorded no identity")
            lines.append(
                f"- {source[0].upper()}{source[1:]} ({sweep.get('episodes', '?')} "
                "episodes" + (f"; `{command}`)." if sweep.get("argv") else ").")
            )
            continue
        options = "; ".join(
            f"{flag.lstrip('-')} {describe_values(name, identity[name])}"
            for name, flag in IDENTITY_OPTIONS.items()
            if name in identity
        )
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
        lines.append(
            f"- Sweep ({source}): {options}."
            + (f" Command: `{command}`." if "argv" in sweep else "")
        )
    versions = Counter(
        (r.get("settings") or {}).get("code_version", "not recorded") for r in records
    )
    if versions:
        lines.append(
            "- Code: " + "; ".join(f"{v} ({n} episodes)" for v, n in sorted(versions.items())) + "."
        )
    declared = sorted(
        {
            (r["job"]["method"], name, json.dumps(value))
            for r in records
            for name, value in ((r.get("settings") or {}).get("method_env") or {}).items()
        }
    )
    if declared:
        lines.append(
            "- Env settings the methods declare and ran with (not set by the sweep): "
            + "; ".join(f"{method} `{name}={value}`" for method, name, value in declared)
            + "."
        )
    varies = sorted({k[3] for k in groups if k[3]})
    if varies:
        lines.append(
            "- Settings that differ between the episodes, kept apart in every table: "
            + "; ".join(f"`{v}`" for v in varies)
            + "."
        )
    return [*lines, ""] if lines else []


# ------------------------------------------------------------------------------ cost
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
    return (
        f"Compute: {duration_text(sum(walls))} of worker time ({np.median(walls):.0f} s "
        f"median, {min(walls):.0f}-{max(walls):.0f} s per episode) in "
        f"{len(processes)} worker processes; {duration_text(busy_time_s(intervals))} of "
        "wall time while episodes ran."
    )


def duration_text(seconds: float) -> str:
    """A duration in the unit that reads best: ``42 s``, ``12.5 min``, ``3.20 h``."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.2f} h"
