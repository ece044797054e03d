"""Soak run: many episodes in one process, the env's invariants checked at every step, and the
process's memory watched from episode to episode.

    python -m evaluate soak --episodes 60             # mixed worlds and teams
    python -m evaluate soak --episodes 200 --map small --robots 2 --max-time-s 60

The mixed schedule draws, for each episode, a procedural floor plan (every kind, 60 to
2000 m², a fresh layout each time, written to a map_server yaml and loaded as a user's map
would be, or a preset with a fresh ``map_seed``), 1 to 8 robots, sync or async coordination,
a SLAM mode and a scripted coordinator (``policies.scripted()``); each value of each axis comes
once in every round of that axis's length, in a seeded order, so a short run covers them all.
``--map NAME`` runs the same settings in every episode instead (seeds vary), which is what the
memory figure wants.

Every episode runs under ``acslam_env.testing.InvariantChecker`` (the invariants it checks
after ``reset`` and every ``step`` are listed there): an ``InvariantError`` names the episode,
the step and what broke.

Memory is the process's resident set (``VmRSS`` of ``/proc/self/status``) after each episode
and a ``gc.collect()``; the growth is measured from the end of the warm-up (episode 20 by
default: caches, JIT-compiled kernels and the allocator's pools fill during the first ones) to
the last episode, and compared with ``--memory-bound-mb``; the exit status is 1 when an
invariant breaks or the growth passes the bound.
"""

from __future__ import annotations

import argparse
import gc
import json
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import acslam_env
import policies
from acslam_env.cli_errors import program_name
from acslam_env.testing import COVERAGE_DROP_TOLERANCE, InvariantError, check_episode_invariants
from acslam_env.world import generate_floorplan
from acslam_env.world.map_loader import save_map

from .bench.common import peak_rss_mib

# Worlds of the mixed schedule: (kind, free area [m²]) of a procedural plan written to a yaml,
# or (preset, None) for a preset with a fresh map_seed.
WORLDS: tuple[tuple[str, float | None], ...] = (
    ("office", 60.0),
    ("small", None),
    ("hospital", 300.0),
    ("office", 600.0),
    ("hospital", None),
    ("office", None),
)
ROBOTS = (1, 2, 3, 4, 5, 6, 7, 8)
COORDINATION = ("async", "sync")
SLAM = ("pose_graph", "odometry", "perfect")
# Simulated seconds of a mixed-schedule episode; half of it on the two large presets with more
# than 4 robots (an 8-robot office episode costs about 0.1 s of wall time a step).
DEFAULT_MAX_TIME_S = 90.0
# Resident-set growth [MB] allowed from the end of the warm-up to the last episode.
DEFAULT_MEMORY_BOUND_MB = 64.0
DEFAULT_WARMUP = 20
DEFAULT_COVERAGE_DROP_TOLERANCE = COVERAGE_DROP_TOLERANCE  # the checker's own default


@dataclass(frozen=True)
class EpisodeSpec:
    """One soak episode: the world, the team, the coordinator and the seeds."""

    index: int
    world: str  # preset name or "kind:area"
    map_seed: int
    num_robots: int
    coordination: str
    slam: str
    coordinator: str
    seed: int
    max_time_s: float

    def label(self) -> str:
        return (
            f"episode {self.index} ({self.world}, map_seed {self.map_seed}, "
            f"{self.num_robots} robots, {self.coordination}, {self.slam}, "
            f"{self.coordinator}, seed {self.seed}, {self.max_time_s:g} s)"
        )


@dataclass
class EpisodeResult:
    """What one episode did, and the process's resident set [MB] after it."""

    spec: EpisodeSpec
    steps: int
    sim_time_s: float
    wall_s: float
    coverage: float
    terminated: bool
    rss_mb: float
    coverage_drops: list[tuple[int, float]] = field(default_factory=list)


@dataclass
class SoakReport:
    """Every episode of a run, and its wall time [s]."""

    episodes: list[EpisodeResult] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def steps(self) -> int:
        return sum(e.steps for e in self.episodes)


def _rounds(values: tuple, n: int, rng: np.random.Generator) -> list:
    """``n`` values: shuffled copies of ``values`` one after another, so each value comes once
    in every ``len(values)`` draws."""
    out: list = []
    while len(out) < n:
        out.extend(values[i] for i in rng.permutation(len(values)))
    return out[:n]


def schedule(
    episodes: int,
    seed: int = 0,
    max_time_s: float = DEFAULT_MAX_TIME_S,
    coordinators: tuple[str, ...] | None = None,
) -> list[EpisodeSpec]:
    """The mixed schedule of ``episodes`` episodes (see the module docstring); the schedule of
    fewer episodes is the start of this one."""
    # One generator per axis, so a shorter run is the start of a longer one.
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)]
    names = tuple(coordinators or policies.scripted())
    worlds = _rounds(WORLDS, episodes, rngs[0])
    robots = _rounds(ROBOTS, episodes, rngs[1])
    coordination = _rounds(COORDINATION, episodes, rngs[2])
    slam = _rounds(SLAM, episodes, rngs[3])
    methods = _rounds(names, episodes, rngs[4])
    specs = []
    for i in range(episodes):
        kind, area = worlds[i]
        world = kind if area is None else f"{kind}:{area:g}"
        # The large presets cost most per step with many robots: keep their episodes short.
        time_s = (
            max_time_s / 2 if area is None and kind != "small" and robots[i] > 4 else max_time_s
        )
        specs.append(
            EpisodeSpec(
                i,
                world,
                seed * 100003 + i,
                robots[i],
                coordination[i],
                slam[i],
                methods[i],
                seed * 100003 + i,
                time_s,
            )
        )
    return specs


