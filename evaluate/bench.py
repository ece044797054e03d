"""``python -m evaluate bench [--quick] [--json FILE] [--only SECTION ...]``: the speed benchmark.

Every figure is measured in this process, pinned to one CPU while the benchmark runs (no worker
processes; the Willow Garage episode runs in one child process, pinned the same way, so that its
peak memory is its own), after the compiled (numba) kernels were warmed up by short episodes on
``small``. Each figure is the median of several runs (``runs`` in the JSON); a latency is the
median (and 95th percentile) over the decisions of its episodes.

Sections (``--only`` picks some) and their figures:

- ``lidar``: rays per second of ``Lidar.scan`` (ground-truth ray casting plus range noise),
  batched over 3 robots, 360 beams, 8 m, on the 0.05 m ``hospital`` grid, from random free
  poses; in the same run, the rays per second of the dense brute-force reference caster
  (``sensors.lidar.reference_first_hit_cells``: every beam marched in 0.01-cell steps) on the
  same poses, their ratio, and the share of beams whose first wall cell both agree on.
- ``mapping``: scans per second of ``LogOddsMap.integrate`` (one 360-beam scan into a map of the
  ``hospital`` grid's size).
- ``sim``: the whole simulation, 3 robots on ``hospital``, ``slam="pose_graph"``, driven by the
  cheap ``frontier`` coordinator with ``done_coverage=1`` (the episode runs to its time limit
  unless no frontier is left). A **tick** is one ``Simulation.tick()``: ``dt_s`` of simulated
  time for every robot (motion, odometry, keyframe scans, mapping, SLAM, goal checks);
  **robot-ticks/s** = ticks/s x robots. Two throughputs: (a) **ticks only**, the wall time
  inside ``Simulation.tick`` (the ticks between decision points; the target is
  judged on this one); (b) **whole episode**, the wall time of ``env.reset`` and of every
  ``env.step`` and ``coordinator.act``, decisions included. Then the **share of time** of each
  part in one more such episode whose methods are wrapped with timers for that run only
  (exclusive times: a part's time leaves out the time of the other parts it calls), as a
  percentage of that episode's wall time: lidar (``Lidar.scan``), mapping
  (``LogOddsMap.integrate`` outside map corrections), SLAM optimisation (``PoseGraph.optimize``),
  map rebuild (``Simulation.correct_map`` / ``LogOddsMap.move_scans``, with the integrations they
  make), merge (``Simulation.decide`` / ``merged_logodds``), frontier detection
  (``Simulation.candidates``), planning (``Navigator.plan``, ``blocked``, ``replan``,
  ``assign``), coordinator (``coordinator.act`` less the server calls it makes), and, to
  locate the rest: server services, the SLAM front end (``GraphSLAM.update`` / ``add_scan``:
  odometry, keyframes, loop-closure search), the rest of the ticks (robot motion, goal checks),
  the rest of the decisions (coverage, unknown fraction), observations and infos, and what is
  left (reset, ``env.step`` bookkeeping). A method that is not found (the simulator changes) is
  reported and its time falls into the parts around it.
- ``decisions``: per scripted coordinator (``policies.scripted()``; ``rl`` needs a model), 3
  robots on ``hospital``: a **decision** is one decision point, ``Simulation.decide`` (merged
  map, candidate table, one path search per idle robot) plus the ``coordinator.act`` that
  answers it; latency median and p95 [ms] over the decisions of the episode, and decisions/s =
  decisions / their summed latency.
- ``willow``: wall time (env construction, reset, every step and act) and peak memory
  (``ru_maxrss`` of the child process, which also ran a short warm-up episode) of a 1200 s,
  3-robot ``acslam`` episode on the shipped ``willow_garage`` map (``--willow-map`` YAML for
  another; left out when the file is not there), env defaults otherwise.
- ``scaling``: robot-ticks/s (ticks only, as in ``sim``) for 1, 2, 4, 8 and 16 robots on
  ``office`` (all starting within 4 m of one another: the default 1 m has no room for 16), and
  for 3 robots on office plans of about 150 (``small``), 1200 (procedural, seed
  2), 2000 (``office``) and 8000 m² (procedural, seed 2); the output gives each plan's free area.

``--quick`` (the CI smoke test) runs every section with fewer runs and shorter episodes, and the
Willow episode for 60 simulated seconds: a shortened figure is marked ``*`` and its target is
not judged when the shortening changes what it means (the Willow figures). ``--json FILE``
writes one object: ``machine`` (CPU, cores, Python and library versions, the load average at
the start and end: other work on the machine slows every figure), ``quick``,
``settings``, ``figures`` (``key -> {label, value, unit, target: {op, value} | null, met,
runs, shortened, note}``; ``met`` is null where there is no target or it is not judged) and
``missing`` (methods not found for the time shares), ``share_by_method`` (the same shares
per wrapped method, largest first).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acslam_env.sensors.lidar import reference_first_hit_cells
from acslam_env.world import shipped_map_path

REPO_ROOT = Path(__file__).resolve().parents[1]
WILLOW_YAML = shipped_map_path("willow_garage")
SECTIONS = ("lidar", "mapping", "sim", "decisions", "willow", "scaling")
CHEAP_COORDINATOR = "frontier"  # drives the throughput episodes
SEED = 0
SIM_MAP, SIM_ROBOTS = "hospital", 3
LIDAR_BEAMS, LIDAR_RANGE_M = 360, 8.0
SCALING_ROBOTS = (1, 2, 4, 8, 16)
SCALING_ROBOTS_MAP = "office"
SCALING_START_SPREAD_M = 4.0  # the env's default (1 m) has no room for 16 robots
# (nominal free area [m²], map): a preset name, or ("office", area) for a procedural plan.
SCALING_MAPS: tuple[tuple[int, str | tuple[str, float]], ...] = (
    (150, "small"), (1200, ("office", 1200.0)), (2000, "office"), (8000, ("office", 8000.0)))
PROCEDURAL_SEED = 2

# Targets (issue 6): this 2-core machine, one core, medians.
TARGET_ROBOT_TICKS_PER_S = 2000.0
TARGET_WILLOW_WALL_S = 10.0
TARGET_WILLOW_PEAK_MIB = 1024.0  # 1 GB, read as 1 GiB
TARGET_ROBOTS_RATIO = 0.7  # 16 robots against 1
TARGET_MAP_RATIO = 0.7  # 8000 m² against 1200 m²
TARGET_ACSLAM_LATENCY_MS = 20.0


@dataclass(frozen=True)
class Budget:
    """How much each section measures: runs per figure and simulated seconds per episode."""

    micro_runs: int  # runs of the lidar / mapping micro-benchmarks
    lidar_batches: int  # 3-robot scans per lidar run
    reference_batches: int  # 3-robot scans per reference-caster run
    mapping_scans: int  # scans per mapping run
    sim_runs: int
    sim_time_s: float
    share_time_s: float
    decision_time_s: float
    willow_time_s: float
    willow_runs: int  # at most; runs stop once they took more than willow_budget_s
    willow_budget_s: float
    willow_timeout_s: float
    scaling_runs: int
    scaling_time_s: float
    warmup_time_s: float


FULL = Budget(micro_runs=7, lidar_batches=200, reference_batches=1, mapping_scans=600,
              sim_runs=3, sim_time_s=300.0, share_time_s=300.0, decision_time_s=180.0,
              willow_time_s=1200.0, willow_runs=3, willow_budget_s=40.0, willow_timeout_s=400.0,
              scaling_runs=3, scaling_time_s=90.0, warmup_time_s=20.0)
QUICK = Budget(micro_runs=3, lidar_batches=60, reference_batches=1, mapping_scans=150,
               sim_runs=1, sim_time_s=60.0, share_time_s=60.0, decision_time_s=30.0,
               willow_time_s=60.0, willow_runs=1, willow_budget_s=0.0, willow_timeout_s=120.0,
               scaling_runs=1, scaling_time_s=15.0, warmup_time_s=10.0)


# ------------------------------------------------------------------------------ figures
@dataclass(frozen=True)
class Target:
    op: str  # ">=" or "<="
    value: float

    def met(self, value: float) -> bool:
        return value >= self.value if self.op == ">=" else value <= self.value

    def __str__(self) -> str:
        return f"{self.op} {_fmt(self.value)}"


@dataclass
class Figure:
    """One measured figure; ``met`` is None without a target, a value, or when not judged."""

    key: str
    label: str
    value: float | None
    unit: str
    target: Target | None = None
    runs: int = 1
    shortened: bool = False
    judged: bool = True  # False: the target does not apply to this (shortened) measurement
    note: str = ""

    @property
    def met(self) -> bool | None:
        if self.target is None or self.value is None or not self.judged:
            return None
        return bool(self.target.met(self.value))

    def to_json(self) -> dict[str, Any]:
        return {"label": self.label, "value": _finite_or_none(self.value), "unit": self.unit,
                "target": None if self.target is None else asdict(self.target),
                "met": self.met, "runs": self.runs, "shortened": self.shortened,
                "note": self.note}


def _finite_or_none(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return float(value)


def _fmt(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    if abs(value) >= 1e7:
        return f"{value:.3g}"
    if abs(value) >= 100:
        return f"{value:,.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}" if abs(value) >= 0.01 or value == 0 else f"{value:.1e}"


class Report:
    """Collects the figures and prints each as it comes."""

    def __init__(self, quick: bool, out: Callable[[str], None] = print) -> None:
        self.quick = quick
        self.figures: dict[str, Figure] = {}
        self.missing: list[str] = []
        self.methods: dict[str, float] = {}  # time shares per wrapped method [%]
        self.notes: list[str] = []
        self._out = out

    def section(self, title: str) -> None:
        self._out(f"\n{title}")

    def line(self, text: str) -> None:
        self._out(f"  {text}")

    def add(self, figure: Figure) -> Figure:
        self.figures[figure.key] = figure
        label = figure.label + (" *" if figure.shortened else "")
        verdict = {True: "met", False: "NOT MET", None: ""}[figure.met]
        if figure.target is not None and figure.met is None:
            verdict = "not judged" if figure.value is not None else "no value"
        target = f"target {figure.target}" if figure.target is not None else ""
        text = f"  {label:<62} {_fmt(figure.value):>12} {figure.unit:<10} {target:<16} {verdict}"
        if figure.note and len(figure.note) <= 40:
            text = f"{text.rstrip()}  ({figure.note})"
        self._out(text.rstrip())
        if figure.note and len(figure.note) > 40:
            self._out(f"      ({figure.note})")
        return figure


# ------------------------------------------------------------------------------ helpers
def _timed(fn: Callable[[], Any]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values)) if values else math.nan


@contextlib.contextmanager
def _one_core() -> Iterator[int | None]:
    """Pin this process (and its children) to one CPU for the duration; yields that CPU."""
    if not hasattr(os, "sched_setaffinity"):
        yield None
        return
    before = os.sched_getaffinity(0)
    cpu = min(before)
    os.sched_setaffinity(0, {cpu})
    try:
        yield cpu
    finally:
        os.sched_setaffinity(0, before)


def machine_info(pinned_cpu: int | None) -> dict[str, Any]:
    """CPU model, cores and the versions that matter for speed."""
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions: dict[str, str | None] = {}
    for name, module in (("numpy", "numpy"), ("numba", "numba"), ("scipy", "scipy"),
                         ("opencv", "cv2")):
        try:
            versions[name] = __import__(module).__version__
        except (ImportError, AttributeError):
            versions[name] = None
    return {"cpu": cpu, "cores": os.cpu_count(), "pinned_cpu": pinned_cpu,
            "load_average_at_start": _load_average(),
            "platform": platform.platform(), "python": platform.python_version(), **versions}


def _load_average() -> list[float] | None:
    """1, 5, 15-minute load averages: other work on the machine slows every figure."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _free_poses(world, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) poses at the centres of random free cells, random yaw."""
    rows, cols = np.nonzero(world.free_mask())
    pick = rng.integers(0, len(rows), size=count)
    res = world.resolution_m
    x = world.origin_xy_m[0] + (cols[pick] + 0.5) * res
    y = world.origin_xy_m[1] + (rows[pick] + 0.5) * res
    return np.stack([x, y, rng.uniform(-np.pi, np.pi, size=count)], axis=1)


