"""The report's tables, in Markdown: coverage (Fig. 3), coverage by the paper script's measure,
map quality (Table III), frontier management (Fig. 5, Tables I and II), the Mann-Whitney
tests of final coverage, and the calibration figures beside the public runs with the robots'
time breakdown (``evaluate.calibration``); one row per setting and method
(``evaluate.records.group``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from . import calibration
from .paper_numbers import per_unk_usage, rad_usage
from .records import (
    Key,
    count_timed_out,
    management_records,
    method_order,
    points_cut,
    pooled,
    setting_keys,
    values_of,
)
from .statistics import (
    ALPHA,
    compare,
    finite,
    mann_whitney,
    smallest_p,
    summary,
    value_range,
)

# Simulated times [s] of the paper-coverage table: the paper's 20 minutes, and half of them.
PAPER_COVERAGE_TIMES_S = (600.0, 1200.0)


def summary_text(s: dict[str, float], scale: float = 1.0, digits: int = 2, ci: bool = True) -> str:
    """``statistics.summary`` in a cell: "mean ± std [ci_low, ci_high]" times ``scale``."""
    if s["n"] == 0:
        return "–"
    text = f"{scale * s['mean']:.{digits}f}"
    if s["n"] > 1:
        text += f" ± {scale * s['std']:.{digits}f}"
        if ci:
            text += f" [{scale * s['ci_low']:.{digits}f}, {scale * s['ci_high']:.{digits}f}]"
    return text


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return [*lines, ""]


def setting_head(groups: dict[Key, list[dict]]) -> list[str]:
    """The setting's columns: a "settings" column only when some settings differ."""
    varies = any(k[3] for k in groups)
    return ["map", "robots", "coord.", *(["settings"] if varies else []), "method"]


def setting_cells(key: Key, groups: dict[Key, list[dict]]) -> list[str]:
    varies = any(k[3] for k in groups)
    return [key[0], str(key[1]), key[2], *([key[3] or "–"] if varies else []), key[4]]


def _cells(records: Sequence[dict], columns: Sequence[tuple]) -> list[str]:
    """One formatted summary per (metric, scale, digits, with CI) column."""
    return [
        summary_text(summary(values_of(records, name), value_range(name), ci), scale, digits, ci)
        for name, scale, digits, ci in columns
    ]


COVERAGE_COLUMNS = (
    ("coverage", 100, 1, True),
    ("t50_s", 1, 0, False),
    ("t90_s", 1, 0, False),
    ("distance_m", 1, 0, False),
    ("overlap_share", 100, 1, False),
    ("team_ate_m", 1, 3, False),
    ("loop_closures", 1, 1, False),
    ("requests", 1, 1, False),
    ("merge_timeouts", 1, 1, False),
    ("points_evaluated", 1, 0, False),
)
QUALITY_COLUMNS = (
    ("ssim", 1, 3, True),
    ("rmse", 1, 3, True),
    ("alignment_error_m", 1, 3, True),
    ("acceptance_index", 1, 3, False),
    ("ssim_paper_compat", 1, 2, False),
    ("rmse_paper_compat", 0.1, 2, False),  # / 10, as the script prints it
    ("alignment_error_paper_compat", 1, 0, False),
    ("ssim_paper_compat_cropped", 1, 2, False),
    ("rmse_paper_compat_cropped", 0.1, 2, False),
)


def coverage_table(groups: dict[Key, list[dict]]) -> list[str]:
    header = [
        *setting_head(groups),
        "n [seeds]",
        "coverage [%]",
        "T50 [s]",
        "T90 [s]",
        "distance [m]",
        "overlap [%]",
        "team ATE [m]",
        "loop closures [count]",
        "requests [count]",
        "merge timeouts [count]",
        "points evaluated [count]",
        "T90 reached [seeds]",
    ]
    rows = []
    for key, records in groups.items():
        reached = sum(v is not None for v in values_of(records, "t90_s"))
        rows.append(
            [
                *setting_cells(key, groups),
                str(len(records)),
                *_cells(records, COVERAGE_COLUMNS),
                f"{reached}/{len(records)}",
            ]
        )
    return markdown_table(header, rows)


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
        cells = [*setting_cells(key, groups), str(len(records))]
        for time_s in PAPER_COVERAGE_TIMES_S:
            for name in ("coverage", "coverage_paper"):
                values = [series_at(r, name, time_s) for r in records]
                cells.append(
                    summary_text(summary(values, value_range(name), ci=False), 100, 1, False)
                )
        cells += _cells(records, (("coverage", 100, 1, False), ("coverage_paper", 100, 1, False)))
        rows.append(cells)
    if not rows:
        return []
    header = [*setting_head(groups), "n [seeds]"]
    for time_s in PAPER_COVERAGE_TIMES_S:
        header += [f"coverage at {time_s:g} s [%]", f"paper coverage at {time_s:g} s [%]"]
    header += ["coverage at the end [%]", "paper coverage at the end [%]"]
    return [
        "Coverage as the paper's plot script computes it (`coverage_paper`: the free and "
        "occupied area of the merged map over a fixed area of the world, 2071.95 m² for "
        "Willow Garage and 1243.37 m² for the hospital; "
        "`acslam_env.world.PAPER_AREAS_M2`), beside this package's (the share of the "
        "reachable free area the merged map marks free), mean ± std over seeds; '–' where "
        "the episodes ran shorter. The paper's counts walls and any cell the merged map "
        "knows beyond the fixed area, so it is not clipped and can exceed 100 %.",
        "",
        *markdown_table(header, rows),
    ]


