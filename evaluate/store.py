"""A sweep's output folder: what it holds and how it is written.

- ``EpisodeLog``: ``OUT/episodes.jsonl``, one record a line, each written whole and flushed as
  its episode ends. Reading it back keeps the last record of each key, ignores (and reports) a
  partially written last line or a line that is not JSON; a sweep run again skips the keys
  already there, so a stopped sweep resumes and loses nothing. A write that fails part way
  (disk full) is cut back off, so the file never holds half a record before a whole one.
- One sweep per folder: ``OUT/sweep.json`` records the folder's sweep, its identity
  (``evaluate.jobs.sweep_identity``; the code version is recorded beside it, not part of it). A
  sweep whose identity differs is refused with ``SweepMismatchError`` naming what differs,
  unless it is run with ``append=True`` (``--append``): then the folder holds both, and the
  report keeps their rows apart. Running the same sweep again resumes it (``claim_folder``).
- ``FolderLock``: ``OUT/sweep.lock``, held (``fcntl.flock``) while a sweep runs, so a second
  sweep started on the folder is refused with ``SweepLockedError`` naming the process that holds it.
  The kernel drops the lock of a process that dies, so a lock left by a killed sweep (its pid
  no longer running) is taken over, with a warning.
- ``write_json`` (whole or not at all) and ``write_map_png``: the final merged map of each
  setting's first seed, and each map's ground truth, as PNGs under ``OUT/map_images/``
  (``MAP_IMAGES_DIR``).

An error writing the output (unwritable folder, disk full) is an ``OutputError`` naming the file
and the cause; what was written stays.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import platform
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from acslam_env.errors import ACSlamError
from acslam_env.rendering import map_image

from .episode import Job, code_version
from .jobs import identity_differences, map_label, sweep_identity

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; FolderLock then only records its holder
    fcntl = None

EPISODES_FILE = "episodes.jsonl"
SWEEP_FILE = "sweep.json"
LOCK_FILE = "sweep.lock"
SWEEP_FORMAT = 2  # sweep.json: {"format": 2, "sweeps": [...]}; format 1 had no identity
MAP_IMAGES_DIR = "map_images"  # the PNGs of the final merged maps and the truths


class OutputError(ACSlamError, OSError):
    """The sweep's output folder or a file in it cannot be written."""


class SweepLockedError(OutputError):
    """Another sweep is running into the same output folder."""


