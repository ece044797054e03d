"""A sweep: the grid of jobs, where its records go, and the workers that run them.

- ``build_jobs``: maps x robots x coordination x methods x seeds -> ``Job``s, checked first.
- ``EpisodeLog``: ``OUT/episodes.jsonl``, one record a line, each written whole and flushed as
  its episode ends. Reading it back keeps the last record of each key, ignores (and reports) a
  partially written last line or a line that is not JSON; a sweep run again skips the keys
  already there, so a stopped sweep resumes and loses nothing.
- ``run_sweep``: runs the missing jobs in worker processes (``workers``; 0 runs them in this
  process) or on a Ray cluster (``backend="ray"``), with a progress bar and an ETA. The final
  merged map of each setting's first seed goes to ``OUT/maps/`` as a PNG.

Failures: an episode that raises is recorded as failed and the sweep goes on. A worker process
that dies (killed, out of memory) breaks the pool: the episodes that finished are kept, the ones
in flight are retried in a fresh pool, each alone once it has been lost before (so a crashing
episode cannot take others down with it), and recorded as failed with a message saying the
worker died after ``MAX_ATTEMPTS``. An error writing the output (unwritable folder, disk full)
stops the sweep with an ``OutputError`` naming the file and the cause; what was written stays.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

import policies
from acslam_env.config import EnvConfig
from acslam_env.env import load_world
from acslam_env.errors import ACSlamError, ConfigError
from acslam_env.rendering import map_image
from acslam_env.world import OccupancyGrid, presets
from evaluate.episode import Job, failed_record, parse_method, run_job

EPISODES_FILE = "episodes.jsonl"
SWEEP_FILE = "sweep.json"
MAPS_DIR = "maps"
MAX_ATTEMPTS = 3  # tries of an episode whose worker process died
BACKENDS = ("local", "ray")
COORDINATIONS = ("sync", "async")
# Env settings each job sets itself, and the option that gives them.
JOB_SETTINGS = {"map": "--maps", "num_robots": "--robots", "coordination": "--coordination",
                "max_time_s": "--time"}


class OutputError(ACSlamError, OSError):
    """The sweep's output folder or a file in it cannot be written."""


# ------------------------------------------------------------------------------- the grid
def map_label(spec: str) -> str:
    """Short name of a map: a preset's name, or a yaml's file stem."""
    return spec if spec in presets() else Path(spec).stem


def load_maps(specs: Sequence[str]) -> tuple[dict[str, OccupancyGrid], list[dict[str, str]]]:
    """Load every map; returns {spec: ground truth} of those that loaded, and one
    ``{"map", "error"}`` per map that did not, so the rest can still run."""
    worlds: dict[str, OccupancyGrid] = {}
    errors: list[dict[str, str]] = []
    for spec in specs:
        try:
            worlds[spec] = load_world(spec)
        except (ACSlamError, OSError, ValueError) as err:
            errors.append({"map": spec, "error": f"{type(err).__name__}: {err}"})
    return worlds, errors


def build_jobs(maps: Sequence[str], robots: Sequence[int], coordination: Sequence[str],
               methods: Sequence[str], seeds: int, time_s: float,
               env: dict[str, Any] | None = None) -> list[Job]:
    """Every combination, in a stable order (seed by seed); the first seed of each setting
    saves its map.

    Raises:
        ConfigError: an empty axis, a robot count below 1, a coordination other than sync or
            async, an unknown method, seeds < 1, time_s <= 0, or two maps with one label.
    """
    for name, axis in (("maps", maps), ("robots", robots), ("coordination", coordination),
                       ("methods", methods)):
        if not axis:
            raise ConfigError(f"--{name} is empty: give at least one value")
    if seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, got {seeds}")
    if not time_s > 0:
        raise ConfigError(f"--time must be > 0 simulated seconds, got {time_s}")
    for n in robots:
        if int(n) != n or n < 1:
            raise ConfigError(f"--robots values must be integers >= 1, got {n}")
    for c in coordination:
        if c not in COORDINATIONS:
            raise ConfigError(f"--coordination {c!r}: allowed: {', '.join(COORDINATIONS)}")
    env = dict(env or {})
    owned = sorted(set(env) & set(JOB_SETTINGS))
    if owned:
        raise ConfigError(f"--env {owned[0]}: set by {JOB_SETTINGS[owned[0]]} instead")
    EnvConfig.from_kwargs(**env)  # an unknown setting or a bad value fails here, not per episode
    for spec in methods:
        name, _ = parse_method(spec)
        if name not in policies.available():
            raise ConfigError(f"--methods {spec!r}: unknown coordinator {name!r}; available: "
                              f"{', '.join(policies.available())}")
    labels = Counter(map_label(m) for m in maps)
    twice = [label for label, n in labels.items() if n > 1]
    if twice:
        raise ConfigError(f"--maps: two maps share the name {twice[0]!r}; give each map once, "
                          "with distinct file names")
    first_seed = 0
    # Seeds outermost: a sweep stopped early holds every setting with about as many seeds.
    return [Job(m, map_label(m), int(r), c, method, seed, float(time_s), dict(env),
                save_map=seed == first_seed)
            for seed in range(seeds) for m in maps for r in robots for c in coordination
            for method in methods]