def map_quality_table(groups: dict[Key, list[dict]]) -> list[str]:
    header = [
        *setting_head(groups),
        "SSIM [–]",
        "RMSE [occupancy, 0-1]",
        "AE [m]",
        "acceptance index [–]",
        "SSIM (paper_compat) [–]",
        "RMSE (paper_compat) / 10 [grey levels / 10]",
        "AE (paper_compat) [grey-level sum, paper script units]",
        "SSIM (paper_compat, cropped) [–]",
        "RMSE (paper_compat, cropped) / 10 [grey levels / 10]",
    ]
    rows = [
        [*setting_cells(key, groups), *_cells(records, QUALITY_COLUMNS)]
        for key, records in groups.items()
    ]
    return markdown_table(header, rows)


def management_tables(groups: dict[Key, list[dict]]) -> list[str]:
    """Points before / after and their cut, PER_UNK usage (Table I), RAD usage (Table II)."""
    points, per_unk, rad, per_unk_answered, rad_answered = [], [], [], [], []
    timed_out = 0
    for key, records in groups.items():
        managed = management_records(records)
        if not managed:
            continue
        before, after = pooled(managed, "points_before"), pooled(managed, "points_after")
        share = points_cut(managed)
        cut = "–" if share is None else f"{100 * share:.0f} %"
        points.append(
            [
                *setting_cells(key, groups),
                str(len(before)),
                str(count_timed_out(managed)),
                summary_text(summary(before, ci=False), digits=1, ci=False),
                summary_text(summary(after, ci=False), digits=1, ci=False),
                cut,
            ]
        )
        timed_out += count_timed_out(managed)
        for rows, answered in ((per_unk, False), (per_unk_answered, True)):
            shares = per_unk_usage(pooled(managed, "per_unk", answered)).values()
            rows.append([*setting_cells(key, groups), *(f"{100 * s:.1f} %" for s in shares)])
        for rows, answered in ((rad, False), (rad_answered, True)):
            shares = rad_usage(pooled(managed, "rad_m", answered)).values()
            rows.append([*setting_cells(key, groups), *(f"{100 * s:.1f} %" for s in shares)])
    if not points:
        return ["No method in this sweep records frontier management (run `acslam`).", ""]
    head = setting_head(groups)
    per_unk_head, rad_head = (
        [*head, "60 %", "50 %", "≤ 40 %"],
        [*head, "1.00 m", "1.25 m", "≥ 1.50 m"],
    )
    lines = [
        "Frontier points per request (Fig. 5); timed out: requests whose merge-points call "
        "timed out (``merge_timeout_share``), logged with PER_UNK = RAD = 0 as the real "
        "runs log them:",
        "",
        *markdown_table(
            [
                *head,
                "requests [count]",
                "timed out [count]",
                "before [points]",
                "after [points]",
                "cut [%]",
            ],
            points,
        ),
        "PER_UNK usage, share of requests by the PER_UNK they ended at (Table I):",
        "",
        *markdown_table(per_unk_head, per_unk),
        "RAD usage, share of requests by the RAD they ended at (Table II):",
        "",
        *markdown_table(rad_head, rad),
    ]
    if timed_out:
        lines += [
            "Tables I and II without the timed-out requests:",
            "",
            *markdown_table(per_unk_head, per_unk_answered),
            *markdown_table(rad_head, rad_answered),
        ]
    return lines