class SweepMismatchError(ACSlamError, ValueError):
    """The output folder holds another sweep's episodes (and ``append`` was not asked for)."""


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
                    "from an interrupted write); its episode runs again"
                )
            else:
                lines.append(tail)
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            record = _parse(line)
            if record is None:
                contents.warnings.append(
                    f"{self.path}: line {number} is not a JSON record; ignored"
                )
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
                view = view[os.write(fd, view) :]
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
    return (
        f"cannot write the sweep's output in {path.parent}: {cause} ({path.name}); "
        f"{kept} finished episode(s) are kept in {path}. Fix the cause (permissions, free "
        "space) or choose another --out, then run the same command again to resume."
    )


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` to ``path`` whole or not at all (a temporary file renamed over it)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {path} in {path.parent}: {err.strerror or err}") from err


def write_map_png(path: Path, cells: np.ndarray) -> None:
    """A grid as a PNG, north up: free white, unknown grey, walls black."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        ok = cv2.imwrite(str(path), map_image(cells)[::-1])
    except (OSError, cv2.error) as err:
        raise OutputError(f"cannot write {path} in {path.parent}: {err}") from err
    if not ok:
        raise OutputError(f"cannot write {path} in {path.parent}: OpenCV could not write it")


def default_out_dir(preset: str, identity: dict[str, Any], preset_identity: dict[str, Any]) -> Path:
    """The output folder of a sweep given no ``--out``: ``out/evaluate/PRESET`` when it is the
    preset's own sweep (``identity == preset_identity``), else ``out/evaluate/PRESET-MAPS-HASH``
    (HASH: 8 hex digits of the identity), so two different sweeps never share a folder and the
    same sweep run again finds its own."""
    root = Path("out") / "evaluate"
    if identity == preset_identity:
        return root / preset
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:8]
    maps = slug("+".join(map_label(m) for m in identity["maps"]))[:40].rstrip("_+")
    return root / f"{preset}-{maps}-{digest}"


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_")


def map_file(job: Job) -> str:
    """Where the setting's merged map goes, relative to the output folder."""
    return (
        f"{MAP_IMAGES_DIR}/{slug(job.map_label)}_{job.robots}R_{job.coordination}_"
        f"{slug(job.method)}.png"
    )


def truth_file(label: str) -> str:
    return f"{MAP_IMAGES_DIR}/truth_{slug(label)}.png"


# ---------------------------------------------------------- the lock; one sweep per folder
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
                    self.log(
                        f"warning: {self.path}: cannot lock ({err.strerror or err}); "
                        "nothing stops a second sweep started on this folder"
                    )
                    self._fd = fd
                    return self
                holder = _read_holder(fd)
                os.close(fd)
                raise SweepLockedError(
                    f"another sweep is running into {self.path.parent} "
                    f"({_holder_text(holder)}); wait for it to finish, or give this one "
                    "another --out"
                ) from None
        left = _read_holder(fd)
        if left.get("pid") and not _alive(left):
            self.log(
                f"warning: {self.path}: taking over the lock left by "
                f"{_holder_text(left)}, which is no longer running (killed?)"
            )
        me = {
            "pid": os.getpid(),
            "host": platform.node(),
            "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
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
    return (
        f"pid {holder['pid']} on {holder.get('host', '?')}, started {holder.get('started_at', '?')}"
    )


def claim_folder(
    out_dir: Path,
    jobs: Sequence[Job],
    done: dict[str, dict[str, Any]],
    append: bool = False,
    about: dict[str, Any] | None = None,
) -> dict[str, Any]:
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
                "folder (the report keeps their rows apart by every setting that differs)."
            )
        sweeps.append(
            {
                "identity": None,
                "episodes": len(done),
                "note": "episodes run before sweep identities were recorded",
            }
        )
    entry = next((s for s in sweeps if s.get("identity") == identity), None)
    if entry is None:
        known = [s for s in sweeps if s.get("identity")]
        if known and not append:
            nearest = min(known, key=lambda s: len(identity_differences(identity, s["identity"])))
            several = (
                f"{len(known)} sweeps; the nearest differs in: "
                if len(known) > 1
                else "another sweep; what differs: "
            )
            raise SweepMismatchError(
                f"{out_dir} holds {several}"
                f"{'; '.join(identity_differences(identity, nearest['identity']))}. Running "
                "this sweep into it would pool the two sweeps' episodes in the report. Give "
                "it another --out, or add --append to keep both sweeps in this folder (the "
                "report keeps their rows apart by every setting that differs)."
            )
        _check_map_names(out_dir, identity, known)
        entry = {"identity": identity, "first_run_at": _now()}
        sweeps.append(entry)
    entry.update(
        {k: v for k, v in (about or {}).items()},
        episodes=len(jobs),
        last_run_at=_now(),
        code_version=code_version(),
    )
    meta = {"format": SWEEP_FORMAT, "sweeps": sweeps}
    write_json(path, meta)
    return meta


def _check_map_names(
    out_dir: Path, identity: dict[str, Any], known: Sequence[dict[str, Any]]
) -> None:
    """One map name (the label in keys) must mean one map file over a folder's sweeps."""
    names: dict[str, str] = {}
    for spec in [m for s in known for m in s["identity"]["maps"]]:
        names.setdefault(map_label(spec), spec)
    for spec in identity["maps"]:
        other = names.get(map_label(spec), spec)
        if other != spec:
            raise SweepMismatchError(
                f"{out_dir}: the map name {map_label(spec)!r} is {other} in the folder and "
                f"{spec} here; their episodes would share keys. Give this sweep another --out."
            )


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")
