"""Section ``maps``: the decision point's map work, incremental against from scratch.

At every decision point of one episode (3 robots on ``hospital``, the cheap coordinator), just
before the decision, on the same maps: (a) **incremental**, what the decision does now: the
merged map through ``MapMerger`` (each map's warp updated on the cells that changed since the
last read) and each robot's OpenCV frontier list on its classified crop
(``LogOddsMap.crop_grid``, re-classified where cells changed); (b) **from scratch**, what it
did before: every map warped whole (``merge_logodds``) and every crop classified whole
(``classify``), with the same detector. The figures are medians over the decisions [ms] and
the median of the per-decision ratios (from scratch / incremental).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .common import SIM_MAP, SIM_ROBOTS, Budget, median
from .episodes import timed_episode
from .figures import Figure, Report


def _merge_and_frontiers_s(sim: Any, incremental: bool) -> tuple[float, float]:
    """Wall time [s] of the merged map and of every robot's OpenCV frontier list now."""
    from acslam_env.frontiers.candidates import FRONTIER_CROP_MARGIN_CELLS
    from acslam_env.frontiers.opencv_detector import detect_frontiers
    from acslam_env.slam.merge import merge_logodds
    from acslam_env.slam.occupancy import classify

    cfg, world = sim.config, sim.world
    maps = [robot.map for robot in sim.robots]
    start = time.perf_counter()
    if incremental:
        sim.merger.merged_logodds_in_current_frames(maps)
    else:
        frames = sim.merger.merge_from_local
        placed = [i for i, pose in enumerate(frames) if pose is not None]
        merge_logodds(
            [maps[i] for i in placed],
            [frames[i] for i in placed],
            world.shape,
            world.resolution_m,
            world.origin_xy_m,
        )
    merged = time.perf_counter()
    for lmap in maps:
        r0, c0, r1, c1 = box = lmap.crop_box(FRONTIER_CROP_MARGIN_CELLS)
        cells = lmap.crop_grid(box).cells if incremental else classify(lmap.evidence[r0:r1, c0:c1])
        detect_frontiers(
            cells, cfg.frontier_min_radius_px, canny_thresholds=(0.0, cfg.frontier_canny_high)
        )
    return merged - start, time.perf_counter() - merged


def bench_maps(budget: Budget, report: Report) -> None:
    report.section(
        f"maps: {SIM_ROBOTS} robots on '{SIM_MAP}', {budget.decision_time_s:g} s; "
        "per decision point: merged map + OpenCV frontier lists"
    )
    rows: list[tuple[float, float, float, float]] = []  # incremental merge, frontiers; scratch

    def instrument(env: Any, _agent: Any) -> None:
        sim = env.unwrapped.sim
        decide = sim.decide

        def measured_decide(*args, **kwargs):
            rows.append((*_merge_and_frontiers_s(sim, True), *_merge_and_frontiers_s(sim, False)))
            return decide(*args, **kwargs)

        sim.decide = measured_decide

    timed_episode(SIM_MAP, SIM_ROBOTS, budget.decision_time_s, instrument=instrument)
    ms = np.asarray(rows, dtype=np.float64).reshape(-1, 4) * 1000.0
    n = len(ms)
    incremental, scratch = ms[:, 0] + ms[:, 1], ms[:, 2] + ms[:, 3]
    figures = [
        ("merge_ms", "merged map, incremental: median", ms[:, 0], "ms"),
        ("merge_scratch_ms", "merged map, from scratch: median", ms[:, 2], "ms"),
        ("frontiers_ms", "frontier lists, incremental: median", ms[:, 1], "ms"),
        ("frontiers_scratch_ms", "frontier lists, from scratch: median", ms[:, 3], "ms"),
        ("total_ms", "merge + frontiers, incremental: median", incremental, "ms"),
        ("total_scratch_ms", "merge + frontiers, from scratch: median", scratch, "ms"),
        (
            "speedup",
            "merge + frontiers: from scratch / incremental, median",
            scratch / np.maximum(incremental, 1e-9),
            "x",
        ),
    ]
    for key, label, values, unit in figures:
        report.add(
            Figure(
                f"maps.{key}",
                label,
                median(list(values)),
                unit,
                runs=n,
                shortened=report.quick,
                note=f"{n} decisions",
            )
        )
