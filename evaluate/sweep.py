"""A sweep: ``run_sweep`` runs the jobs (``evaluate.jobs``) an output folder
(``evaluate.store``) does not hold yet, in worker processes on this machine or on a Ray
cluster, with a progress bar and an ETA.

Failures: an episode that raises is recorded as failed and the sweep goes on. A worker process
that dies (killed, out of memory) breaks the pool: the episodes that finished are kept, the ones
in flight are retried in a fresh pool, each alone once it has been lost before (so a crashing
episode cannot take others down with it), and recorded as failed with a message saying the
worker died after ``MAX_ATTEMPTS``. An error writing the output (unwritable folder, disk full)
stops the sweep with an ``OutputError`` naming the file and the cause; what was written stays.
"""

from __future__ import annotations

import sys
from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acslam_env.errors import ConfigError

from .episode import Job, failed_record, run_job
from .store import EpisodeLog, FolderLock, claim_folder, map_file, truth_file, write_map_png

MAX_ATTEMPTS = 3  # tries of an episode whose worker process died
BACKENDS = ("local", "ray")


# --------------------------------------------------------------------------- the runner
@dataclass
class SweepSummary:
    """What a call of ``run_sweep`` did."""

    total: int
    skipped: int
    ran: int = 0
    failed: int = 0
    warnings: list[str] = field(default_factory=list)


def run_sweep(
    jobs: Sequence[Job],
    out_dir: Path,
    workers: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    log: Callable[[str], None] = print,
    *,
    append: bool = False,
    about: dict[str, Any] | None = None,
    truths: dict[str, np.ndarray] | None = None,
) -> SweepSummary:
    """Run the jobs not yet in ``out_dir``'s log, appending one record per finished episode.

    The folder is locked while the sweep runs (``FolderLock``) and must hold this sweep, or
    none (``claim_folder``).

    Args:
        workers: worker processes (local backend; 0: run in this process) or the most tasks
            in flight (ray backend).
        retry_failed: run again the jobs whose last record failed (by default they are kept).
        append: run these jobs into a folder that holds another sweep, as a sweep of its own.
        about: what ``sweep.json`` says of the command (preset, argv, options given, ...).
        truths: {map label: ground-truth cells}, drawn to ``OUT/map_images/`` for the figures.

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
        return _run_missing(
            jobs, out_dir, episode_log, workers, backend, ray_address, retry_failed, progress, log
        )


def _run_missing(
    jobs: Sequence[Job],
    out_dir: Path,
    episode_log: EpisodeLog,
    workers: int,
    backend: str,
    ray_address: str | None,
    retry_failed: bool,
    progress: bool,
    log: Callable[[str], None],
) -> SweepSummary:
    contents = episode_log.prepare()
    for warning in contents.warnings:
        log(f"warning: {warning}")
    done = contents.records

    def finished(record: dict[str, Any] | None) -> bool:
        return record is not None and (record["status"] == "ok" or not retry_failed)

    todo = [job for job in jobs if not finished(done.get(job.key))]
    summary = SweepSummary(
        total=len(jobs), skipped=len(jobs) - len(todo), warnings=list(contents.warnings)
    )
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
            bar.set_postfix_str(
                f"{_label(job)}: " + (f"{cov:.0%}" if cov is not None else "failed"), refresh=False
            )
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
                    on_result(
                        job,
                        failed_record(
                            job,
                            f"WorkerDied: the worker process running this episode died "
                            f"({deaths[job.key]} attempts; {type(err).__name__}: {err})",
                            attempts=deaths[job.key],
                        ),
                        None,
                    )
                else:
                    queue.appendleft(job)
            pool.shutdown(wait=True)
            continue
        except BaseException:
            # Ctrl-C or an output error: stop now; what was written stays.
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _run_ray(
    jobs: Sequence[Job], on_result: OnResult, address: str | None, max_in_flight: int
) -> None:
    """The same episodes as Ray tasks; Ray retries a task whose worker died, up to
    ``MAX_ATTEMPTS`` tries, then it is recorded as failed."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "--backend ray needs the 'ray' package, which is not installed: "
            "pip install ray (or pip install -e '.[ray]')"
        ) from None
    # The cluster's nodes need acslam-env installed; this package (evaluate/, from a checkout
    # or installed as acslam_evaluate) travels with the job under its name as imported.
    ray.init(
        address=address,
        ignore_reinit_error=True,
        runtime_env={"py_modules": [str(Path(__file__).resolve().parent)]},
    )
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
                result = (
                    failed_record(
                        job,
                        f"WorkerDied: the Ray task running this episode "
                        f"failed ({MAX_ATTEMPTS} attempts; "
                        f"{type(err).__name__}: {err})",
                        attempts=MAX_ATTEMPTS,
                    ),
                    None,
                )
            on_result(job, *result)
