"""Section ``sim``: the whole simulation's throughput (ticks only, and the whole episode), then
the share of time of each part (``evaluate.bench.profiler``)."""

from __future__ import annotations

from .common import (
    CHEAP_COORDINATOR,
    SIM_MAP,
    SIM_ROBOTS,
    TARGET_EPISODE_ROBOT_TICKS_PER_S,
    TARGET_ROBOT_TICKS_PER_S,
    Budget,
    median,
)
from .episodes import timed_episode
from .figures import Figure, Report, Target
from .profiler import bench_shares


def bench_sim(budget: Budget, report: Report) -> None:
    report.section(
        f"whole simulation: {SIM_ROBOTS} robots on '{SIM_MAP}', slam=pose_graph, "
        f"'{CHEAP_COORDINATOR}' coordinator, {budget.sim_time_s:g} s episodes"
    )
    runs = [timed_episode(SIM_MAP, SIM_ROBOTS, budget.sim_time_s) for _ in range(budget.sim_runs)]
    short = report.quick
    n = len(runs)
    ticks_per_s = median([r.ticks / r.tick_s for r in runs])
    report.add(
        Figure(
            "sim.ticks_per_s",
            "(a) ticks/s, ticks only",
            ticks_per_s,
            "ticks/s",
            runs=n,
            shortened=short,
        )
    )
    report.add(
        Figure(
            "sim.robot_ticks_per_s",
            "(a) robot-ticks/s, ticks only",
            median([r.robot_ticks_per_s for r in runs]),
            "rt/s",
            Target(">=", TARGET_ROBOT_TICKS_PER_S),
            runs=n,
            shortened=short,
        )
    )
    report.add(
        Figure(
            "sim.episode_ticks_per_s",
            "(b) ticks/s, whole episode incl. decisions",
            median([r.ticks / r.wall_s for r in runs]),
            "ticks/s",
            runs=n,
            shortened=short,
        )
    )
    report.add(
        Figure(
            "sim.episode_robot_ticks_per_s",
            "(b) robot-ticks/s, whole episode incl. decisions",
            median([r.episode_robot_ticks_per_s for r in runs]),
            "rt/s",
            Target(">=", TARGET_EPISODE_ROBOT_TICKS_PER_S),
            runs=n,
            shortened=short,
        )
    )
    report.add(
        Figure(
            "sim.episode_wall_s",
            f"wall time of one {budget.sim_time_s:g} s episode",
            median([r.wall_s for r in runs]),
            "s",
            runs=n,
            shortened=short,
            note=f"{runs[0].ticks} ticks, {runs[0].steps} decisions",
        )
    )
    unprofiled_s = median([r.wall_s for r in runs])
    bench_shares(budget, report, unprofiled_s if budget.share_time_s == budget.sim_time_s else None)
