"""A sweep: the grid of jobs, where its records go, and the workers that run them.

- ``build_jobs``: maps x robots x coordination x methods x seeds -> ``Job``s, checked first.
- ``EpisodeLog``: ``OUT/episodes.jsonl``, one record a line, each written whole and flushed as
  its episode ends. Reading it back keeps the last record of each key, ignores (and reports) a
  partially written last line or a line that is not JSON; a sweep run again skips the keys
  already there, so a stopped sweep resumes and loses nothing. A write that fails part way
  (disk full) is cut back off, so the file never holds half a record before a whole one.
- One sweep per folder: ``OUT/sweep.json`` records the folder's sweep, its identity
  (``sweep_identity``: the maps, robot counts, coordinations, methods, seeds, time and env
  settings of its jobs; the code version is recorded beside it, not part of it). A sweep whose
  identity differs is refused with ``SweepMismatchError`` naming what differs, unless it is run with
  ``append=True`` (``--append``): then the folder holds both, and the report keeps their rows
  apart. Running the same sweep again resumes it.
- ``FolderLock``: ``OUT/sweep.lock``, held (``fcntl.flock``) while a sweep runs, so a second
  sweep started on the folder is refused with ``SweepLockedError`` naming the process that holds it.
  The kernel drops the lock of a process that dies, so a lock left by a killed sweep (its pid
  no longer running) is taken over, with a warning.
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

import contextlib
import errno
import json
import os
import platform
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
from evaluate.episode import Job, code_version, failed_record, jsonable, parse_method, run_job

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; FolderLock then only records its holder
    fcntl = None

EPISODES_FILE = "episodes.jsonl"
SWEEP_FILE = "sweep.json"
LOCK_FILE = "sweep.lock"
SWEEP_FORMAT = 2  # sweep.json: {"format": 2, "sweeps": [...]}; format 1 had no identity
MAPS_DIR = "maps"
MAX_ATTEMPTS = 3  # tries of an episode whose worker process died
BACKENDS = ("local", "ray")
COORDINATIONS = ("sync", "async")
# Env settings each job sets itself, and the option that gives them.
JOB_SETTINGS = {"map": "--maps", "num_robots": "--robots", "coordination": "--coordination",
                "max_time_s": "--time"}


class OutputError(ACSlamError, OSError):
    """The sweep's output folder or a file in it cannot be written."""


class SweepLockedError(OutputError):
    """Another sweep is running into the same output folder."""


class SweepMismatchError(ACSlamError, ValueError):
    """The output folder holds another sweep's episodes (and ``append`` was not asked for)."""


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
        """Write one record as one line and flush it to disk. A write that fails part way
        (disk full) is cut back to the file's length before it, so the log stays whole."""
        data = (json.dumps(record, sort_keys=True, allow_nan=False) + "\n").encode("utf-8")
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as err:
            raise OutputError(_write_failure(self.path, err, kept)) from err
        try:
            start = os.fstat(fd).st_size
            view = memoryview(data)
            while view:  # os.write may write less than asked
                view = view[os.write(fd, view):]
            os.fsync(fd)
        except OSError as err:
            with contextlib.suppress(OSError):  # else the next prepare() cuts the torn tail
                os.ftruncate(fd, start)
            raise OutputError(_write_failure(self.path, err, kept)) from err
        finally:
            os.close(fd)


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
    """Write ``data`` to ``path`` whole or not at all (a temporary file renamed over it)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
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


# ------------------------------------------------------------------ one sweep per folder
IDENTITY_OPTIONS = {"maps": "--maps", "robots": "--robots", "coordination": "--coordination",
                    "methods": "--methods", "seeds": "--seeds", "time_s": "--time",
                    "env": "--env"}


def map_identity(spec: str) -> str:
    """A map as the identity holds it: a preset's name, or the yaml's absolute path."""
    return spec if spec in presets() else str(Path(spec).resolve())


def sweep_identity(jobs: Sequence[Job]) -> dict[str, Any]:
    """What makes a sweep this sweep: the values each option takes over its jobs (maps,
    robot counts, coordinations, methods, seeds, time [s], env settings), each sorted, so the
    order options were given in does not matter. The code version is not part of it."""
    envs = {json.dumps(jsonable(j.env), sort_keys=True): j.env for j in jobs}
    return {"maps": sorted({map_identity(j.map) for j in jobs}),
            "robots": sorted({j.robots for j in jobs}),
            "coordination": sorted({j.coordination for j in jobs}),
            "methods": sorted({j.method for j in jobs}),
            "seeds": sorted({j.seed for j in jobs}),
            "time_s": sorted({float(j.time_s) for j in jobs}),
            "env": [jsonable(envs[k]) for k in sorted(envs)]}


def describe_values(name: str, values: list[Any]) -> str:
    """An identity option's values in words: ``0-2``, ``300 s``, ``unknown_cost=3``."""
    if name == "seeds" and values and values == list(range(values[0], values[-1] + 1)):
        return f"{values[0]}-{values[-1]}" if len(values) > 1 else str(values[0])
    if name == "time_s":
        return ", ".join(f"{v:g} s" for v in values)
    if name == "env":
        texts = [", ".join(f"{k}={json.dumps(v)}" for k, v in sorted(env.items())) or "defaults"
                 for env in values]
        return "; ".join(texts)
    if name == "maps":
        return ", ".join(map_label(v) if v in presets() else v for v in values)
    return ", ".join(str(v) for v in values)


