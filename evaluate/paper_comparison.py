"""The report against the paper (Ahmed et al., MFI 2024): its claims, each with its verdict on a
sweep's numbers (``claims``), and its published figures beside the sweep's (``paper_comparison``;
the figures are in ``evaluate.paper_numbers``).

A claim "A covers more than B" holds in a setting when A's mean final coverage is higher; the
report says in how many settings, in how many of them the difference is significant
(p < 0.05), and in how many it is significantly reversed (B significantly ahead).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .paper_numbers import (
    PAPER_BASELINES,
    PAPER_NUMBERS,
    PAPER_REDUCTION,
    per_unk_usage,
    rad_usage,
)
from .records import (
    Key,
    management_records,
    mean_of,
    points_cut,
    pooled,
    setting_keys,
    values_of,
)
from .statistics import ALPHA, VERDICT_TEXT, can_be_significant, compare, smallest_p
from .tables import markdown_table


def baseline(groups: dict[Key, list[dict]], setting: tuple, paper_name: str) -> str | None:
    """The method that stands for the paper's baseline ``paper_name`` ("mags" or "frontier")
    in ``setting``: the first of ``PAPER_BASELINES[paper_name]`` the sweep ran there."""
    return next((m for m in PAPER_BASELINES[paper_name] if (*setting, m) in groups), None)


def baselines_present(groups: dict[Key, list[dict]]) -> list[str]:
    present = {k[-1] for k in groups}
    return [m for names in PAPER_BASELINES.values() for m in names if m in present]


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


def _covers_more(
    groups: dict[Key, list[dict]], pairs: Sequence[tuple[Key, Key]]
) -> tuple[int, list[dict[str, Any]], list[str]]:
    """Over (A, B) pairs of groups: (A higher, the comparisons, details)."""
    results, details = [], []
    for a, b in pairs:
        ca, cb = values_of(groups[a], "coverage"), values_of(groups[b], "coverage")
        result = compare(ca, cb)
        results.append(result)
        details.append(
            f"{100 * mean_of(groups, a, 'coverage'):.1f} vs "
            f"{100 * mean_of(groups, b, 'coverage'):.1f} % (p = {result['p']:.2g}, "
            f"{VERDICT_TEXT[result['verdict']]})"
        )
    return sum(r["better"] for r in results), results, details


def significance_note(groups: dict[Key, list[dict]]) -> list[str]:
    """What n allows: the smallest p of the seed counts compared, when it is >= 0.05."""
    counts = sorted(
        {
            (len(groups[(*s, a)]), len(groups[(*s, b)]))
            for s in setting_keys(groups)
            for a, b in itertools.combinations([k[-1] for k in groups if k[:-1] == s], 2)
        }
    )
    if not counts:
        return []
    blocked = [(n1, n2) for n1, n2 in counts if not can_be_significant(n1, n2)]
    if not blocked:
        return []
    which = ", ".join(
        f"{n1} vs {n2} seeds: smallest possible p = {smallest_p(n1, n2):.3g}" for n1, n2 in blocked
    )
    every = "no comparison in this sweep" if len(blocked) == len(counts) else "some comparisons"
    return [
        f"Significance is a two-sided Mann-Whitney U test over seeds, p < {ALPHA}. With n1 "
        "and n2 seeds the smallest p it can give is 2 / C(n1 + n2, n1) "
        f'({which}), so {every} can reach p < {ALPHA}: "not significant" there says '
        "nothing either way. Five seeds a side can reach p = "
        f"{smallest_p(5, 5):.3g}.",
        "",
    ]


def claims(groups: dict[Key, list[dict]]) -> list[str]:
    """The paper's claims, each with its verdict on this sweep's numbers."""
    settings = setting_keys(groups)
    lines = [*significance_note(groups)]

    def claim(text: str, pairs: list[tuple[Key, Key]], where: Callable[[Key], str]) -> None:
        wins, results, details = _covers_more(groups, pairs)
        detail = "; ".join(f"{where(a)}: {d}" for (a, _), d in zip(pairs, details, strict=True))
        verdict = _verdict(wins, len(pairs))
        suffix = ""
        if pairs:
            suffix = f" ({_tally(results)})"
            delta = np.mean(
                [mean_of(groups, a, "coverage") - mean_of(groups, b, "coverage") for a, b in pairs]
            )
            suffix += f"; mean difference over the settings {100 * delta:+.1f} pp"
        lines.append(
            f"- **{text}**: {verdict}{' here' if pairs else ''}{suffix}."
            + (f" {detail}." if detail else " (the sweep lacks the methods)")
        )

    for other in baselines_present(groups):
        claim(
            f"acslam covers more than {other}",
            [
                ((*s, "acslam"), (*s, other))
                for s in settings
                if (*s, "acslam") in groups and (*s, other) in groups
            ],
            _where,
        )
    claim(
        "async covers more than sync",
        [
            ((m, r, "async", v, meth), (m, r, "sync", v, meth))
            for (m, r, c, v, meth) in groups
            if c == "async" and (m, r, "sync", v, meth) in groups
        ],
        lambda k: _where(k).replace(f" {k[2]}", "", 1) + f" {k[4]}",
    )

    cuts, in_range, above = [], 0, 0
    for key, records in groups.items():
        cut = points_cut(management_records(records))
        if cut is None:
            continue
        in_range += PAPER_REDUCTION[0] <= cut <= PAPER_REDUCTION[1]
        above += cut > PAPER_REDUCTION[1]
        cuts.append(f"{_where(key)} {key[4]}: {100 * cut:.0f} %")
    lo, hi = (round(100 * v) for v in PAPER_REDUCTION)
    beyond = (
        f" (above {hi} % in {above}, below {lo} % in {len(cuts) - in_range - above})"
        if len(cuts) > in_range
        else ""
    )
    lines.append(
        f"- **management cuts points by {lo}-{hi} %**: "
        f"{_verdict(in_range, len(cuts))}{' here' if cuts else ''}{beyond}"
        + (f". {'; '.join(cuts)}." if cuts else " (no acslam episodes).")
    )

    for other in baselines_present(groups):
        pairs = [
            ((*s, "acslam"), (*s, other))
            for s in settings
            if (*s, "acslam") in groups and (*s, other) in groups
        ]
        if not pairs:
            continue
        parts = []
        for name, label, higher in (
            ("ssim", "higher SSIM", True),
            ("rmse", "lower RMSE", False),
            ("alignment_error_m", "lower AE", False),
        ):
            results = [
                compare(values_of(groups[a], name), values_of(groups[b], name), higher)
                for a, b in pairs
            ]
            better = sum(r["better"] for r in results)
            parts.append(f"{label} in {better} of {len(pairs)} ({_tally(results)})")
        lines.append(
            f"- **acslam maps better than {other}** (the paper's Table III text: "
            f"lower RMSE and AE, higher SSIM): {'; '.join(parts)}."
        )

    # The paper's two baselines as it ran them, where the sweep has them.
    pairs = [
        ((*s, f), (*s, m))
        for s in settings
        if (f := baseline(groups, s, "frontier")) and (m := baseline(groups, s, "mags"))
    ]
    names = sorted({f"{f[-1]} vs {m[-1]}" for f, m in pairs})
    wins, results, _ = _covers_more(groups, pairs)
    worse = sum(
        mean_of(groups, f, "ssim") < mean_of(groups, m, "ssim")
        and mean_of(groups, f, "rmse") > mean_of(groups, m, "rmse")
        and (mean_of(groups, f, "alignment_error_m") > mean_of(groups, m, "alignment_error_m"))
        for f, m in pairs
    )
    details = "; ".join(
        f"{_where(f)}: coverage {100 * mean_of(groups, f, 'coverage'):.1f} vs "
        f"{100 * mean_of(groups, m, 'coverage'):.1f} %, SSIM {mean_of(groups, f, 'ssim'):.3f} vs "
        f"{mean_of(groups, m, 'ssim'):.3f}, RMSE {mean_of(groups, f, 'rmse'):.3f} vs "
        f"{mean_of(groups, m, 'rmse'):.3f}, AE {mean_of(groups, f, 'alignment_error_m'):.3f} vs "
        f"{mean_of(groups, m, 'alignment_error_m'):.3f} m"
        for f, m in pairs
    )
    lines.append(
        f"- **frontier covers more than mags** ({', '.join(names) or 'none ran'}): "
        f"{_verdict(wins, len(pairs))}"
        f"{' here' if pairs else ''}"
        + (f" ({_tally(results)})" if pairs else "")
        + f"; **with worse map quality** (lower SSIM, higher RMSE and AE): "
        f"{_verdict(worse, len(pairs))}{' here' if pairs else ''}."
        + (f" {details}." if details else "")
    )
    return [*lines, ""]


# ------------------------------------------------------------------- against the paper
def _paper_rows(
    groups: dict[Key, list[dict]], label: str, variant: str, paper: dict[str, Any]
) -> list[list[str]]:
    """The comparison rows of one map (and variant of the settings)."""
    rows: list[list[str]] = []
    name = f"{label} ({paper['name']})" + (f" [{variant}]" if variant else "")
    settings = [s for s in setting_keys(groups) if s[0] == label and s[3] == variant]

    def share_text(shares: Sequence[float]) -> str:
        return " / ".join(f"{v:.1f}" for v in shares) + " %"

    # acslam against the paper's two baselines, each as it ran them where the sweep has it.
    trios = [
        (s, (baseline(groups, s, "mags"), baseline(groups, s, "frontier")))
        for s in settings
        if (*s, "acslam") in groups
    ]
    trios = [(s, pair) for s, pair in trios if all(pair)]
    used = " and ".join(sorted({" and ".join(pair) for _, pair in trios})) or "mags and frontier"

    def gain(s: tuple, pair: tuple[str, str], measure: str) -> float:
        return 100 * (
            mean_of(groups, (*s, "acslam"), measure)
            - np.mean([mean_of(groups, (*s, m), measure) for m in pair])
        )

    gains = [gain(s, pair, "coverage") for s, pair in trios]
    if gains:
        rows.append(
            [
                name,
                f"acslam coverage - mean of {used}, mean over {len(gains)} settings [pp]",
                f"{paper['coverage_gain_pp']:+.1f}",
                f"{np.mean(gains):+.1f}",
            ]
        )
    paper_gains = [g for s, pair in trios if math.isfinite(g := gain(s, pair, "coverage_paper"))]
    if paper_gains:
        rows.append(
            [
                name,
                "the same, by the paper script's coverage (coverage_paper), mean "
                f"over {len(paper_gains)} settings [pp]",
                f"{paper['coverage_gain_pp']:+.1f}",
                f"{np.mean(paper_gains):+.1f}",
            ]
        )
    for other, paper_gain in paper.get("gain_3r_pp", {}).items():
        setting = (label, 3, "async", variant)
        method = baseline(groups, setting, other)
        if (*setting, "acslam") in groups and method:
            here = 100 * (
                mean_of(groups, (*setting, "acslam"), "coverage")
                - mean_of(groups, (*setting, method), "coverage")
            )
            rows.append(
                [
                    name,
                    f"acslam coverage - {method}, 3R async (Fig. 4) [pp]",
                    f"{paper_gain:+.1f}",
                    f"{here:+.1f}",
                ]
            )
    cuts = [
        100 * cut
        for s in settings
        if (cut := points_cut(management_records(groups.get((*s, "acslam"), [])))) is not None
    ]
    if cuts:
        rows.append(
            [
                name,
                f"frontier points cut by management, range over {len(cuts)} settings",
                f"{min(paper['points_cut']):.0f}-{max(paper['points_cut']):.0f} %",
                f"{min(cuts):.0f}-{max(cuts):.0f} %",
            ]
        )
    managed = management_records(groups.get((label, 3, "async", variant, "acslam"), []))
    if managed:
        per_unk = per_unk_usage(pooled(managed, "per_unk")).values()
        rad = rad_usage(pooled(managed, "rad_m")).values()
        rows.append(
            [
                name,
                "PER_UNK usage 60 / 50 / <= 40 %, 3R async (Table I)",
                share_text(paper["per_unk_usage"]),
                share_text([100 * v for v in per_unk]),
            ]
        )
        rows.append(
            [
                name,
                "RAD usage 1.00 / 1.25 / >= 1.50 m, 3R async (Table II)",
                share_text(paper["rad_usage"]),
                share_text([100 * v for v in rad]),
            ]
        )
    for paper_method, (ssim_value, rmse_value) in paper["quality"].items():
        setting = (label, 3, "async", variant)
        method = (
            paper_method
            if paper_method not in PAPER_BASELINES
            else baseline(groups, setting, paper_method)
        )
        key = (*setting, method)
        if key not in groups:
            continue
        rows.append(
            [
                name,
                f"{method} SSIM / RMSE (paper_compat, / 10), 3R async (Table III)",
                f"{ssim_value:.2f} / {rmse_value:.2f}",
                f"{mean_of(groups, key, 'ssim_paper_compat'):.2f} / "
                f"{mean_of(groups, key, 'rmse_paper_compat') / 10:.2f}",
            ]
        )
        if math.isfinite(mean_of(groups, key, "ssim_paper_compat_cropped")):
            rows.append(
                [
                    name,
                    f"{method} SSIM / RMSE (paper_compat, cropped to the known "
                    "box, / 10), 3R async (Table III)",
                    f"{ssim_value:.2f} / {rmse_value:.2f}",
                    f"{mean_of(groups, key, 'ssim_paper_compat_cropped'):.2f} / "
                    f"{mean_of(groups, key, 'rmse_paper_compat_cropped') / 10:.2f}",
                ]
            )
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
    envs = [
        r["settings"]["env"]
        for records in groups.values()
        for r in records
        if (r.get("settings") or {}).get("env")
    ]
    detectors = sorted({d for env in envs for d in env["frontier_detectors"]})
    caps = sorted({env["max_candidates"] for env in envs})
    lists = (
        f" This sweep's candidate lists come from the {', '.join(detectors)} detector(s) "
        f"and hold at most {', '.join(map(str, caps))} points (`max_candidates`); the "
        "paper's came from its OpenCV and RRT detectors with no cap stated, so they can be "
        "longer: a longer list raises RAD more often and lowers PER_UNK less often."
        if envs
        else ""
    )
    return [
        "## Against the paper's published figures",
        "",
        "Means of this sweep beside the figures of the paper's section IV "
        f"(`evaluate/paper_numbers.py` says where each comes from).{lists}",
        "",
        *markdown_table(["map", "figure", "paper", "here"], rows),
    ]
