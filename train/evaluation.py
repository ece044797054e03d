"""Evaluation episodes on held-out seeds: any coordinator, the measures of ``acslam_env.metrics``.

An evaluation episode is (map spec, seed): the env of the run's settings on that map, reset
with ``seed`` (seeds from ``--eval-seed`` on, which training never draws: its episodes are
seeded by its own generators); a ``PRESET:random`` spec takes its layout from the same seed.
"""

from __future__ import annotations

import csv
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

import policies
from acslam_env import metrics
from acslam_env.env import ACSlamEnv
from acslam_env.wrappers import parse_map_spec

__all__ = ["EpisodeResult", "evaluation_episode", "evaluation_jobs"]


@dataclass(frozen=True)
class EpisodeResult:
    """What one evaluation episode measured."""

    method: str
    map: str
    """the map spec; seed: the episode's seed"""
    seed: int
    coverage: float
    """final coverage, share of the reachable free area in [0, 1]"""
    coverage_mean: float
    """coverage averaged over simulated time [0, max_time_s] (held at its last value after an
    early end): higher when the team explores sooner"""
    t90_s: float
    """simulated time [s] to 90 % coverage (``metrics.time_to_coverage_s``); NaN: not reached"""
    time_s: float
    """simulated time at the end [s]"""
    env_steps: int
    """decision points of the episode"""
    wall_s: float
    """wall time of the episode [s]"""

    def row(self) -> dict[str, Any]:
        return asdict(self)


def evaluation_jobs(maps: list[str], episodes: int, first_seed: int) -> list[tuple[str, int]]:
    """(map spec, seed) of every evaluation episode: ``episodes`` seeds per map."""
    return [(m, first_seed + i) for m in maps for i in range(episodes)]


def evaluation_episode(
    coordinator: Any, method: str, map_spec: str, seed: int, env_settings: dict[str, Any]
) -> EpisodeResult:
    """Run ``coordinator`` for one episode of ``map_spec`` with ``seed``."""
    spec = parse_map_spec(map_spec)
    env = ACSlamEnv(**env_settings, **spec.settings(np.random.default_rng(seed)))
    times: list[float] = []  # simulated time [s] of every decision point
    coverage: list[float] = []  # coverage at them

    def record(transition: policies.Transition) -> None:
        info = next(iter(transition.infos.values()))
        times.append(info["time_s"])
        coverage.append(info["coverage"])

    start = time.perf_counter()
    steps = policies.run_episode(env, coordinator, seed, listeners=[record]).decisions
    env.close()
    horizon = env.config.max_time_s
    t = np.append(np.asarray(times), max(horizon, times[-1]))
    c = np.append(np.asarray(coverage), coverage[-1])
    # Coverage is sampled at decision points; hold each sample until the next (it only grows).
    mean = float(np.sum(c[:-1] * np.diff(t)) / max(t[-1] - t[0], 1e-9))
    return EpisodeResult(
        method=method,
        map=map_spec,
        seed=seed,
        coverage=float(coverage[-1]),
        coverage_mean=mean,
        t90_s=metrics.time_to_coverage_s(t, c, 0.9),
        time_s=float(times[-1]),
        env_steps=steps,
        wall_s=time.perf_counter() - start,
    )


def coordinator(spec: str) -> Any:
    """The coordinator of a method spec (``policies.parse_method``: ``acslam``,
    ``acslam:max_pts=5``, ``rl:models/x.zip``)."""
    name, params = policies.parse_method(spec)
    return policies.make(name, **params)


def reference_results(
    methods: list[str], jobs: list[tuple[str, int]], env_settings: dict[str, Any]
) -> list[EpisodeResult]:
    """Each of ``methods`` (``coordinator`` specs) on the held-out episodes ``jobs``: the
    reference levels a run's learning curve is drawn against."""
    return [
        evaluation_episode(coordinator(spec), spec, m, seed, env_settings)
        for spec in methods
        for m, seed in jobs
    ]


def write_reference(path: Path, results: list[EpisodeResult]) -> None:
    """Put ``results`` into the CSV ``path`` (a run's ``baselines.csv``): the rows of their
    methods are replaced, those of other methods kept."""
    fields = list(EpisodeResult.__dataclass_fields__)
    methods = {r.method for r in results}
    kept = []
    if path.is_file():
        with path.open(newline="") as f:
            kept = [row for row in csv.DictReader(f) if row["method"] not in methods]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(kept)
        writer.writerows(r.row() for r in results)