def identity_differences(here: dict[str, Any], there: dict[str, Any]) -> list[str]:
    """``"time_s: 20 s here, 300 s in the folder"`` for each option that differs."""
    return [f"{IDENTITY_OPTIONS.get(name, name)}: {describe_values(name, here.get(name, []))} "
            f"here, {describe_values(name, there.get(name, []))} in the folder"
            for name in IDENTITY_OPTIONS if here.get(name) != there.get(name)]


class FolderLock:
    """``OUT/sweep.lock`` held while a sweep writes into ``OUT``.

    The lock is ``fcntl.flock`` on the file, which the kernel releases when its process dies
    (SIGKILL included), so a killed sweep never leaves the folder locked; the file holds the
    holder's pid, host and start time, to name it in the refusal and to notice a lock left
    behind. The file stays in the folder between sweeps.
    """

    def __init__(self, out_dir: Path, log: Callable[[str], None] = print) -> None:
        self.path = Path(out_dir) / LOCK_FILE
        self.log = log
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise OutputError(_write_failure(self.path, err, 0)) from err
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                if err.errno not in (errno.EWOULDBLOCK, errno.EACCES, errno.EAGAIN):
                    # A file system without locks (some network mounts): run, unprotected.
                    self.log(f"warning: {self.path}: cannot lock ({err.strerror or err}); "
                             "nothing stops a second sweep started on this folder")
                    self._fd = fd
                    return self
                holder = _read_holder(fd)
                os.close(fd)
                raise SweepLockedError(
                    f"another sweep is running into {self.path.parent} "
                    f"({_holder_text(holder)}); wait for it to finish, or give this one "
                    "another --out") from None
        left = _read_holder(fd)
        if left.get("pid") and not _alive(left):
            self.log(f"warning: {self.path}: taking over the lock left by "
                     f"{_holder_text(left)}, which is no longer running (killed?)")
        me = {"pid": os.getpid(), "host": platform.node(),
              "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        try:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, (json.dumps(me) + "\n").encode())
        except OSError as err:
            os.close(fd)
            raise OutputError(_write_failure(self.path, err, 0)) from err
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)  # nobody holds it now
            os.close(self._fd)  # releases the flock
            self._fd = None


def _read_holder(fd: int) -> dict[str, Any]:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        holder = json.loads(os.read(fd, 4096) or b"{}")
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


def _alive(holder: dict[str, Any]) -> bool:
    """Whether the lock's holder still runs (on another host: assumed so)."""
    if holder.get("host") != platform.node():
        return True
    try:
        os.kill(int(holder["pid"]), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, TypeError, OverflowError):
        return True
    return True


def _holder_text(holder: dict[str, Any]) -> str:
    if not holder.get("pid"):
        return "process unknown"
    return (f"pid {holder['pid']} on {holder.get('host', '?')}, started "
            f"{holder.get('started_at', '?')}")