def _first_hit_cells(ranges, hits, resolution_m, origin_xy_m, pose, angles_rad) -> np.ndarray:
    """(B, 2) the cell each beam of a noise-free scan stopped in, (-1, -1) for no hit."""
    t = ranges / resolution_m + 1e-6  # just past the cell boundary the beam stopped at
    px = (pose[0] - origin_xy_m[0]) / resolution_m
    py = (pose[1] - origin_xy_m[1]) / resolution_m
    theta = pose[2] + angles_rad
    out = np.stack([np.floor(py + t * np.sin(theta)), np.floor(px + t * np.cos(theta))],
                   1).astype(np.int64)
    out[~hits] = -1
    return out


def _env(map_spec: str, robots: int, time_s: float, **settings: Any):
    import acslam_env

    return acslam_env.parallel_env(map=map_spec, num_robots=robots, slam="pose_graph",
                                   max_time_s=time_s, **settings)


@dataclass
class EpisodeStats:
    robots: int
    ticks: int
    wall_s: float  # reset + every step and act
    tick_s: float  # inside Simulation.tick
    steps: int
    sim_time_s: float
    decide_s: list[float] = field(default_factory=list)  # per decision: decide + act

    @property
    def robot_ticks_per_s(self) -> float:
        return self.robots * self.ticks / self.tick_s if self.tick_s > 0 else math.nan

    @property
    def episode_robot_ticks_per_s(self) -> float:
        return self.robots * self.ticks / self.wall_s if self.wall_s > 0 else math.nan