def mann_whitney_table(groups: dict[Key, list[dict]]) -> list[str]:
    rows = []
    for setting in setting_keys(groups):
        methods = method_order([k[-1] for k in groups if k[:-1] == setting])
        for a, b in itertools.combinations(methods, 2):
            ca = finite(values_of(groups[(*setting, a)], "coverage"))
            cb = finite(values_of(groups[(*setting, b)], "coverage"))
            u, p = mann_whitney(ca, cb)
            result = compare(ca, cb)
            significant = {
                "significant": "yes",
                "reversed": "yes",
                "too few": "cannot (too few seeds)",
            }.get(result["verdict"], "no")
            rows.append(
                [
                    *setting_cells((*setting, ""), groups)[:-1],
                    f"{a} vs {b}",
                    f"{len(ca)} vs {len(cb)}",
                    f"{100 * result['diff']:+.1f}",
                    f"{u:.1f}",
                    f"{p:.3g}",
                    f"{smallest_p(len(ca), len(cb)):.3g}",
                    significant,
                ]
            )
    if not rows:
        return ["Only one method per setting: no pair to test.", ""]
    return markdown_table(
        [
            *setting_head(groups)[:-1],
            "pair",
            "n [seeds]",
            "Δ mean coverage [pp]",
            "U [pairs]",
            "p [–]",
            "smallest possible p [–]",
            f"p < {ALPHA}",
        ],
        rows,
    )


# ------------------------------------------------------------ learned vs best scripted
# Issue 29's goal: a learned coordinator covers at least this much more than the best scripted
# method of its setting at ``BEST_BASELINE_TIME_S``, significantly, with maps no worse.
LEARNED_GOAL_PP = 5.0
BEST_BASELINE_TIME_S = 600.0


def is_learned(method: str) -> bool:
    """A trained coordinator (``rl``, ``rl:PATH``), as opposed to a scripted one."""
    return method == "rl" or method.startswith("rl:")


def coverage_at(records: Sequence[dict], time_s: float) -> list[float]:
    """Each episode's coverage at ``time_s`` [s] (``series_at``), the unrecorded left out."""
    return finite([series_at(r, "coverage", time_s) for r in records])


def best_scripted(
    groups: dict[Key, list[dict]], setting: tuple, time_s: float = BEST_BASELINE_TIME_S
) -> str | None:
    """The scripted method of ``setting`` with the highest mean coverage at ``time_s`` [s] (the
    paper's order breaks ties); None when the setting has none recorded at that time."""
    scored = []
    methods = [k[-1] for k in groups if k[:-1] == setting and not is_learned(k[-1])]
    for method in method_order(methods):
        values = coverage_at(groups[(*setting, method)], time_s)
        if values:
            scored.append((float(np.mean(values)), method))
    return max(scored, key=lambda s: s[0])[1] if scored else None


def learned_vs_best_table(
    groups: dict[Key, list[dict]], time_s: float = BEST_BASELINE_TIME_S
) -> list[str]:
    """Each learned coordinator against the best scripted method of its setting (chosen by
    mean coverage at ``time_s`` [s]): coverage at ``time_s`` and at the end, SSIM and AE at the
    end, each difference with its two-sided Mann-Whitney p; [] when no setting has both."""
    rows = []
    for setting in setting_keys(groups):
        best = best_scripted(groups, setting, time_s)
        if best is None:
            continue
        base = groups[(*setting, best)]
        base_t = coverage_at(base, time_s)
        for method in sorted(k[-1] for k in groups if k[:-1] == setting and is_learned(k[-1])):
            mine = groups[(*setting, method)]
            mine_t = coverage_at(mine, time_s)
            at_t = compare(mine_t, base_t)
            end = compare(values_of(mine, "coverage"), values_of(base, "coverage"))
            ssim = compare(values_of(mine, "ssim"), values_of(base, "ssim"))
            ae = compare(
                values_of(mine, "alignment_error_m"),
                values_of(base, "alignment_error_m"),
                higher_is_better=False,
            )
            maps_no_worse = ssim["verdict"] != "reversed" and ae["verdict"] != "reversed"
            goal = (
                at_t["verdict"] == "significant"
                and 100 * at_t["diff"] >= LEARNED_GOAL_PP
                and maps_no_worse
            )
            rows.append(
                [
                    *setting_cells((*setting, ""), groups)[:-1],
                    method,
                    best,
                    f"{len(mine_t)} vs {len(base_t)}",
                    summary_text(summary(mine_t, (0, 1), ci=False), 100, 1, False),
                    summary_text(summary(base_t, (0, 1), ci=False), 100, 1, False),
                    f"{100 * at_t['diff']:+.1f}, {at_t['p']:.2g}",
                    f"{100 * end['diff']:+.1f}, {end['p']:.2g}",
                    f"{ssim['diff']:+.3f}, {ssim['p']:.2g}",
                    f"{ae['diff']:+.3f}, {ae['p']:.2g}",
                    "yes" if goal else "no",
                ]
            )
    if not rows:
        return []
    return [
        f"Each learned coordinator against the best scripted method of its setting (the highest "
        f"mean coverage at {time_s:g} s), mean ± std over seeds; Δ learned − best, with the "
        f"two-sided Mann-Whitney p. The goal (issue 29): at least +{LEARNED_GOAL_PP:g} pp at "
        f"{time_s:g} s with p < {ALPHA}, and neither SSIM nor AE significantly worse.",
        "",
        *markdown_table(
            [
                *setting_head(groups)[:-1],
                "learned",
                "best scripted",
                "n [seeds]",
                f"learned, coverage at {time_s:g} s [%]",
                f"best, coverage at {time_s:g} s [%]",
                f"Δ at {time_s:g} s [pp], p",
                "Δ at the end [pp], p",
                "Δ SSIM [–], p",
                "Δ AE [m], p",
                "goal met",
            ],
            rows,
        ),
    ]


