"""The benchmark's timed episode: ticks, decisions and the whole episode, and the warm-up."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .. import probes
from .common import CHEAP_COORDINATOR, SEED, Budget, coordinators, make_env
from .figures import Report


@dataclass
class EpisodeStats:
    """What one timed episode measured [s]."""

    robots: int
    ticks: int
    wall_s: float  # reset + every step and act
    tick_s: float  # inside the ticks (stage "ticks": Simulation.advance_to_decision)
    steps: int
    sim_time_s: float
    decide_s: list[float] = field(default_factory=list)  # per decision: decide + act
    coverage: float = math.nan  # of the merged map at the end (the final infos' ``coverage``)

    @property
    def robot_ticks_per_s(self) -> float:
        return self.robots * self.ticks / self.tick_s if self.tick_s > 0 else math.nan

    @property
    def episode_robot_ticks_per_s(self) -> float:
        return self.robots * self.ticks / self.wall_s if self.wall_s > 0 else math.nan


def timed_episode(
    map_spec: str,
    robots: int,
    time_s: float,
    coordinator: str = CHEAP_COORDINATOR,
    seed: int = SEED,
    latencies: bool = False,
    instrument: Callable[[Any, Any], None] | None = None,
    **settings: Any,
) -> EpisodeStats:
    """One episode; times the ticks (stage ``ticks`` of ``probes.STAGES``) and, with
    ``latencies``, every decision (stage ``decide`` + ``act``). ``instrument(env, coordinator)``
    runs before reset."""
    import policies

    settings.setdefault("done_coverage", 1.0)
    env = make_env(map_spec, robots, time_s, **settings)
    base = env.unwrapped
    sim = base.sim
    agent = policies.make(coordinator)
    tick_s = [0.0]
    decisions: list[float] = []
    pending = [0.0]

    def timer(stage: str, fn: Callable) -> Callable:
        @functools.wraps(fn)
        def timed_call(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                if stage == "ticks":
                    tick_s[0] += time.perf_counter() - start
                else:
                    pending[0] = time.perf_counter() - start

        return timed_call

    if latencies:
        act = agent.act

        def timed_act(*args, **kwargs):
            start = time.perf_counter()
            try:
                return act(*args, **kwargs)
            finally:
                decisions.append(pending[0] + time.perf_counter() - start)
                pending[0] = 0.0

        agent.act = timed_act
    if instrument is not None:
        instrument(env, agent)
    stages = ("ticks", "decide") if latencies else ("ticks",)
    with probes.wrapped(stages, timer) as found:
        start = time.perf_counter()
        outcome = policies.run_episode(env, agent, seed)
        wall = time.perf_counter() - start
    ticks = round(sim.time_s / base.config.dt_s)
    coverage = next(iter(outcome.infos.values()), {}).get("coverage", math.nan)
    return EpisodeStats(
        robots,
        ticks,
        wall,
        tick_s[0] if "ticks" in found else math.nan,
        outcome.decisions,
        float(sim.time_s),
        decisions,
        float(coverage),
    )


def warm_up(budget: Budget, report: Report) -> None:
    """Compile the numba kernels (first calls compile or load from cache) with a short episode
    of every scripted coordinator on ``small``."""
    start = time.perf_counter()
    for name in coordinators():
        timed_episode("small", 3, budget.warmup_time_s, coordinator=name)
    report.line(f"warm-up: {time.perf_counter() - start:.1f} s (short episodes on 'small')")