def run_episode(map_spec: str, robots: int, time_s: float, coordinator: str = CHEAP_COORDINATOR,
                seed: int = SEED, latencies: bool = False,
                instrument: Callable[[Any, Any], None] | None = None,
                **settings: Any) -> EpisodeStats:
    """One episode; times the ticks (``Simulation.tick``) and, with ``latencies``, every
    decision (``Simulation.decide`` + ``act``). ``instrument(env, coordinator)`` runs before
    reset."""
    import policies

    settings.setdefault("done_coverage", 1.0)
    env = _env(map_spec, robots, time_s, **settings)
    base = env.unwrapped
    sim = base.sim
    agent = policies.make(coordinator)
    tick_s = [0.0]
    tick = sim.tick

    @functools.wraps(tick)
    def timed_tick(*args, **kwargs):
        start = time.perf_counter()
        try:
            return tick(*args, **kwargs)
        finally:
            tick_s[0] += time.perf_counter() - start

    sim.tick = timed_tick
    decisions: list[float] = []
    pending = [0.0]
    decide = sim.decide  # the simulation's decision point
    if latencies:
        def timed_decide(*args, **kwargs):
            start = time.perf_counter()
            try:
                return decide(*args, **kwargs)
            finally:
                pending[0] = time.perf_counter() - start

        sim.decide = timed_decide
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
    start = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    agent.reset(env)
    steps = 0
    while env.agents:
        obs, _, _, _, infos = env.step(agent.act(obs, infos))
        steps += 1
    wall = time.perf_counter() - start
    ticks = round(sim.time_s / base.config.dt_s)
    return EpisodeStats(robots, ticks, wall, tick_s[0],
                        steps, float(sim.time_s), decisions)