def fixed_schedule(
    episodes: int,
    world: str,
    num_robots: int,
    coordination: str,
    coordinator: str,
    max_time_s: float,
    seed: int = 0,
) -> list[EpisodeSpec]:
    """``episodes`` episodes of the same settings, seeds ``seed``, ``seed + 1``, ..."""
    return [
        EpisodeSpec(
            i, world, -1, num_robots, coordination, "pose_graph", coordinator, seed + i, max_time_s
        )
        for i in range(episodes)
    ]


def make_env(spec: EpisodeSpec, folder: Path, **settings: Any):
    """The env of one episode; a "kind:area" world is generated and written into ``folder``."""
    written: list[Path] = []
    if ":" in spec.world:
        kind, area = spec.world.split(":")
        grid = generate_floorplan(kind, float(area), spec.map_seed)
        yaml_path = save_map(grid, folder / f"plan_{spec.index}.yaml")
        written = [yaml_path, yaml_path.with_suffix(".pgm")]
        world, map_seed = str(yaml_path), None
    else:
        world = spec.world
        map_seed = None if spec.map_seed < 0 else spec.map_seed
    env = acslam_env.parallel_env(
        map=world,
        map_seed=map_seed,
        num_robots=spec.num_robots,
        coordination=spec.coordination,
        slam=spec.slam,
        max_time_s=spec.max_time_s,
        **settings,
    )
    for path in written:  # loaded: a long run does not fill the disk with plans
        path.unlink()
    return env


# ------------------------------------------------------------------------------- memory
def rss_mb() -> float:
    """The process's resident set size [MB] now (``VmRSS``)."""
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise OSError("no VmRSS in /proc/self/status")


def memory_growth_mb(report: SoakReport, warmup: int) -> tuple[float, float, float] | None:
    """(RSS after the warm-up, RSS after the last episode, growth) [MB], or None when the run
    is not longer than the warm-up."""
    if len(report.episodes) <= warmup:
        return None
    start = report.episodes[warmup - 1].rss_mb if warmup > 0 else report.episodes[0].rss_mb
    end = report.episodes[-1].rss_mb
    return start, end, end - start


class _EpisodeTimeoutError(Exception):
    pass


def _on_alarm(signum, frame):
    raise _EpisodeTimeoutError


def soak(
    specs: list[EpisodeSpec],
    episode_timeout_s: float = 0.0,
    verbose: bool = False,
    coverage_drop_tolerance: float = 0.0,
    out=sys.stdout,
) -> SoakReport:
    """Run every episode of ``specs`` in this process under the invariant checker.

    Args:
        specs: the episodes.
        episode_timeout_s: wall-clock limit of one episode [s] (SIGALRM); 0: none. An episode
            past it is a hang: ``InvariantError``.
        verbose: print one line per episode.
        coverage_drop_tolerance: the largest decrease of the coverage in one step that is
            recorded (``EpisodeResult.coverage_drops``) rather than raised; 0: none.

    Raises:
        InvariantError: an invariant broke (or an episode hung).
    """
    report = SoakReport()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="acslam_soak_") as tmp:
        for spec in specs:
            t0 = time.perf_counter()
            env = make_env(spec, Path(tmp))
            coordinator = policies.make(spec.coordinator)
            if episode_timeout_s > 0:
                previous = signal.signal(signal.SIGALRM, _on_alarm)
                signal.setitimer(signal.ITIMER_REAL, episode_timeout_s)
            try:
                checker = check_episode_invariants(
                    env, coordinator, spec.seed, spec.label(), coverage_drop_tolerance
                )
            except _EpisodeTimeoutError:
                raise InvariantError(
                    f"{spec.label()}: still running after "
                    f"{episode_timeout_s} s of wall time (a hang?)"
                ) from None
            finally:
                if episode_timeout_s > 0:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                    signal.signal(signal.SIGALRM, previous)
            sim_time_s = env.unwrapped.sim.time_s
            steps, coverage, terminated = checker.steps, checker.coverage, checker.terminated
            drops = checker.coverage_drops
            env.close()
            # The episode's objects go before the memory is read.
            del env, coordinator, checker
            gc.collect()
            result = EpisodeResult(
                spec,
                steps,
                sim_time_s,
                time.perf_counter() - t0,
                coverage,
                terminated,
                rss_mb(),
                drops,
            )
            report.episodes.append(result)
            if verbose:
                print(
                    f"{spec.label()}: {result.steps} steps, {sim_time_s:.0f} s simulated, "
                    f"coverage {result.coverage:.3f}"
                    f"{' (terminated)' if result.terminated else ''}, "
                    f"{result.wall_s:.1f} s wall, RSS {result.rss_mb:.0f} MB",
                    file=out,
                    flush=True,
                )
    report.wall_s = time.perf_counter() - start
    return report


