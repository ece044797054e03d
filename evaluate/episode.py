"""One episode of a sweep: a ``Job`` in, one JSON-serialisable record out.

The record (one line of ``episodes.jsonl``):

- ``key``: the job's identity (``Job.key``), what resume matches on; ``job``: its fields.
- ``status``: ``"ok"`` or ``"failed"``; ``error``: the exception (``"Type: message"``) and
  ``traceback`` for a failed one, else None.
- ``settings``: what the episode ran with: ``env`` every env setting (``EnvConfig``),
  ``method_env`` the env settings the method declares (``policies.env_settings``) that the job
  did not set itself, applied under the job's settings (``explore_lite``:
  ``retarget_period_s``), ``method`` the coordinator's parameters, ``time_s`` [s], and
  ``code_version`` (``git describe --always --dirty`` of the checkout, else the installed
  package's version). The code version is recorded, not part of the key: a harmless commit
  does not make a sweep run its episodes again. A failed record carries ``time_s`` and
  ``code_version`` only.
- ``metrics``: final values (see ``FINAL_METRICS`` below for names and units). On the maps the
  paper ran on (``willow_garage`` and ``aws_hospital``, the maps with a fixed area in
  ``acslam_env.world.PAPER_AREAS_M2``) also the measures of the paper's scripts that need
  them (``PAPER_MAP_METRICS``); on other maps those keys are absent (coverage_paper is
  undefined there), so the records of other maps are as before.
- ``series``: ``time_s``, ``coverage``, ``explored_m2`` sampled every ``SAMPLE_PERIOD_S``
  simulated seconds from 0, and at the end; on the paper's maps also ``coverage_paper``.
- ``management``: per request of a coordinator that records them (``acslam``):
  ``points_before``, ``points_after``, ``per_unk``, ``rad_m``, ``merge_timeout`` (the
  request's merge-points call timed out: ``merge_timeout_share``); else None.
- ``robots``: per robot ``distance_m`` (true path), ``ate_m``, ``loop_closures``, and
  ``activity_s``: {activity: seconds per robot} over ``acslam_env.robot.ACTIVITIES`` (what each
  robot's time went to; per robot they add up to the episode's length).
- ``timing``: everything that differs between two runs of one job (wall time, host, process,
  attempts); drop it and two runs of one seed give the same record.

Floats that are NaN or infinite are written as null.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import math
import os
import platform
import subprocess
import time
import traceback
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

import acslam_env
import policies
from acslam_env import metrics
from acslam_env.errors import ConfigError
from acslam_env.robot import ACTIVITIES
from acslam_env.world import paper_area_m2
from policies import parse_method

from . import probes
from .paper_numbers import points_reduction

SAMPLE_PERIOD_S = 10.0  # simulated seconds between coverage samples
COVERAGE_LEVELS = (0.5, 0.9)  # for T50 and T90

# The paper scripts' measures recorded on its maps only (the maps with a fixed area).
PAPER_MAP_METRICS = {  # name: meaning [unit]
    "coverage_paper": (
        "the paper script's coverage: free + occupied area of the merged map / "
        "the map's fixed area (2071.95 m² Willow Garage, 1243.37 m² hospital); "
        "not clipped, can exceed 1 [share]"
    ),
    "ssim_paper_compat_cropped": (
        "the paper script's SSIM, the merged map cropped to its known "
        "bounding box before the resize, as the script's saved map "
        "[no unit]"
    ),
    "rmse_paper_compat_cropped": "the paper script's 'RMSE', so cropped [grey levels, 0-255]",
    "alignment_error_paper_compat_cropped": (
        "the paper script's AE, so cropped [paper script units]"
    ),
}

FINAL_METRICS = {  # name: meaning [unit]
    "coverage": "share of the reachable free area the merged map marks free",
    "explored_m2": "free area of the merged map [m²]",
    "t50_s": "time to 50 % coverage [s] (null: not reached)",
    "t90_s": "time to 90 % coverage [s] (null: not reached)",
    "distance_m": "distance the team travelled (true paths) [m]",
    "overlap_m2": "area known to more than one robot [m²]",
    "overlap_share": "share of the known area known to more than one robot",
    "ssim": "SSIM of the merged map against the truth (7x7, data range 1)",
    "rmse": "RMSE of occupancy against the truth",
    "alignment_error_m": "mean distance from seen true walls to the nearest mapped wall [m]",
    "acceptance_index": "Birk & Carpin acceptance index",
    "ssim_paper_compat": "the paper script's SSIM [no unit]",
    "rmse_paper_compat": "the paper script's 'RMSE' [grey levels, 0-255]",
    "alignment_error_paper_compat": (
        "the paper script's AE [sum over pixels of uint8 grey-level "
        "differences: paper script units]"
    ),
    **{
        name: f"{meaning} (only on willow_garage and aws_hospital)"
        for name, meaning in PAPER_MAP_METRICS.items()
    },
    "team_ate_m": "RMS keyframe position error of all robots [m]",
    "loop_closures": "loop closures of all robots",
    "points_evaluated": "frontier points the server evaluated",
    "requests": "robot requests the server served (timed-out merges included)",
    "merge_timeouts": "requests whose merge-points call timed out",
    "reward_calls": "reward-matrix computations",
    "points_reduction": "share of merged points removed by frontier management",
    "decisions": "env steps (decision points)",
    "time_s": "simulated time at the end [s]",
}


@dataclass(frozen=True)
class Job:
    """One episode to run.

    Attributes:
        map: preset name or map_server yaml path, as given.
        map_label: the short name used in keys, tables and file names (preset name or the
            yaml's stem).
        robots, coordination, seed: the env's ``num_robots``, ``coordination`` and reset seed.
        method: coordinator spec, ``name`` or ``name:ARG`` (``policies.make(name, path=ARG)``).
        time_s: ``max_time_s`` [s].
        env: further env settings.
        save_map: return the final merged map (the first seed of each setting, for the figures).
    """

    map: str
    map_label: str
    robots: int
    coordination: str
    method: str
    seed: int
    time_s: float
    env: dict[str, Any] = field(default_factory=dict)
    save_map: bool = False

    @property
    def key(self) -> str:
        """Identity of the episode: every field that changes its outcome, as canonical JSON.

        ``env`` is the env settings the episode runs with beyond the other fields: the
        method's declared ones (``method_env_settings``) under the job's own. For a method
        that declares none (every method but ``explore_lite``) that is ``self.env``, so the
        keys of its earlier records stay as they were; ``explore_lite``'s keys gained
        ``retarget_period_s`` when it began to retarget, so a resumed sweep runs its episodes
        again instead of keeping records of the method without retargeting."""
        fields = {
            "map": self.map_label,
            "robots": self.robots,
            "coordination": self.coordination,
            "method": self.method,
            "seed": self.seed,
            "time_s": self.time_s,
            "env": jsonable(self.env_settings),
        }
        return json.dumps(fields, sort_keys=True, separators=(",", ":"))

    @property
    def env_settings(self) -> dict[str, Any]:
        """The env settings the episode runs with beyond the other fields: the method's
        declared ones, then ``env`` over them (explicit settings win)."""
        return {**method_env_settings(self.method), **self.env}

    @property
    def setting(self) -> tuple[str, int, str]:
        """(map_label, robots, coordination): the cell of a table that methods are compared in."""
        return (self.map_label, self.robots, self.coordination)

    def as_dict(self) -> dict[str, Any]:
        return jsonable(dataclasses.asdict(self))


def method_env_settings(spec: str) -> dict[str, Any]:
    """The env settings the method of ``spec`` declares (``policies.env_settings``); {} for a
    spec or name that is not valid (running the job reports that)."""
    try:
        return policies.env_settings(parse_method(spec)[0])
    except ConfigError:
        return {}


def make_coordinator(spec: str, seed: int) -> Any:
    """The coordinator of a method spec; one that takes a ``seed`` gets the episode's seed,
    so a seeded method (``random``) varies over the sweep's seeds as the env does."""
    name, params = parse_method(spec)
    coordinator = policies.make(name, **params)
    if "seed" in inspect.signature(type(coordinator).__init__).parameters:
        coordinator = policies.make(name, seed=seed, **params)
    return coordinator


class _CoverageProbe:
    """Samples the merged map's coverage every ``period_s`` simulated seconds.

    The env's ``step`` runs many ticks between decision points, so the probe is one of the
    simulation's ``tick_listeners``; as a listener of ``policies.run_episode`` it takes its
    first sample after reset. It only reads state (``probes.coverage_sample``: no
    feature-matching update, which would change the episode). It keeps no reference to the
    simulation, which holds it: a cycle would keep the finished episode's maps alive.
    """

    def __init__(self, sim: Any, period_s: float, area_m2: float | None = None) -> None:
        self.period_s = period_s
        self.area_m2 = area_m2
        self.time_s: list[float] = []
        self.coverage: list[float] = []
        self.explored_m2: list[float] = []
        self.coverage_paper: list[float] = []  # with area_m2 only
        self._next_s = 0.0
        sim.tick_listeners.append(self._after_tick)

    def _after_tick(self, sim: Any) -> None:
        if sim.time_s + 1e-9 >= self._next_s:
            self.sample(sim)

    def sample(self, sim: Any) -> None:
        cells = probes.merged_cells(sim)
        time_s, coverage, explored_m2 = probes.coverage_sample(sim, cells)
        self.time_s.append(time_s)
        self.coverage.append(coverage)
        self.explored_m2.append(explored_m2)
        if self.area_m2 is not None:
            self.coverage_paper.append(
                metrics.coverage_paper(cells, sim.world.resolution_m, self.area_m2)
            )
        self._next_s = (math.floor(time_s / self.period_s + 1e-9) + 1) * self.period_s


def run_job(job: Job) -> tuple[dict[str, Any], np.ndarray | None]:
    """Run ``job``; returns its record and, when ``job.save_map``, the final merged cells.

    Never raises for a failing episode (an ``Exception``): the record says ``failed`` with the
    error, so one bad episode does not stop a sweep.
    """
    started = time.perf_counter()
    timing = {
        "started_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "host": platform.node(),
        "pid": os.getpid(),
    }
    record: dict[str, Any] = {"key": job.key, "job": job.as_dict(), "status": "ok", "error": None}
    merged_cells = None
    try:
        body, merged_cells = _simulate(job)
        record.update(body)
    except Exception as err:  # a failed episode is data for the report, not a crash
        record.update(
            status="failed",
            error=f"{type(err).__name__}: {err}",
            traceback=traceback.format_exc(limit=8),
        )
    record.setdefault("settings", {}).update(time_s=job.time_s, code_version=code_version())
    timing["wall_s"] = time.perf_counter() - started
    record["timing"] = timing
    return jsonable(record), (merged_cells if job.save_map else None)


def _simulate(job: Job) -> tuple[dict[str, Any], np.ndarray]:
    env = acslam_env.parallel_env(
        map=job.map,
        num_robots=job.robots,
        coordination=job.coordination,
        max_time_s=job.time_s,
        **job.env_settings,
    )
    coordinator = make_coordinator(job.method, job.seed)
    sim = env.unwrapped.sim
    area_m2 = paper_area_m2(env.unwrapped.config.map)
    probe = _CoverageProbe(sim, SAMPLE_PERIOD_S, area_m2)

    def first_sample(transition: policies.Transition) -> None:
        if transition.after_reset:
            probe.sample(sim)

    outcome = policies.run_episode(env, coordinator, job.seed, listeners=[first_sample])
    infos, decisions = outcome.infos, outcome.decisions
    if probe.time_s[-1] < sim.time_s - 1e-9:
        probe.sample(sim)
    merged = env.unwrapped.decision.merged
    world = sim.world
    known = probes.known_in_world(sim)
    agents = env.unwrapped.possible_agents
    ate = [infos[a]["ate_m"] for a in agents]
    closures = [infos[a]["loop_closures"] for a in agents]
    distances = [robot.distance_m for robot in sim.robots]
    t = np.asarray(probe.time_s)
    c = np.asarray(probe.coverage)
    management = None
    if hasattr(coordinator, "decisions"):
        management = {
            name: [d[name] for d in coordinator.decisions]
            for name in ("points_before", "points_after", "per_unk", "rad_m", "merge_timeout")
        }
    server = env.unwrapped.server
    final = {
        "coverage": metrics.coverage(merged.cells, sim.reachable),
        "explored_m2": metrics.explored_area_m2(merged.cells, merged.resolution_m),
        "t50_s": metrics.time_to_coverage_s(t, c, COVERAGE_LEVELS[0]),
        "t90_s": metrics.time_to_coverage_s(t, c, COVERAGE_LEVELS[1]),
        "distance_m": float(sum(distances)),
        "overlap_m2": metrics.overlap_area_m2(known, world.resolution_m),
        "overlap_share": metrics.overlap_share(known),
        **metrics.map_quality_scores(merged.cells, world.cells, sim.reachable, world.resolution_m),
        "team_ate_m": infos[agents[0]]["team_ate_m"],
        "loop_closures": int(sum(closures)),
        "points_evaluated": server.points_evaluated,
        "reward_calls": server.reward_calls,
        "requests": server.requests,
        "merge_timeouts": server.merge_timeouts,
        "points_reduction": (
            points_reduction(management["points_before"], management["points_after"])
            if management
            else None
        ),
        "decisions": decisions,
        "time_s": float(sim.time_s),
    }
    series = {"time_s": probe.time_s, "coverage": probe.coverage, "explored_m2": probe.explored_m2}
    if area_m2 is not None:  # the paper's maps: its scripts' measures
        final["coverage_paper"] = metrics.coverage_paper(merged.cells, merged.resolution_m, area_m2)
        cropped = metrics.paper_compat_scores(
            metrics.map_saver_image(merged.cells),
            metrics.map_saver_image(world.cells),
            crop_known=True,
        )
        final.update({f"{name}_cropped": value for name, value in cropped.items()})
        series["coverage_paper"] = probe.coverage_paper
    body = {
        "settings": {
            "env": dataclasses.asdict(env.unwrapped.config),
            "method_env": {
                name: value
                for name, value in method_env_settings(job.method).items()
                if name not in job.env
            },
            "method": _parameters(coordinator),
        },
        "metrics": final,
        "series": series,
        "management": management,
        "robots": {
            "distance_m": distances,
            "ate_m": ate,
            "loop_closures": closures,
            "activity_s": {
                name: [float(robot.activity_s[i]) for robot in sim.robots]
                for i, name in enumerate(ACTIVITIES)
            },
        },
    }
    return body, merged.cells


def _parameters(coordinator: Any) -> dict[str, Any]:
    """The coordinator's constructor parameters as it stores them (same-named attributes)."""
    names = inspect.signature(type(coordinator).__init__).parameters
    return {n: getattr(coordinator, n) for n in names if n != "self" and hasattr(coordinator, n)}


def jsonable(value: Any) -> Any:
    """``value`` with NumPy values, tuples and paths made plain JSON; NaN and ±inf -> None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, np.integer, np.floating)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def failed_record(job: Job, error: str, **timing: Any) -> dict[str, Any]:
    """The record of an episode that produced none itself (its worker died, say)."""
    return jsonable(
        {
            "key": job.key,
            "job": job.as_dict(),
            "status": "failed",
            "error": error,
            "settings": {"time_s": job.time_s, "code_version": code_version()},
            "timing": timing,
        }
    )


@functools.cache
def code_version() -> str:
    """The code that runs the episodes: ``git <describe>`` of the checkout ``evaluate`` is run
    from (``git describe --always --dirty``), else ``acslam-env <version>`` of the package."""
    root = Path(__file__).resolve().parent.parent
    if (root / ".git").exists():
        try:
            described = subprocess.run(
                ["git", "describe", "--always", "--dirty"],
                cwd=root,
                capture_output=True,
                text=True,
                timeout=30,
                check=True,
            )
        except (OSError, subprocess.SubprocessError):
            pass  # no git, or not a repository after all: fall back to the package version
        else:
            return f"git {described.stdout.strip()}"
    return f"acslam-env {acslam_env.__version__}"