def _coordinators() -> list[str]:
    import policies

    return list(policies.scripted())


def warm_up(budget: Budget, report: Report) -> None:
    """Compile the numba kernels (first calls compile or load from cache) with a short episode
    of every scripted coordinator on ``small``."""
    start = time.perf_counter()
    for name in _coordinators():
        run_episode("small", 3, budget.warmup_time_s, coordinator=name)
    report.line(f"warm-up: {time.perf_counter() - start:.1f} s (short episodes on 'small')")


# ------------------------------------------------------------------------------ sections
def _lidar_setup():
    """(world, lidar, rng): the ``SIM_MAP`` preset and the benchmark's lidar on it."""
    from acslam_env.sensors import Lidar, LidarSpec
    from acslam_env.world import make_preset

    world = make_preset(SIM_MAP)
    lidar = Lidar(world, LidarSpec(beams=LIDAR_BEAMS, range_m=LIDAR_RANGE_M))
    return world, lidar, np.random.default_rng(SEED)


def bench_lidar(budget: Budget, report: Report) -> None:
    report.section(f"lidar: {SIM_ROBOTS} robots x {LIDAR_BEAMS} beams, {LIDAR_RANGE_M:g} m, "
                   f"0.05 m grid ('{SIM_MAP}')")
    world, lidar, rng = _lidar_setup()
    poses = _free_poses(world, SIM_ROBOTS * budget.lidar_batches, rng).reshape(-1, SIM_ROBOTS, 3)
    lidar.scan(poses[0], rng)  # compile

    def scans() -> None:
        for batch in poses:
            lidar.scan(batch, rng)

    occupied = np.ascontiguousarray(world.occupied_mask())
    angles = lidar.angles_rad
    ref_poses = poses[: budget.reference_batches].reshape(-1, 3)

    def reference() -> None:
        for pose in ref_poses:
            reference_first_hit_cells(occupied, world.resolution_m, world.origin_xy_m, pose,
                                      angles, LIDAR_RANGE_M)

    fast_s, ref_s = [], []
    for _ in range(budget.micro_runs):  # interleaved: both see the same machine state
        fast_s.append(_timed(scans))
        ref_s.append(_timed(reference))
    rays = poses.shape[0] * poses.shape[1] * LIDAR_BEAMS
    fast = rays / _median(fast_s)
    ref = len(ref_poses) * LIDAR_BEAMS / _median(ref_s)
    report.add(Figure("lidar.rays_per_s", "rays/s (Lidar.scan, batched)", fast, "rays/s",
                      runs=budget.micro_runs, shortened=report.quick))
    report.add(Figure("lidar.reference_rays_per_s", "rays/s of the dense brute-force reference",
                      ref, "rays/s", runs=budget.micro_runs, shortened=report.quick))
    report.add(Figure("lidar.speedup_vs_reference", "ratio: Lidar.scan / dense reference",
                      fast / ref, "x", runs=budget.micro_runs, shortened=report.quick))
    agree = _lidar_agreement(world, occupied, angles, ref_poses)
    report.add(Figure("lidar.reference_agreement", "beams whose first wall cell agrees with it",
                      agree, "%", note="noise-free cast_rays against the reference"))


def _lidar_agreement(world, occupied, angles, poses) -> float:
    from acslam_env.sensors.lidar import cast_rays

    same = total = 0
    for pose in poses:
        ranges, hits = cast_rays(occupied, world.resolution_m, world.origin_xy_m, pose[None],
                                 angles, LIDAR_RANGE_M)
        mine = _first_hit_cells(ranges[0], hits[0], world.resolution_m, world.origin_xy_m, pose,
                                angles)
        ref = reference_first_hit_cells(occupied, world.resolution_m, world.origin_xy_m, pose,
                                        angles, LIDAR_RANGE_M)
        same += int(np.all(mine == ref, axis=1).sum())
        total += len(angles)
    return 100.0 * same / total