# ----------------------------------------------------------------------------- the log
@dataclass
class LogContents:
    """What ``episodes.jsonl`` holds: the last record of each key, and what was ignored."""

    records: dict[str, dict[str, Any]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    torn_bytes: int = 0  # length of a partially written last line


class EpisodeLog:
    """``OUT/episodes.jsonl``: append-only, one JSON record a line."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / EPISODES_FILE

    def read(self) -> LogContents:
        contents = LogContents()
        if not self.path.exists():
            return contents
        data = self.path.read_bytes()
        *lines, tail = data.split(b"\n")
        if tail:
            # No newline after it: the last write was cut short, unless it is a whole record.
            parsed = _parse(tail)
            if parsed is None:
                contents.torn_bytes = len(tail)
                contents.warnings.append(
                    f"{self.path}: ignored a partially written last line ({len(tail)} bytes, "
                    "from an interrupted write); its episode runs again")
            else:
                lines.append(tail)
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            record = _parse(line)
            if record is None:
                contents.warnings.append(f"{self.path}: line {number} is not a JSON record; "
                                         "ignored")
                continue
            contents.records[record["key"]] = record
        return contents

    def prepare(self) -> LogContents:
        """Read the log and make it ready to append to: a torn last line is cut off, a whole
        last record without its newline gets one."""
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            contents = self.read()
            if self.path.exists() and self.path.stat().st_size:
                with self.path.open("rb+") as f:
                    size = f.seek(0, os.SEEK_END)
                    if contents.torn_bytes:
                        f.truncate(size - contents.torn_bytes)
                    else:
                        f.seek(size - 1)
                        if f.read(1) != b"\n":
                            f.write(b"\n")
            with self.path.open("a"):
                pass  # fails now, before any episode runs, when the folder is not writable
        except OSError as err:
            raise OutputError(_write_failure(self.path, err, 0)) from err
        return contents

    def append(self, record: dict[str, Any], kept: int) -> None:
        """Write one record as one line and flush it to disk."""
        line = json.dumps(record, sort_keys=True, allow_nan=False) + "\n"
        try:
            with self.path.open("a", encoding="utf-8") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
        except OSError as err:
            raise OutputError(_write_failure(self.path, err, kept)) from err


def _parse(line: bytes) -> dict[str, Any] | None:
    try:
        record = json.loads(line)
    except (ValueError, UnicodeDecodeError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("key"), str) else None


def _write_failure(path: Path, err: OSError, kept: int) -> str:
    cause = err.strerror or str(err)
    return (f"cannot write the sweep's output in {path.parent}: {cause} ({path.name}); "
            f"{kept} finished episode(s) are kept in {path}. Fix the cause (permissions, free "
            "space) or choose another --out, then run the same command again to resume.")


def write_json(path: Path, data: dict[str, Any]) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    except OSError as err:
        raise OutputError(f"cannot write {path} in {path.parent}: "
                          f"{err.strerror or err}") from err


def write_map_png(path: Path, cells: np.ndarray) -> None:
    """A grid as a PNG, north up: free white, unknown grey, walls black."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        ok = cv2.imwrite(str(path), map_image(cells)[::-1])
    except (OSError, cv2.error) as err:
        raise OutputError(f"cannot write {path} in {path.parent}: {err}") from err
    if not ok:
        raise OutputError(f"cannot write {path} in {path.parent}: OpenCV could not write it")


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_")


def map_file(job: Job) -> str:
    """Where the setting's merged map goes, relative to the output folder."""
    return (f"{MAPS_DIR}/{slug(job.map_label)}_{job.robots}R_{job.coordination}_"
            f"{slug(job.method)}.png")


def truth_file(label: str) -> str:
    return f"{MAPS_DIR}/truth_{slug(label)}.png"


# --------------------------------------------------------------------------- the runner
@dataclass
class SweepSummary:
    """What a call of ``run_sweep`` did."""

    total: int
    skipped: int
    ran: int = 0
    failed: int = 0
    warnings: list[str] = field(default_factory=list)


def run_sweep(jobs: Sequence[Job], out_dir: Path, workers: int = 2, backend: str = "local",
              ray_address: str | None = None, retry_failed: bool = False,
              progress: bool = True, log: Callable[[str], None] = print) -> SweepSummary:
    """Run the jobs not yet in ``out_dir``'s log, appending one record per finished episode.

    Args:
        workers: worker processes (local backend; 0: run in this process) or the most tasks
            in flight (ray backend).
        retry_failed: run again the jobs whose last record failed (by default they are kept).

    Raises:
        OutputError: the output cannot be written (finished records stay in the log).
        ConfigError: a bad backend or worker count, or ray missing for ``backend="ray"``.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"--backend {backend!r}: allowed: {', '.join(BACKENDS)}")
    if workers < 0:
        raise ConfigError(f"--workers must be >= 0, got {workers}")
    out_dir = Path(out_dir)
    episode_log = EpisodeLog(out_dir)
    contents = episode_log.prepare()
    for warning in contents.warnings:
        log(f"warning: {warning}")
    done = contents.records

    def finished(record: dict[str, Any] | None) -> bool:
        return record is not None and (record["status"] == "ok" or not retry_failed)

    todo = [job for job in jobs if not finished(done.get(job.key))]
    summary = SweepSummary(total=len(jobs), skipped=len(jobs) - len(todo),
                           warnings=list(contents.warnings))
    if not todo:
        return summary
    bar = _progress(len(todo), progress)
    kept = len(done)

    def on_result(job: Job, record: dict[str, Any], cells: np.ndarray | None) -> None:
        nonlocal kept
        if cells is not None:
            write_map_png(out_dir / map_file(job), cells)
            record["map_file"] = map_file(job)
        episode_log.append(record, kept)
        kept += 1
        summary.ran += 1
        if record["status"] != "ok":
            summary.failed += 1
            log(f"episode failed: {_label(job)}: {record['error']}")
        if bar is not None:
            cov = (record.get("metrics") or {}).get("coverage")
            bar.set_postfix_str(f"{_label(job)}: " + (f"{cov:.0%}" if cov is not None
                                                       else "failed"), refresh=False)
            bar.update(1)

    try:
        if backend == "ray":
            _run_ray(todo, on_result, ray_address, max(workers, 1))
        elif workers == 0:
            for job in todo:
                on_result(job, *run_job(job))
        else:
            _run_local(todo, on_result, workers)
    finally:
        if bar is not None:
            bar.close()
    return summary


def _label(job: Job) -> str:
    return f"{job.map_label} {job.robots}R {job.coordination} {job.method} seed {job.seed}"


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    # tqdm's bar shows elapsed<remaining: the ETA.
    return tqdm(total=total, unit="episode", desc="episodes", file=sys.stderr, smoothing=0.1)


OnResult = Callable[[Job, dict[str, Any], "np.ndarray | None"], None]


def _run_local(jobs: Iterable[Job], on_result: OnResult, workers: int) -> None:
    """Worker processes, at most ``workers`` episodes in flight; see the module on deaths."""
    queue = deque(jobs)
    deaths: Counter[str] = Counter()
    while queue:
        pool = ProcessPoolExecutor(max_workers=workers)
        in_flight: dict[Future, Job] = {}
        try:
            while queue or in_flight:
                while queue and len(in_flight) < workers:
                    suspect = deaths[queue[0].key] > 0
                    if suspect and in_flight:
                        break  # an episode whose worker died before runs alone
                    job = queue.popleft()
                    in_flight[pool.submit(run_job, job)] = job
                    if suspect:
                        break
                finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in finished:
                    result = future.result()  # BrokenProcessPool when a worker died
                    on_result(in_flight.pop(future), *result)
        except BrokenProcessPool as err:
            for future, job in list(in_flight.items()):
                if future.done() and future.exception() is None:
                    on_result(job, *future.result())
                    continue
                deaths[job.key] += 1
                if deaths[job.key] >= MAX_ATTEMPTS:
                    on_result(job, failed_record(
                        job, f"WorkerDied: the worker process running this episode died "
                             f"({deaths[job.key]} attempts; {type(err).__name__}: {err})",
                        attempts=deaths[job.key]), None)
                else:
                    queue.appendleft(job)
            pool.shutdown(wait=True)
            continue
        except BaseException:
            # Ctrl-C or an output error: stop now; what was written stays.
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _run_ray(jobs: Sequence[Job], on_result: OnResult, address: str | None,
             max_in_flight: int) -> None:
    """The same episodes as Ray tasks; Ray retries a task whose worker died, up to
    ``MAX_ATTEMPTS`` tries, then it is recorded as failed."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs the 'ray' package, which is not installed: "
                          "pip install ray (or pip install -e '.[ray]')") from None
    # The cluster's nodes need acslam-env installed; the evaluate package (not installed, run
    # from a checkout) travels with the job.
    ray.init(address=address, ignore_reinit_error=True,
             runtime_env={"py_modules": [str(Path(__file__).resolve().parent)]})
    remote = ray.remote(max_retries=MAX_ATTEMPTS - 1)(run_job)
    queue = deque(jobs)
    in_flight: dict[Any, Job] = {}
    while queue or in_flight:
        while queue and len(in_flight) < max_in_flight:
            job = queue.popleft()
            in_flight[remote.remote(job)] = job
        ready, _ = ray.wait(list(in_flight), num_returns=1)
        for ref in ready:
            job = in_flight.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayError as err:
                result = (failed_record(job, f"WorkerDied: the Ray task running this episode "
                                             f"failed ({MAX_ATTEMPTS} attempts; "
                                             f"{type(err).__name__}: {err})",
                                        attempts=MAX_ATTEMPTS), None)
            on_result(job, *result)


def sweep_meta(preset: str, argv: Sequence[str], map_errors: list[dict[str, str]],
               jobs: Sequence[Job]) -> dict[str, Any]:
    """What ``OUT/sweep.json`` records about the last command run into the folder."""
    return {"preset": preset, "argv": list(argv), "map_errors": map_errors,
            "episodes": len(jobs), "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