# ------------------------------------------------------------------------ calibration
CALIBRATION_COLUMNS = (
    # (figure, header, digits)
    ("distance_per_robot_m", "distance per robot [m / 1000 s]", 1),
    ("requests", "requests, team [/ 1000 s]", 1),
    ("rounds", "rounds, sync [/ 1000 s]", 1),
    ("points_before", "points before [median]", 1),
    ("points_after", "points after [median]", 1),
    ("merge_timeouts_pct", "merge timeouts [% of requests]", 1),
)
# Short names of the figures in the "vs public runs" column.
VERDICT_NAMES = {
    "distance_per_robot_m": "distance",
    "requests": "requests",
    "rounds": "rounds",
    "points_before": "before",
    "points_after": "after",
    "merge_timeouts_pct": "timeouts",
}


def _spread_text(s: calibration.Spread | None, digits: int) -> str:
    """A spread as "mean (lowest-highest)" over the episodes, the mean alone for one."""
    if s is None:
        return "–"
    text = f"{s.mean:.{digits}f}"
    return text if s.n == 1 else f"{text} ({s.lo:.{digits}f}-{s.hi:.{digits}f})"


def _range_text(public: tuple[float, float]) -> str:
    lo, hi = public
    return f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}"


def _public_row(key: Key, groups: dict[Key, list[dict]], public: dict) -> list[str]:
    """The public runs' ranges, in the columns of ``calibration_table``."""
    runs = calibration.PUBLIC_RUN_COUNTS[key[1], key[2]]
    mean = calibration.PUBLIC_DISTANCE_MEANS.get((key[1], key[2]))
    cells = []
    for name, _, _ in CALIBRATION_COLUMNS:
        text = _range_text(public[name]) if name in public else "–"
        if name == "distance_per_robot_m" and mean is not None:
            text += f" (mean {mean:g})"
        cells.append(text)
    setting = [*setting_cells(key, groups)[:3], *(["–"] if any(k[3] for k in groups) else [])]
    count = f"{runs} run" + ("s" if runs > 1 else "")
    return [*setting, "public runs", "ROS system", count, *cells, ""]


def calibration_table(groups: dict[Key, list[dict]]) -> list[str]:
    """A row of calibration figures per setting and method whose records hold them; at the
    head of each Willow Garage setting the public runs' ranges, and on each row whether each
    figure's mean is in, above or below its range. Empty when no record holds the figures."""
    rows, shown = [], set()
    for key, records in groups.items():
        values = calibration.figures(records)
        if values is None:
            continue
        rated = [r for r in records if calibration.has_rates(r)]
        public = calibration.public_runs(key[0], key[1], key[2])
        verdicts = "–"
        if public:
            if key[:4] not in shown:
                shown.add(key[:4])
                rows.append(_public_row(key, groups, public))
            verdicts = ", ".join(
                f"{VERDICT_NAMES[name]} {calibration.compare(value.mean, public[name])}"
                for name, value in values.items()
                if name in public and value is not None
            )
        rows.append(
            [
                *setting_cells(key, groups),
                ", ".join(sorted({calibration.profile_of(r) for r in rated})),
                str(len(rated)),
                *(_spread_text(values[name], digits) for name, _, digits in CALIBRATION_COLUMNS),
                verdicts,
            ]
        )
    if not rows:
        return []
    return markdown_table(
        [
            *setting_head(groups),
            "profile",
            "n [episodes]",
            *(header for _, header, _ in CALIBRATION_COLUMNS),
            "vs public runs",
        ],
        rows,
    )


def time_breakdown_table(groups: dict[Key, list[dict]]) -> list[str]:
    """The mean share of the robots' time in each activity [%], a row per setting whose
    records hold the breakdown; empty when none does."""
    shares = {key: calibration.activity_shares(records) for key, records in groups.items()}
    shares = {key: s for key, s in shares.items() if s is not None}
    if not shares:
        return []
    names = list(dict.fromkeys(name for s in shares.values() for name in s))
    rows = [
        [
            *setting_cells(key, groups),
            str(sum(calibration.has_breakdown(r) for r in groups[key])),
            *(f"{100 * s.get(name, 0.0):.1f}" for name in names),
        ]
        for key, s in shares.items()
    ]
    return markdown_table(
        [*setting_head(groups), "n [episodes]", *(f"{n} [%]" for n in names)], rows
    )
