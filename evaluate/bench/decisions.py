"""Section ``decisions``: per scripted coordinator, the latency of a decision (the env's
decision point, stage ``decide`` of ``probes.STAGES``, plus ``coordinator.act``)."""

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
from .episodes import timed_episode
from .figures import Figure, Report, Target


def bench_decisions(budget: Budget, report: Report) -> None:
    report.section(f"decisions: {SIM_ROBOTS} robots on '{SIM_MAP}', async, "
                   f"{budget.decision_time_s:g} s episodes; latency = decide + act")
    for name in coordinators():
        stats = timed_episode(SIM_MAP, SIM_ROBOTS, budget.decision_time_s, coordinator=name,
                            latencies=True)
        lat_ms = np.asarray(stats.decide_s) * 1000.0
        n = len(lat_ms)
        if n:
            median, p95 = float(np.median(lat_ms)), float(np.percentile(lat_ms, 95))
            per_s = n / (lat_ms.sum() / 1000.0)
        else:
            median = p95 = per_s = math.nan
        target = (Target("<=", TARGET_ACSLAM_LATENCY_MS) if name == "acslam" else None)
        note = f"{n} decisions" + ("" if all(map(probes.resolve, probes.STAGES["decide"]))
                                   else "; the decision stage was not found: act only")
        report.add(Figure(f"decisions.{name}.per_s", f"{name}: decisions/s", per_s, "1/s",
                          runs=n, shortened=report.quick, note=note))
        report.add(Figure(f"decisions.{name}.latency_median_ms", f"{name}: latency, median",
                          median, "ms", target, runs=n, shortened=report.quick))
        report.add(Figure(f"decisions.{name}.latency_p95_ms", f"{name}: latency, p95", p95,
                          "ms", runs=n, shortened=report.quick))