def bench_mapping(budget: Budget, report: Report) -> None:
    from acslam_env.slam.occupancy import LogOddsMap

    report.section(f"scan integration: LogOddsMap.integrate, {LIDAR_BEAMS} beams, "
                   f"{LIDAR_RANGE_M:g} m, a '{SIM_MAP}'-sized map")
    world, lidar, rng = _lidar_setup()
    poses = _free_poses(world, budget.mapping_scans, rng)
    ranges, hits = lidar.scan(poses, rng)
    ranges = ranges.astype(np.float32)  # as the SLAM stores its keyframe scans
    angles = lidar.angles_rad

    def new_map() -> LogOddsMap:
        return LogOddsMap(world.shape, world.resolution_m, world.origin_xy_m)

    new_map().integrate(poses[0], angles, ranges[0], hits[0])  # compile
    times = []
    for _ in range(budget.micro_runs):
        lmap = new_map()
        start = time.perf_counter()
        for k in range(len(poses)):
            lmap.integrate(poses[k], angles, ranges[k], hits[k])
        times.append(time.perf_counter() - start)
    report.add(Figure("mapping.scans_per_s", "scans/s integrated into the occupancy grid",
                      len(poses) / _median(times), "scans/s", runs=budget.micro_runs,
                      shortened=report.quick))


def bench_sim(budget: Budget, report: Report) -> None:
    report.section(f"whole simulation: {SIM_ROBOTS} robots on '{SIM_MAP}', slam=pose_graph, "
                   f"'{CHEAP_COORDINATOR}' coordinator, {budget.sim_time_s:g} s episodes")
    runs = [run_episode(SIM_MAP, SIM_ROBOTS, budget.sim_time_s) for _ in range(budget.sim_runs)]
    short = report.quick
    n = len(runs)
    ticks_per_s = _median([r.ticks / r.tick_s for r in runs])
    report.add(Figure("sim.ticks_per_s", "(a) ticks/s, ticks only", ticks_per_s, "ticks/s",
                      runs=n, shortened=short))
    report.add(Figure("sim.robot_ticks_per_s", "(a) robot-ticks/s, ticks only",
                      _median([r.robot_ticks_per_s for r in runs]), "rt/s",
                      Target(">=", TARGET_ROBOT_TICKS_PER_S), runs=n, shortened=short))
    report.add(Figure("sim.episode_ticks_per_s", "(b) ticks/s, whole episode incl. decisions",
                      _median([r.ticks / r.wall_s for r in runs]), "ticks/s", runs=n,
                      shortened=short))
    report.add(Figure("sim.episode_robot_ticks_per_s",
                      "(b) robot-ticks/s, whole episode incl. decisions",
                      _median([r.episode_robot_ticks_per_s for r in runs]), "rt/s", runs=n,
                      shortened=short))
    report.add(Figure("sim.episode_wall_s", f"wall time of one {budget.sim_time_s:g} s episode",
                      _median([r.wall_s for r in runs]), "s", runs=n, shortened=short,
                      note=f"{runs[0].ticks} ticks, {runs[0].steps} decisions"))
    unprofiled_s = _median([r.wall_s for r in runs])
    _bench_shares(budget, report, unprofiled_s if budget.share_time_s == budget.sim_time_s
                  else None)


# Parts of the time shares: key, label, [(module, class, [method names])]. Exclusive times.
SHARE_PARTS: tuple[tuple[str, str, tuple[tuple[str, str, tuple[str, ...]], ...]], ...] = (
    ("lidar", "lidar (Lidar.scan)",
     (("acslam_env.sensors.lidar", "Lidar", ("scan",)),)),
    ("mapping", "mapping (LogOddsMap.integrate, outside corrections)",
     (("acslam_env.slam.occupancy", "LogOddsMap", ("integrate",)),)),
    ("slam_optimisation", "SLAM optimisation (PoseGraph.optimize)",
     (("acslam_env.slam.pose_graph", "PoseGraph", ("optimize",)),)),
    ("map_rebuild", "map rebuild after a correction (correct_map)",
     (("acslam_env.simulation", "Simulation", ("correct_map",)),
      ("acslam_env.slam.occupancy", "LogOddsMap", ("move_scans",)))),
    ("merge", "merge (MapMerger.merged_logodds)",
     (("acslam_env.slam.merge", "MapMerger", ("merged_logodds",)),)),
    ("frontiers", "frontier detection (Simulation.candidates)",
     (("acslam_env.simulation", "Simulation", ("candidates",)),)),
    ("planning", "planning (Navigator.plan, blocked, replan, assign)",
     (("acslam_env.navigation", "Navigator", ("plan", "blocked", "replan", "assign")),)),
    ("coordinator", "coordinator (act, less its server calls)", ()),
    ("server", "server services (less their planning)",
     (("acslam_env.server", "Server",
       ("reward_matrix", "path_lengths_m", "merged_map", "merged_points", "own_candidates",
        "estimated_pose")),)),
    ("slam_front_end", "SLAM front end (GraphSLAM.update / add_scan)",
     (("acslam_env.slam.graph_slam", "GraphSLAM", ("update", "add_scan")),)),
    ("tick_other", "rest of the ticks (motion, odometry, goal checks)",
     (("acslam_env.simulation", "Simulation", ("tick",)),)),
    ("decision_other", "rest of the decisions (coverage, unknown fraction)",
     (("acslam_env.simulation", "Simulation", ("decide",)),)),
    ("env_other", "observations and infos",
     (("acslam_env.env", "ACSlamEnv", ("_observations", "_infos")),)),
)
REQUIRED_PARTS = ("lidar", "mapping", "slam_optimisation", "map_rebuild", "merge", "frontiers",
                  "planning", "coordinator")