def summary(report: SoakReport, warmup: int, bound_mb: float) -> tuple[str, bool]:
    """The figures of a run, and whether the memory growth stayed within ``bound_mb``."""
    n = len(report.episodes)
    lines = [
        f"episodes: {n}",
        f"steps: {report.steps}",
        f"simulated time: {sum(e.sim_time_s for e in report.episodes):.0f} s",
        f"wall time: {report.wall_s:.1f} s",
        f"peak memory (max RSS): {peak_rss_mib():.0f} MB",
    ]
    worlds = sorted({e.spec.world for e in report.episodes})
    lines.append(f"worlds: {', '.join(worlds)}")
    lines.append(
        "robots: " + ", ".join(str(r) for r in sorted({e.spec.num_robots for e in report.episodes}))
    )
    lines.append(
        "coordinators: " + ", ".join(sorted({e.spec.coordinator for e in report.episodes}))
    )
    lines.append(f"terminated early: {sum(e.terminated for e in report.episodes)} of {n}")
    drops = [(e.spec.slam, d) for e in report.episodes for _, d in e.coverage_drops]
    if drops:
        by_mode = {m: [d for mode, d in drops if mode == m] for m in SLAM}
        lines.append(
            "coverage decreases (within the tolerance): "
            + "; ".join(
                f"{m}: {len(d)} steps, largest {max(d):.4f}" for m, d in by_mode.items() if d
            )
        )
    else:
        lines.append("coverage decreases: none")
    ok = True
    growth = memory_growth_mb(report, warmup)
    if growth is None:
        lines.append(f"memory growth: not measured (needs more than {warmup} episodes)")
    else:
        start, end, delta = growth
        ok = delta <= bound_mb
        per = delta / (n - warmup)
        lines.append(
            f"memory growth: {delta:+.1f} MB from episode {warmup} ({start:.0f} MB) to "
            f"episode {n} ({end:.0f} MB), {per * 1024:+.1f} kB per episode; bound "
            f"{bound_mb:g} MB: {'ok' if ok else 'EXCEEDED'}"
        )
    return "\n".join(lines), ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=f"{program_name('evaluate')} soak",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--episodes", type=int, default=30, help="number of episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the schedule and episodes")
    parser.add_argument(
        "--max-time-s", type=float, default=DEFAULT_MAX_TIME_S, help="simulated seconds per episode"
    )
    parser.add_argument(
        "--map",
        default=None,
        help="run every episode on this preset or yaml (seeds vary) instead of the mixed schedule",
    )
    parser.add_argument("--robots", type=int, default=2, help="team size with --map")
    parser.add_argument("--coordination", default="async", choices=COORDINATION, help="with --map")
    parser.add_argument("--coordinator", default="acslam", help="with --map")
    parser.add_argument(
        "--warmup",
        type=int,
        default=DEFAULT_WARMUP,
        help="episodes before the memory growth is measured",
    )
    parser.add_argument(
        "--memory-bound-mb",
        type=float,
        default=DEFAULT_MEMORY_BOUND_MB,
        help="largest RSS growth after the warm-up [MB]",
    )
    parser.add_argument(
        "--episode-timeout-s",
        type=float,
        default=900.0,
        help="wall-clock limit of one episode [s]; 0: none",
    )
    parser.add_argument(
        "--coverage-drop-tolerance",
        type=float,
        default=DEFAULT_COVERAGE_DROP_TOLERANCE,
        help="largest decrease of the coverage in one step that is counted "
        "rather than reported as a broken invariant; 0: none",
    )
    parser.add_argument(
        "--json", type=Path, default=None, help="write every episode's figures to this JSON file"
    )
    parser.add_argument("--quiet", action="store_true", help="no line per episode")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")

    if args.map is None:
        specs = schedule(args.episodes, args.seed, args.max_time_s)
    else:
        specs = fixed_schedule(
            args.episodes,
            args.map,
            args.robots,
            args.coordination,
            args.coordinator,
            args.max_time_s,
            args.seed,
        )
    try:
        report = soak(
            specs,
            args.episode_timeout_s,
            verbose=not args.quiet,
            coverage_drop_tolerance=args.coverage_drop_tolerance,
        )
    except InvariantError as err:
        print(f"INVARIANT BROKEN: {err}", file=sys.stderr)
        return 1
    text, ok = summary(report, args.warmup, args.memory_bound_mb)
    print(text)
    if args.json is not None:
        args.json.write_text(
            json.dumps(
                [
                    {
                        **asdict(e.spec),
                        "steps": e.steps,
                        "sim_time_s": e.sim_time_s,
                        "wall_s": e.wall_s,
                        "coverage": e.coverage,
                        "terminated": e.terminated,
                        "rss_mb": e.rss_mb,
                        "coverage_drops": e.coverage_drops,
                    }
                    for e in report.episodes
                ],
                indent=1,
            )
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
