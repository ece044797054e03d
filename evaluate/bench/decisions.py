"""Section ``decisions``: per scripted coordinator, the latency of a decision (the env's
decision point, stage ``decide`` of ``probes.STAGES``, plus ``coordinator.act``); and, for
``acslam``, what ranking the candidates on a coarse grid (``planner_resolution_m``) gains and
costs: latency, wall time and final coverage of the same episode at the map's resolution and at
``COARSE_PLANNER_RESOLUTION_M``."""

from __future__ import annotations

import math

import numpy as np

from .. import probes
from .common import (
    SIM_MAP,
    SIM_ROBOTS,
    TARGET_ACSLAM_LATENCY_MS,
    Budget,
    coordinators,
)
from .episodes import EpisodeStats, timed_episode
from .figures import Figure, Report, Target

COARSE_PLANNER_RESOLUTION_M = 0.2  # the coarse grid compared with the map's own (0.05 m)


def bench_decisions(budget: Budget, report: Report) -> None:
    report.section(
        f"decisions: {SIM_ROBOTS} robots on '{SIM_MAP}', async, "
        f"{budget.decision_time_s:g} s episodes; latency = decide + act"
    )
    full: EpisodeStats | None = None
    for name in coordinators():
        stats = timed_episode(
            SIM_MAP, SIM_ROBOTS, budget.decision_time_s, coordinator=name, latencies=True
        )
        if name == "acslam":
            full = stats
        median, p95, per_s = _latency_ms(stats)
        n = len(stats.decide_s)
        target = Target("<=", TARGET_ACSLAM_LATENCY_MS) if name == "acslam" else None
        note = f"{n} decisions" + (
            ""
            if all(map(probes.resolve, probes.STAGES["decide"]))
            else "; the decision stage was not found: act only"
        )
        report.add(
            Figure(
                f"decisions.{name}.per_s",
                f"{name}: decisions/s",
                per_s,
                "1/s",
                runs=n,
                shortened=report.quick,
                note=note,
            )
        )
        report.add(
            Figure(
                f"decisions.{name}.latency_median_ms",
                f"{name}: latency, median",
                median,
                "ms",
                target,
                runs=n,
                shortened=report.quick,
            )
        )
        report.add(
            Figure(
                f"decisions.{name}.latency_p95_ms",
                f"{name}: latency, p95",
                p95,
                "ms",
                runs=n,
                shortened=report.quick,
            )
        )
    if full is not None:
        _bench_coarse_planner(budget, report, full)


def _latency_ms(stats: EpisodeStats) -> tuple[float, float, float]:
    """(median [ms], p95 [ms], decisions/s) of an episode's decisions; NaN without any."""
    lat_ms = np.asarray(stats.decide_s) * 1000.0
    if not len(lat_ms):
        return math.nan, math.nan, math.nan
    return (
        float(np.median(lat_ms)),
        float(np.percentile(lat_ms, 95)),
        len(lat_ms) / (lat_ms.sum() / 1000.0),
    )


def _bench_coarse_planner(budget: Budget, report: Report, full: EpisodeStats) -> None:
    """``acslam`` with ``planner_resolution_m`` None (``full``, the episode above) and
    ``COARSE_PLANNER_RESOLUTION_M``: latency median, the episode's wall time, final coverage."""
    coarse = timed_episode(
        SIM_MAP,
        SIM_ROBOTS,
        budget.decision_time_s,
        coordinator="acslam",
        latencies=True,
        planner_resolution_m=COARSE_PLANNER_RESOLUTION_M,
    )
    for key, what, stats in (
        ("full", "None", full),
        ("coarse", f"{COARSE_PLANNER_RESOLUTION_M:g} m", coarse),
    ):
        label = f"acslam, planner_resolution_m {what}"
        note = f"{len(stats.decide_s)} decisions, {stats.sim_time_s:g} s simulated"
        report.add(
            Figure(
                f"decisions.planner.{key}.latency_median_ms",
                f"{label}: latency, median",
                _latency_ms(stats)[0],
                "ms",
                runs=len(stats.decide_s),
                shortened=report.quick,
                note=note,
            )
        )
        report.add(
            Figure(
                f"decisions.planner.{key}.wall_s",
                f"{label}: episode wall time",
                stats.wall_s,
                "s",
                runs=1,
                shortened=report.quick,
            )
        )
        report.add(
            Figure(
                f"decisions.planner.{key}.coverage",
                f"{label}: coverage at the end",
                stats.coverage,
                "",
                runs=1,
                shortened=report.quick,
            )
        )