# Calls of a part made inside these parts count as theirs (integrations of a map correction).
SHARE_INHERIT = {"mapping": ("map_rebuild",)}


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
        """Wrap the methods of ``SHARE_PARTS`` on their classes; undone on exit. Names not
        found are appended to ``missing``."""
        import importlib

        undo: list[tuple[type, str, Any]] = []
        try:
            for part, _, targets in SHARE_PARTS:
                for module_name, class_name, names in targets:
                    try:
                        cls = getattr(importlib.import_module(module_name), class_name)
                    except (ImportError, AttributeError):
                        missing.append(f"{module_name}.{class_name} ({part})")
                        continue
                    for name in names:
                        original = cls.__dict__.get(name)
                        if not callable(original):
                            missing.append(f"{class_name}.{name} ({part})")
                            continue
                        setattr(cls, name, self.wrap(original, part, SHARE_INHERIT.get(part, ())))
                        undo.append((cls, name, original))
                        self.wrapped.add(part)
            yield self
        finally:
            for cls, name, original in reversed(undo):
                setattr(cls, name, original)


def _bench_shares(budget: Budget, report: Report, unprofiled_s: float | None) -> None:
    profiler = Profiler()
    missing: list[str] = []

    def instrument(env, coordinator) -> None:
        coordinator.act = profiler.wrap(coordinator.act, "coordinator")
        profiler.wrapped.add("coordinator")

    with profiler.installed(missing):
        stats = run_episode(SIM_MAP, SIM_ROBOTS, budget.share_time_s, instrument=instrument)
    # ``missing`` holds alternative names too (of the map rebuild, say): only a part with no
    # method found at all is reported.
    absent = [part for part, _, targets in SHARE_PARTS
              if targets and part not in profiler.wrapped]
    report.missing.extend(m for m in missing if m.rsplit("(", 1)[1].rstrip(")") in absent)
    overhead = (f"; unprofiled {unprofiled_s:.2f} s" if unprofiled_s is not None else "")
    report.line(f"share of time per part, one profiled {budget.share_time_s:g} s episode "
                f"({stats.wall_s:.2f} s wall{overhead}), exclusive times, % of its wall time:")
    wall = stats.wall_s
    accounted = 0.0
    for part, label, _ in SHARE_PARTS:
        seconds = profiler.totals.get(part, 0.0)
        accounted += seconds
        note = ""
        if part not in profiler.wrapped:
            note = "method not found: its time is in the parts around it"
        elif part in REQUIRED_PARTS and profiler.calls.get(part, 0) == 0:
            note = "not called in this episode"
        report.add(Figure(f"sim.share.{part}", "  " + label, 100.0 * seconds / wall, "%",
                          shortened=report.quick,
                          note=note or f"{profiler.calls.get(part, 0)} calls, {seconds:.2f} s"))
    report.add(Figure("sim.share.rest", "  rest (reset, env.step bookkeeping, loop)",
                      100.0 * max(wall - accounted, 0.0) / wall, "%", shortened=report.quick))
    report.add(Figure("sim.share.profiled_wall_s", "  wall time of the profiled episode", wall,
                      "s", shortened=report.quick))
    ranked = sorted(profiler.by_method.items(), key=lambda item: -item[1])
    report.methods = {name: 100.0 * seconds / wall for name, seconds in ranked}
    top = ", ".join(f"{name} {share:.1f} %" for name, share in list(report.methods.items())[:8])
    for text in textwrap.wrap("top methods: " + top, width=96, subsequent_indent="    "):
        report.line(text)
    if absent:
        report.line("parts with no method found (their time is in the parts around them): "
                    + ", ".join(absent))


def bench_decisions(budget: Budget, report: Report) -> None:
    report.section(f"decisions: {SIM_ROBOTS} robots on '{SIM_MAP}', async, "
                   f"{budget.decision_time_s:g} s episodes; latency = decide + act")
    for name in _coordinators():
        stats = run_episode(SIM_MAP, SIM_ROBOTS, budget.decision_time_s, coordinator=name,
                            latencies=True)
        lat_ms = np.asarray(stats.decide_s) * 1000.0
        n = len(lat_ms)
        if n:
            median, p95 = float(np.median(lat_ms)), float(np.percentile(lat_ms, 95))
            per_s = n / (lat_ms.sum() / 1000.0)
        else:
            median = p95 = per_s = math.nan
        target = (Target("<=", TARGET_ACSLAM_LATENCY_MS) if name == "acslam" else None)
        note = f"{n} decisions"
        report.add(Figure(f"decisions.{name}.per_s", f"{name}: decisions/s", per_s, "1/s",
                          runs=n, shortened=report.quick, note=note))
        report.add(Figure(f"decisions.{name}.latency_median_ms", f"{name}: latency, median",
                          median, "ms", target, runs=n, shortened=report.quick))
        report.add(Figure(f"decisions.{name}.latency_p95_ms", f"{name}: latency, p95", p95,
                          "ms", runs=n, shortened=report.quick))