def claim_folder(out_dir: Path, jobs: Sequence[Job], done: dict[str, dict[str, Any]],
                 append: bool = False, about: dict[str, Any] | None = None) -> dict[str, Any]:
    """Check that ``jobs`` are the sweep ``out_dir`` holds (or, with ``append``, add them as
    another sweep of it), and write the folder's ``sweep.json``; returns what it wrote.

    ``done``: the records already in the folder's log. A folder from before identities were
    recorded (no ``sweep.json``, or one without ``sweeps``) is this sweep when each of its
    records is one of these jobs.

    Raises:
        SweepMismatchError: the folder holds another sweep and ``append`` is false, or (with
            ``append``) one map name stands for two different map files.
    """
    out_dir = Path(out_dir)
    path = out_dir / SWEEP_FILE
    meta: dict[str, Any] = {}
    if path.exists():
        try:
            meta = json.loads(path.read_text())
        except (OSError, ValueError):
            meta = {}  # written whole (write_json) since format 2: an old or foreign file
    sweeps: list[dict[str, Any]] = list(meta.get("sweeps", [])) if isinstance(meta, dict) else []
    identity = sweep_identity(jobs)
    keys = {job.key for job in jobs}
    if not sweeps and done and not set(done) <= keys:
        strangers = [r for k, r in done.items() if k not in keys]
        example = strangers[0].get("job", {})
        if not append:
            raise SweepMismatchError(
                f"{out_dir} holds {len(done)} episodes, {len(strangers)} of them not in this "
                f"sweep (e.g. {example.get('map_label')} {example.get('robots')}R "
                f"{example.get('coordination')} {example.get('method')} seed "
                f"{example.get('seed')}, {example.get('time_s')} s), from a sweep that "
                f"recorded no identity; running this one into it would pool them in the "
                "report. Give this sweep another --out, or add --append to keep both in this "
                "folder (the report keeps their rows apart by every setting that differs).")
        sweeps.append({"identity": None, "episodes": len(done),
                       "note": "episodes run before sweep identities were recorded"})
    entry = next((s for s in sweeps if s.get("identity") == identity), None)
    if entry is None:
        known = [s for s in sweeps if s.get("identity")]
        if known and not append:
            nearest = min(known, key=lambda s: len(identity_differences(identity,
                                                                         s["identity"])))
            several = (f"{len(known)} sweeps; the nearest differs in: " if len(known) > 1
                       else "another sweep; what differs: ")
            raise SweepMismatchError(
                f"{out_dir} holds {several}"
                f"{'; '.join(identity_differences(identity, nearest['identity']))}. Running "
                "this sweep into it would pool the two sweeps' episodes in the report. Give "
                "it another --out, or add --append to keep both sweeps in this folder (the "
                "report keeps their rows apart by every setting that differs).")
        _check_map_names(out_dir, identity, known)
        entry = {"identity": identity, "first_run_at": _now()}
        sweeps.append(entry)
    entry.update({k: v for k, v in (about or {}).items()}, episodes=len(jobs),
                 last_run_at=_now(), code_version=code_version())
    meta = {"format": SWEEP_FORMAT, "sweeps": sweeps}
    write_json(path, meta)
    return meta


def _check_map_names(out_dir: Path, identity: dict[str, Any],
                     known: Sequence[dict[str, Any]]) -> None:
    """One map name (the label in keys) must mean one map file over a folder's sweeps."""
    names: dict[str, str] = {}
    for spec in [m for s in known for m in s["identity"]["maps"]]:
        names.setdefault(map_label(spec), spec)
    for spec in identity["maps"]:
        other = names.get(map_label(spec), spec)
        if other != spec:
            raise SweepMismatchError(
                f"{out_dir}: the map name {map_label(spec)!r} is {other} in the folder and "
                f"{spec} here; their episodes would share keys. Give this sweep another --out.")


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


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
              progress: bool = True, log: Callable[[str], None] = print, *,
              append: bool = False, about: dict[str, Any] | None = None,
              truths: dict[str, np.ndarray] | None = None) -> SweepSummary:
    """Run the jobs not yet in ``out_dir``'s log, appending one record per finished episode.

    The folder is locked while the sweep runs (``FolderLock``) and must hold this sweep, or
    none (``claim_folder``).

    Args:
        workers: worker processes (local backend; 0: run in this process) or the most tasks
            in flight (ray backend).
        retry_failed: run again the jobs whose last record failed (by default they are kept).
        append: run these jobs into a folder that holds another sweep, as a sweep of its own.
        about: what ``sweep.json`` says of the command (preset, argv, options given, ...).
        truths: {map label: ground-truth cells}, drawn to ``OUT/maps/`` for the figures.

    Raises:
        OutputError: the output cannot be written (finished records stay in the log).
        SweepLockedError: another sweep is running into ``out_dir``.
        SweepMismatchError: ``out_dir`` holds another sweep and ``append`` is false.
        ConfigError: a bad backend or worker count, or ray missing for ``backend="ray"``.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"--backend {backend!r}: allowed: {', '.join(BACKENDS)}")
    if workers < 0:
        raise ConfigError(f"--workers must be >= 0, got {workers}")
    out_dir = Path(out_dir)
    with FolderLock(out_dir, log):
        episode_log = EpisodeLog(out_dir)
        claim_folder(out_dir, jobs, episode_log.read().records, append, about)
        for label, cells in (truths or {}).items():
            write_map_png(out_dir / truth_file(label), cells)
        return _run_missing(jobs, out_dir, episode_log, workers, backend, ray_address,
                            retry_failed, progress, log)


def _run_missing(jobs: Sequence[Job], out_dir: Path, episode_log: EpisodeLog, workers: int,
                 backend: str, ray_address: str | None, retry_failed: bool, progress: bool,
                 log: Callable[[str], None]) -> SweepSummary:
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
