"""What every section of the benchmark shares: the settings, the budgets of a full and a
``--quick`` run, the machine description and small helpers."""

from __future__ import annotations

import contextlib
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acslam_env.world import shipped_map_path

REPO_ROOT = Path(__file__).resolve().parents[2]
WILLOW_YAML = shipped_map_path("willow_garage")
SECTIONS = ("lidar", "mapping", "sim", "decisions", "maps", "willow", "scaling", "rl", "protocol")
CHEAP_COORDINATOR = "frontier"  # drives the throughput episodes
SEED = 0
SIM_MAP, SIM_ROBOTS = "hospital", 3
LIDAR_BEAMS, LIDAR_RANGE_M = 360, 8.0

# Targets (issue 16, "Speed"): this 2-core machine, one core, medians.
TARGET_ROBOT_TICKS_PER_S = 5000.0  # hospital, ticks only
TARGET_EPISODE_ROBOT_TICKS_PER_S = 3000.0  # hospital, whole episode
TARGET_WILLOW_WALL_S = 5.0  # Willow Garage, 3 robots, acslam, 1200 s
TARGET_WILLOW_PEAK_MIB = 400.0
TARGET_ROBOTS_RATIO = 0.7  # 16 robots against 1
TARGET_MAP_RATIO = 0.7  # 8000 m² against 1200 m²
TARGET_ACSLAM_LATENCY_MS = 10.0  # hospital
TARGET_RL_DECISIONS_PER_S = 100.0  # central wrapper, env only, one process
TARGET_RL_VEC_DECISIONS_PER_S = 180.0  # the same, SubprocVecEnv over 2 processes
TARGET_PROTOCOL_WALL_S = 1800.0  # the paper protocol on 2 workers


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
    rl_time_s: float  # max_time_s of the central-wrapper episodes
    rl_episodes: int  # episodes of the one-process run (the vectorised run makes as many steps)
    protocol_time_s: float  # simulated length of each sampled protocol episode


FULL = Budget(
    micro_runs=7,
    lidar_batches=200,
    reference_batches=1,
    mapping_scans=600,
    sim_runs=3,
    sim_time_s=300.0,
    share_time_s=300.0,
    decision_time_s=180.0,
    willow_time_s=1200.0,
    willow_runs=3,
    willow_budget_s=40.0,
    willow_timeout_s=400.0,
    scaling_runs=3,
    scaling_time_s=90.0,
    warmup_time_s=20.0,
    rl_time_s=300.0,
    rl_episodes=2,
    protocol_time_s=1200.0,
)
QUICK = Budget(
    micro_runs=3,
    lidar_batches=60,
    reference_batches=1,
    mapping_scans=150,
    sim_runs=1,
    sim_time_s=60.0,
    share_time_s=60.0,
    decision_time_s=30.0,
    willow_time_s=60.0,
    willow_runs=1,
    willow_budget_s=0.0,
    willow_timeout_s=120.0,
    scaling_runs=1,
    scaling_time_s=15.0,
    warmup_time_s=10.0,
    rl_time_s=30.0,
    rl_episodes=1,
    protocol_time_s=20.0,
)


# ------------------------------------------------------------------------------ helpers
def timed(fn: Callable[[], Any]) -> float:
    """Wall time [s] of one call of ``fn``."""
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def median(values: Sequence[float]) -> float:
    """The median; NaN for no values."""
    return float(statistics.median(values)) if values else math.nan


_UNPINNED: list[set[int]] = []  # the CPUs this process could use before one_core pinned it


@contextlib.contextmanager
def one_core() -> Iterator[int | None]:
    """Pin this process (and its children) to one CPU for the duration; yields that CPU."""
    if not hasattr(os, "sched_setaffinity"):
        yield None
        return
    before = os.sched_getaffinity(0)
    cpu = min(before)
    os.sched_setaffinity(0, {cpu})
    _UNPINNED.append(before)
    try:
        yield cpu
    finally:
        _UNPINNED.pop()
        os.sched_setaffinity(0, before)
        cv2 = sys.modules.get("cv2")
        if cv2 is not None:
            # OpenCV sizes its thread pool at first use from the CPUs the process may use:
            # sized while pinned, it would keep one thread after the benchmark, and the env's
            # results depend on OpenCV's thread count (tests/test_golden.py after this).
            cv2.setNumThreads(len(before))


@contextlib.contextmanager
def all_cores() -> Iterator[int]:
    """Undo ``one_core`` for the duration (for a figure of several processes); yields the
    number of CPUs this process (and the children it starts) may use."""
    if not hasattr(os, "sched_setaffinity"):
        yield os.cpu_count() or 1
        return
    pinned = os.sched_getaffinity(0)
    free = _UNPINNED[-1] if _UNPINNED else pinned
    os.sched_setaffinity(0, free)
    try:
        yield len(free)
    finally:
        os.sched_setaffinity(0, pinned)


def machine_info(pinned_cpu: int | None) -> dict[str, Any]:
    """CPU model, cores and the versions that matter for speed."""
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions: dict[str, str | None] = {}
    for name, module in (
        ("numpy", "numpy"),
        ("numba", "numba"),
        ("scipy", "scipy"),
        ("opencv", "cv2"),
    ):
        try:
            versions[name] = __import__(module).__version__
        except (ImportError, AttributeError):
            versions[name] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "pinned_cpu": pinned_cpu,
        "load_average_at_start": load_average(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        **versions,
    }


def peak_rss_mib() -> float:
    """This process's peak resident memory [MiB]: ``VmHWM`` of ``/proc/self/status`` on Linux.

    Not ``ru_maxrss``: Linux carries that over an ``exec`` from the process that forked, so a
    child started by a large parent reports the parent's resident size (a 600 MiB parent gave
    its child 626 MiB where VmHWM read 11 MiB). Elsewhere ``ru_maxrss`` (KiB on Linux and BSD,
    bytes on macOS)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0


def load_average() -> list[float] | None:
    """1, 5, 15-minute load averages: other work on the machine slows every figure."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def free_poses(world, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) poses at the centres of random free cells, random yaw."""
    rows, cols = np.nonzero(world.free_mask())
    pick = rng.integers(0, len(rows), size=count)
    res = world.resolution_m
    x = world.origin_xy_m[0] + (cols[pick] + 0.5) * res
    y = world.origin_xy_m[1] + (rows[pick] + 0.5) * res
    return np.stack([x, y, rng.uniform(-np.pi, np.pi, size=count)], axis=1)


# Env settings every env of this run takes (``--env NAME=VALUE``), so that one setting's speed
# is measured against the defaults with the same benchmark; a section's own settings win.
_ENV_OVERRIDES: dict[str, Any] = {}


def set_env_overrides(settings: dict[str, Any]) -> None:
    """The ``--env`` settings of this run (checked by building an env at once)."""
    _ENV_OVERRIDES.clear()
    _ENV_OVERRIDES.update(settings)


def env_overrides() -> dict[str, Any]:
    return dict(_ENV_OVERRIDES)


def make_env(map_spec: str, robots: int, time_s: float, **settings: Any):
    """The benchmark's env: ``slam="pose_graph"``, ``time_s`` [s] of simulated time, the run's
    ``--env`` settings, then ``settings``."""
    import acslam_env

    return acslam_env.parallel_env(
        map=map_spec,
        num_robots=robots,
        slam="pose_graph",
        max_time_s=time_s,
        **{**_ENV_OVERRIDES, **settings},
    )


def coordinators() -> list[str]:
    """The scripted coordinators (``rl`` needs a model)."""
    import policies

    return list(policies.scripted())