CHILD_CODE = "import sys; from evaluate.bench import child_main; sys.exit(child_main(sys.argv[1:]))"


def child_main(argv: Sequence[str]) -> int:
    """The Willow episode, in a fresh process: ``argv[0]`` is a JSON object of map, robots,
    time_s, coordinator, seed, warmup_time_s. Prints one JSON line: wall_s, sim_time_s, steps,
    coverage, peak_rss_mib (``ru_maxrss`` of this process), warmup_rss_mib."""
    import resource

    import policies

    spec = json.loads(argv[0])
    if spec["warmup_time_s"] > 0:
        run_episode("small", spec["robots"], spec["warmup_time_s"],
                    coordinator=spec["coordinator"], done_coverage=0.99)
    warm_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    start = time.perf_counter()
    env = _env(spec["map"], spec["robots"], spec["time_s"])
    agent = policies.make(spec["coordinator"])
    obs, infos = env.reset(seed=spec["seed"])
    agent.reset(env)
    steps = 0
    while env.agents:
        obs, _, _, _, infos = env.step(agent.act(obs, infos))
        steps += 1
    wall = time.perf_counter() - start
    info = next(iter(infos.values()), {})
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    print(json.dumps({"wall_s": wall, "sim_time_s": float(env.unwrapped.sim.time_s),
                      "steps": steps, "coverage": info.get("coverage"), "peak_rss_mib": peak,
                      "warmup_rss_mib": warm_rss}))
    return 0


