"""The report's figures (matplotlib, Agg backend), each from records of ``episodes.jsonl``.

- ``coverage_over_time``: coverage against simulated time per method and coordination, mean
  with a ±1 std band over seeds, a row of panels per map and a column per robot count (the
  paper's Figs. 3, 4).
- ``final_coverage``: final coverage per method and setting, mean ± std (Fig. 3).
- ``frontier_points``: box plots of frontier points per request before and after management
  (Fig. 5).
- ``merged_maps``: the final merged maps of the first seed, a row per setting and a column per
  method, beside the ground truth, one figure per map (Figs. 2, 7).
- ``time_breakdown``: the robots' time by activity, a stacked bar of shares per setting and
  method (``evaluate.calibration.activity_shares``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .calibration import activity_shares

SERIES_STEP_S = 10.0  # the common time grid the seeds' series are averaged on
LINESTYLES = {"async": "-", "sync": "--"}


def _pyplot():
    try:
        import matplotlib
    except ImportError as err:
        raise ImportError("the report's figures need matplotlib: pip install -e '.[eval]'") from err
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(methods: Sequence[str]) -> dict[str, Any]:
    palette = [
        "#0072B2",
        "#D55E00",
        "#009E73",
        "#CC79A7",
        "#56B4E9",
        "#E69F00",
        "#F0E442",
        "#000000",
    ]
    return {m: palette[i % len(palette)] for i, m in enumerate(methods)}


def resample(records: Sequence[dict[str, Any]], grid_s: np.ndarray) -> np.ndarray:
    """(N, T) coverage of each record on ``grid_s``: linear between samples, the final value
    held after an episode that ended early."""
    return np.array(
        [np.interp(grid_s, r["series"]["time_s"], r["series"]["coverage"]) for r in records]
    )


def coverage_over_time(groups: dict[tuple, list[dict]], methods: Sequence[str], path: Path) -> None:
    """``groups``: (map, robots, coordination, variant, method) -> records (``report.group``;
    the variant names the settings that differ, "" when none do)."""
    plt = _pyplot()
    # One row per map, one column per robot count.
    map_labels = sorted({k[0] for k in groups})
    robot_counts = sorted({k[1] for k in groups})
    panels = sorted({(k[0], k[1]) for k in groups})
    fig, axes = plt.subplots(
        len(map_labels),
        len(robot_counts),
        figsize=(5.5 * len(robot_counts), 3.8 * len(map_labels)),
        squeeze=False,
    )
    colours = _colours(methods)
    for ax in axes.flat:
        ax.set_visible(False)
    for map_label, robots in panels:
        ax = axes[map_labels.index(map_label), robot_counts.index(robots)]
        ax.set_visible(True)
        for (m, r, coordination, variant, method), records in sorted(groups.items()):
            if (m, r) != (map_label, robots):
                continue
            end_s = max(rec["series"]["time_s"][-1] for rec in records)
            grid = np.arange(0.0, end_s + SERIES_STEP_S / 2, SERIES_STEP_S)
            cov = 100 * resample(records, grid)
            mean, std = cov.mean(axis=0), cov.std(axis=0)
            ax.plot(
                grid,
                mean,
                LINESTYLES.get(coordination, ":"),
                color=colours[method],
                label=f"{method} ({coordination}" + (f", {variant})" if variant else ")"),
            )
            ax.fill_between(
                grid, mean - std, mean + std, color=colours[method], alpha=0.15, linewidth=0
            )
        ax.set_title(f"{map_label}, {robots} robots")
        ax.set_xlabel("simulated time [s]")
        ax.set_ylabel("coverage [%]")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def final_coverage(groups: dict[tuple, list[dict]], methods: Sequence[str], path: Path) -> None:
    plt = _pyplot()
    settings = sorted({k[:-1] for k in groups})
    colours = _colours(methods)
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.4 * len(settings) * max(len(methods), 1) / 2), 4.0))
    for j, method in enumerate(methods):
        means, stds, xs = [], [], []
        for i, setting in enumerate(settings):
            records = groups.get((*setting, method))
            if not records:
                continue
            cov = 100 * np.array([r["metrics"]["coverage"] for r in records])
            means.append(cov.mean())
            stds.append(cov.std())
            xs.append(i + (j - (len(methods) - 1) / 2) * width)
        ax.bar(xs, means, width, yerr=stds, capsize=3, color=colours[method], label=method)
    ax.set_xticks(range(len(settings)))
    ax.set_xticklabels(
        [f"{m}\n{r}R {c[0].upper()}" + (f"\n{v}" if v else "") for m, r, c, v in settings],
        fontsize=8,
    )
    ax.set_ylabel("final coverage [%]")
    ax.set_ylim(0, 100)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def frontier_points(groups: dict[tuple, list[dict]], path: Path) -> bool:
    """Box plots of the points per request before and after management, one panel per map, a
    pair of boxes per setting and managing method (Fig. 5); False (no file) when no method
    managed."""
    plt = _pyplot()
    per_map: dict[str, list[tuple[str, list[float], list[float]]]] = {}
    for key, records in sorted(groups.items()):
        managed = [r["management"] for r in records if r.get("management")]
        if not managed:
            continue
        before = [p for m in managed for p in m["points_before"]] or [0]
        after = [p for m in managed for p in m["points_after"]] or [0]
        per_map.setdefault(key[0], []).append(
            (
                f"{key[1]}R {key[2][0].upper()}"
                + (f" [{key[3]}]" if key[3] else "")
                + f"\n{key[4]}",
                before,
                after,
            )
        )
    if not per_map:
        return False
    width = max(len(v) for v in per_map.values())
    fig, axes = plt.subplots(
        1, len(per_map), figsize=(max(4.0, 1.3 * width) * len(per_map), 4.0), squeeze=False
    )
    colours = {"before": "#999999", "after": "#0072B2"}
    for ax, (map_label, settings) in zip(axes.flat, per_map.items(), strict=True):
        for i, (_, before, after) in enumerate(settings):
            for part, values, dx in (("before", before, -0.2), ("after", after, 0.2)):
                box = ax.boxplot(
                    [values],
                    positions=[i + dx],
                    widths=0.35,
                    patch_artist=True,
                    showfliers=True,
                    flierprops={"markersize": 3},
                )
                box["boxes"][0].set_facecolor(colours[part])
        ax.set_xticks(range(len(settings)))
        ax.set_xticklabels([label for label, _, _ in settings], fontsize=8)
        ax.set_title(map_label)
        ax.set_ylabel("frontier points per request")
        ax.grid(axis="y", alpha=0.3)
    fig.legend(
        [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()],
        [f"{part} management" for part in colours],
        fontsize=8,
        loc="lower center",
        ncol=2,
    )
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def merged_maps(
    out_dir: Path,
    map_label: str,
    truth_png: str | None,
    rows: Sequence[tuple[str, dict[str, str]]],
    methods: Sequence[str],
    path: Path,
) -> None:
    """One row per setting, one column per method, the ground truth in the first column of
    the first row. ``rows``: (setting label, {method: PNG path relative to ``out_dir``})."""
    plt = _pyplot()
    lead = 1 if truth_png else 0
    fig, axes = plt.subplots(
        len(rows),
        lead + len(methods),
        figsize=(3.2 * (lead + len(methods)), 3.0 * len(rows)),
        squeeze=False,
    )
    for ax in axes.flat:
        ax.set_axis_off()

    def show(ax, title: str, file: str) -> None:
        ax.imshow(plt.imread(out_dir / file), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        ax.set_title(title, fontsize=8)

    if truth_png:
        show(axes[0, 0], "ground truth", truth_png)
    for r, (setting, files) in enumerate(rows):
        for c, method in enumerate(methods):
            if method in files:
                show(axes[r, lead + c], f"{method}, {setting}", files[method])
    fig.suptitle(f"{map_label}: final merged maps (first seed)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def time_breakdown(groups: dict[tuple, list[dict]], path: Path) -> bool:
    """One bar per setting and method, the activities stacked as shares of the robots' time
    [%] (``calibration.ACTIVITIES`` in their order, bottom up); False (no file) when no
    record holds the breakdown."""
    bars = []
    for key, records in sorted(groups.items()):
        shares = activity_shares(records)
        if shares is not None:
            label = (
                f"{key[0]}\n{key[1]}R {key[2][0].upper()}"
                + (f" [{key[3]}]" if key[3] else "")
                + f"\n{key[4]}"
            )
            bars.append((label, shares))
    if not bars:
        return False
    plt = _pyplot()
    names = list(dict.fromkeys(name for _, shares in bars for name in shares))
    colours = _colours(names)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(bars) + 2.5), 4.5))
    xs = np.arange(len(bars))
    bottom = np.zeros(len(bars))
    for name in names:
        heights = np.array([100 * shares.get(name, 0.0) for _, shares in bars])
        ax.bar(xs, heights, 0.7, bottom=bottom, color=colours[name], label=name)
        bottom += heights
    ax.set_xticks(xs)
    ax.set_xticklabels([label for label, _ in bars], fontsize=7)
    ax.set_ylabel("share of the robots' time [%]")
    ax.set_ylim(0, 100)
    ax.grid(axis="y", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()  # listed top down, as stacked
    ax.legend(handles[::-1], labels[::-1], fontsize=8, loc="center left", bbox_to_anchor=(1, 0.5))
    ax.set_title("the robots' time by activity (mean over episodes)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
