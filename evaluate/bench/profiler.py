"""The time shares of section ``sim``: the callables of ``probes.STAGES`` wrapped with timers
for one episode, exclusive times per part."""

from __future__ import annotations

import contextlib
import functools
import textwrap
import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence

from .. import probes
from .common import SIM_MAP, SIM_ROBOTS, Budget
from .episodes import timed_episode
from .figures import Figure, Report

# Parts of the time shares: key (a stage of ``probes.STAGES``, whose callables are timed, but
# for the coordinator: its ``act``), label. Exclusive times.
SHARE_PARTS: tuple[tuple[str, str], ...] = (
    ("lidar", "lidar (Lidar.scan)"),
    ("mapping", "mapping (LogOddsMap.integrate, outside corrections)"),
    ("slam_optimisation", "SLAM optimisation (PoseGraph.optimize)"),
    ("map_rebuild", "map rebuild after a correction (LogOddsMap.move_scans)"),
    ("merge", "merge (MapMerger.merged_logodds)"),
    ("frontiers", "frontier detection (Simulation.candidates)"),
    ("planning", "planning (Navigator, traversal_cost, path_is_blocked)"),
    ("coordinator", "coordinator (act, less its server calls)"),
    ("server", "server services (less their planning)"),
    ("slam_front_end", "SLAM front end (GraphSLAM.update / add_scan)"),
    ("tick_other", "rest of the ticks (motion, odometry, goal checks)"),
    ("decision_other", "rest of the decisions (coverage, unknown fraction)"),
    ("env_other", "observations and infos"),
)
PROFILED_STAGES = tuple(part for part, _ in SHARE_PARTS if part in probes.STAGES)
REQUIRED_PARTS = (
    "lidar",
    "mapping",
    "slam_optimisation",
    "map_rebuild",
    "merge",
    "frontiers",
    "planning",
    "coordinator",
)
# Calls of a part made inside these parts count as theirs (integrations of a map correction;
# the unknown fraction the server and the coordinators compute for themselves).
SHARE_INHERIT = {"mapping": ("map_rebuild",), "decision_other": ("server", "coordinator")}


class Profiler:
    """Exclusive wall time per part: a wrapped call's time, less the wrapped calls it makes."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.by_method: dict[str, float] = defaultdict(float)  # exclusive s per method
        self.wrapped: set[str] = set()  # parts with at least one method wrapped
        self._stack: list[list] = []  # [part, time of wrapped calls inside]

    def wrap(self, fn: Callable, part: str, inherit: Sequence[str] = ()) -> Callable:
        stack, totals, calls, by_method = self._stack, self.totals, self.calls, self.by_method
        name = getattr(fn, "__qualname__", part)

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            if inherit and any(frame[0] in inherit for frame in stack):
                return fn(*args, **kwargs)
            frame = [part, 0.0]
            stack.append(frame)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                stack.pop()
                totals[part] += elapsed - frame[1]
                by_method[name] += elapsed - frame[1]
                calls[part] += 1
                if stack:
                    stack[-1][1] += elapsed

        return wrapper

    @contextlib.contextmanager
    def installed(self, missing: list[str]) -> Iterator[Profiler]:
        """Wrap the callables of the stages of ``SHARE_PARTS`` (``probes.STAGES``); undone on
        exit. Names not found are appended to ``missing``."""
        with probes.wrapped(
            PROFILED_STAGES,
            lambda part, fn: self.wrap(fn, part, SHARE_INHERIT.get(part, ())),
            missing,
        ) as found:
            self.wrapped |= found
            yield self


def bench_shares(budget: Budget, report: Report, unprofiled_s: float | None) -> None:
    profiler = Profiler()
    missing: list[str] = []

    def instrument(env, coordinator) -> None:
        coordinator.act = profiler.wrap(coordinator.act, "coordinator")
        profiler.wrapped.add("coordinator")

    with profiler.installed(missing):
        stats = timed_episode(SIM_MAP, SIM_ROBOTS, budget.share_time_s, instrument=instrument)
    # ``missing`` holds alternative names too (of the map rebuild, say): only a part with no
    # method found at all is reported.
    absent = [part for part in PROFILED_STAGES if part not in profiler.wrapped]
    report.missing.extend(m for m in missing if m.rsplit("(", 1)[1].rstrip(")") in absent)
    overhead = f"; unprofiled {unprofiled_s:.2f} s" if unprofiled_s is not None else ""
    report.line(
        f"share of time per part, one profiled {budget.share_time_s:g} s episode "
        f"({stats.wall_s:.2f} s wall{overhead}), exclusive times, % of its wall time:"
    )
    wall = stats.wall_s
    accounted = 0.0
    for part, label in SHARE_PARTS:
        seconds = profiler.totals.get(part, 0.0)
        accounted += seconds
        note = ""
        if part not in profiler.wrapped:
            note = "method not found: its time is in the parts around it"
        elif part in REQUIRED_PARTS and profiler.calls.get(part, 0) == 0:
            note = "not called in this episode"
        report.add(
            Figure(
                f"sim.share.{part}",
                "  " + label,
                100.0 * seconds / wall,
                "%",
                shortened=report.quick,
                note=note or f"{profiler.calls.get(part, 0)} calls, {seconds:.2f} s",
            )
        )
    report.add(
        Figure(
            "sim.share.rest",
            "  rest (reset, env.step bookkeeping, loop)",
            100.0 * max(wall - accounted, 0.0) / wall,
            "%",
            shortened=report.quick,
        )
    )
    report.add(
        Figure(
            "sim.share.profiled_wall_s",
            "  wall time of the profiled episode",
            wall,
            "s",
            shortened=report.quick,
        )
    )
    ranked = sorted(profiler.by_method.items(), key=lambda item: -item[1])
    report.methods = {name: 100.0 * seconds / wall for name, seconds in ranked}
    top = ", ".join(f"{name} {share:.1f} %" for name, share in list(report.methods.items())[:8])
    for text in textwrap.wrap("top methods: " + top, width=96, subsequent_indent="    "):
        report.line(text)
    if absent:
        report.line(
            "parts with no method found (their time is in the parts around them): "
            + ", ".join(absent)
        )