def _run_child(spec: dict[str, Any], timeout_s: float) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH")) if p)
    try:
        done = subprocess.run([sys.executable, "-c", CHILD_CODE, json.dumps(spec)],
                              capture_output=True, text=True, timeout=timeout_s, cwd=REPO_ROOT,
                              env=env, check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout_s:g} s"}
    if done.returncode != 0:
        tail = (done.stderr or "").strip().splitlines()[-1:] or ["no output"]
        return {"error": f"child failed ({done.returncode}): {tail[0]}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_willow(budget: Budget, report: Report, yaml_path: Path = WILLOW_YAML) -> None:
    short = budget.willow_time_s < 1200.0
    report.section(f"Willow Garage: 3 robots, acslam, {budget.willow_time_s:g} s episode"
                   f"{' (shortened: --quick; targets not judged)' if short else ''}, "
                   "in a child process")
    spec = {"map": str(yaml_path), "robots": 3, "time_s": budget.willow_time_s,
            "coordinator": "acslam", "seed": SEED, "warmup_time_s": budget.warmup_time_s}
    results: list[dict[str, Any]] = []
    note = ""
    if not yaml_path.exists():
        note = f"{yaml_path} not found: left out"
    else:
        spent = 0.0
        while len(results) < max(budget.willow_runs, 1):
            result = _run_child(spec, budget.willow_timeout_s)
            if "error" in result:
                note = result["error"]
                break
            results.append(result)
            spent += result["wall_s"]
            if spent > budget.willow_budget_s:
                break
    if results:
        first = results[0]
        note = (f"{len(results)} run(s); reached {first['sim_time_s']:g} s simulated, "
                f"{first['steps']} decisions, coverage {first['coverage'] or 0:.2f}; "
                f"{first['warmup_rss_mib']:.0f} MiB after the warm-up")
    wall = _median([r["wall_s"] for r in results]) if results else None
    peak = _median([r["peak_rss_mib"] for r in results]) if results else None
    report.add(Figure("willow.wall_s", "wall time of the episode", wall, "s",
                      Target("<=", TARGET_WILLOW_WALL_S), runs=len(results), shortened=short,
                      judged=not short, note=note))
    report.add(Figure("willow.peak_memory_mib", "peak memory (child ru_maxrss)", peak, "MiB",
                      Target("<=", TARGET_WILLOW_PEAK_MIB), runs=len(results), shortened=short,
                      judged=not short, note="" if results else note))


def bench_scaling(budget: Budget, report: Report) -> None:
    from acslam_env.world import FREE, generate_floorplan, make_preset
    from acslam_env.world.map_loader import save_map

    short = report.quick
    report.section(f"scaling: robot-ticks/s (ticks only), {budget.scaling_time_s:g} s "
                   f"episodes, slam=pose_graph; robots start within {SCALING_START_SPREAD_M:g} m")

    def measure(map_spec: str, robots: int, **settings: Any) -> tuple[float, int]:
        values = [run_episode(map_spec, robots, budget.scaling_time_s,
                              **settings).robot_ticks_per_s for _ in range(budget.scaling_runs)]
        return _median(values), len(values)

    by_robots: dict[int, float] = {}
    for robots in SCALING_ROBOTS:
        value, n = measure(SCALING_ROBOTS_MAP, robots, start_spread_m=SCALING_START_SPREAD_M)
        by_robots[robots] = value
        report.add(Figure(f"scaling.robots.{robots}", f"{robots:>2} robot(s) on "
                          f"'{SCALING_ROBOTS_MAP}'", value, "rt/s", runs=n, shortened=short))
    lo, hi = SCALING_ROBOTS[0], SCALING_ROBOTS[-1]
    report.add(Figure("scaling.robots_ratio", f"{hi} robots / {lo} robot",
                      by_robots[hi] / by_robots[lo], "", Target(">=", TARGET_ROBOTS_RATIO),
                      shortened=short))
    by_area: dict[int, float] = {}
    with tempfile.TemporaryDirectory(prefix="acslam-bench-") as tmp:
        for nominal, source in SCALING_MAPS:
            if isinstance(source, str):
                world, map_spec, name = make_preset(source), source, f"'{source}'"
            else:
                kind, area = source
                world = generate_floorplan(kind, area, PROCEDURAL_SEED)
                map_spec = str(save_map(world, Path(tmp) / f"{kind}_{nominal}.yaml"))
                name = f"{kind} plan, seed {PROCEDURAL_SEED}"
            free_m2 = float(np.count_nonzero(world.cells == FREE)) * world.resolution_m ** 2
            value, n = measure(map_spec, SIM_ROBOTS)
            by_area[nominal] = value
            report.add(Figure(f"scaling.map.{nominal}", f"~{nominal} m² ({name}), "
                              f"{SIM_ROBOTS} robots", value, "rt/s", runs=n, shortened=short,
                              note=f"free area {free_m2:.0f} m², grid {world.shape[1]} x "
                                   f"{world.shape[0]}"))
    report.add(Figure("scaling.map_ratio", "~8000 m² / ~1200 m²", by_area[8000] / by_area[1200],
                      "", Target(">=", TARGET_MAP_RATIO), shortened=short))


SECTION_FUNCTIONS: dict[str, Callable[[Budget, Report], None]] = {
    "lidar": bench_lidar, "mapping": bench_mapping, "sim": bench_sim,
    "decisions": bench_decisions, "willow": bench_willow, "scaling": bench_scaling}


# ------------------------------------------------------------------------------ main
def run(quick: bool = False, sections: Sequence[str] = SECTIONS,
        out: Callable[[str], None] = print, willow_map: Path = WILLOW_YAML) -> dict[str, Any]:
    """Run the benchmark; returns the JSON object (see the module docstring)."""
    budget = QUICK if quick else FULL
    report = Report(quick, out)
    started = time.perf_counter()
    with _one_core() as cpu:
        machine = machine_info(cpu)
        out(f"acslam-env benchmark{' (--quick: shortened figures are marked *)' if quick else ''}"
            f"\n  {machine['cpu']}, {machine['cores']} cores, pinned to cpu {cpu}; python "
            f"{machine['python']}, numpy {machine['numpy']}, numba {machine['numba']}")
        if set(sections) - {"lidar", "mapping", "willow"}:
            warm_up(budget, report)
        for name in SECTIONS:
            if name == "willow" and name in sections:
                bench_willow(budget, report, Path(willow_map))
            elif name in sections:
                SECTION_FUNCTIONS[name](budget, report)
    total = time.perf_counter() - started
    machine["load_average_at_end"] = _load_average()
    out(f"\ntotal {total:.1f} s; load average {machine['load_average_at_start']} at the start, "
        f"{machine['load_average_at_end']} at the end ({machine['cores']} cores; the benchmark "
        "itself accounts for about 1, more means other work shared the machine)")
    return {"benchmark": "acslam-env bench", "quick": quick, "machine": machine,
            "settings": asdict(budget), "sections": list(sections), "total_s": total,
            "figures": {k: f.to_json() for k, f in report.figures.items()},
            "missing": report.missing, "share_by_method": report.methods}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m evaluate bench", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="fewer runs, shorter episodes (under a minute; the CI smoke test)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the figures here")
    parser.add_argument("--only", nargs="+", choices=SECTIONS, metavar="SECTION",
                        help=f"run only these sections ({', '.join(SECTIONS)})")
    parser.add_argument("--willow-map", type=Path, default=WILLOW_YAML, metavar="YAML",
                        help="map of the 1200 s episode (default: %(default)s)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m evaluate bench ARGS``; returns the exit status."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    result = run(quick=args.quick, sections=args.only or SECTIONS, willow_map=args.willow_map)
    if args.json is not None:
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n",
                                 encoding="utf-8")
        except OSError as err:
            print(f"error: cannot write {args.json}: {err}", file=sys.stderr)
            return 1
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
