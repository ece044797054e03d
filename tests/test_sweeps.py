"""Sweeps that cannot mix, crash safety and honest statistics, on tiny sweeps: the
``small`` preset, 2 robots, async, 20 simulated seconds, one seed or a few."""

import errno
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import policies
from evaluate import cli, episode, store
from evaluate.episode import Job
from evaluate.jobs import build_jobs
from evaluate.paper_comparison import claims
from evaluate.report import build_report
from evaluate.statistics import compare, mann_whitney, smallest_p, summary
from evaluate.store import OutputError, SweepLockedError, SweepMismatchError
from evaluate.sweep import run_sweep
from sweep_args import tiny_sweep_args

TIME_S = 20.0
ROOT = Path(__file__).resolve().parent.parent
needs_fork = pytest.mark.skipif(
    multiprocessing.get_start_method() != "fork",
    reason="the test coordinator reaches the workers by fork",
)


def tiny_jobs(seeds: int = 1, methods=("frontier",), time_s: float = TIME_S, **env) -> list[Job]:
    return build_jobs(["small"], [2], ["async"], list(methods), seeds, time_s, env)


def lines(out: Path) -> list[str]:
    return (out / "episodes.jsonl").read_text().splitlines()


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in lines(out)]


def quiet(_: str) -> None:
    pass


def table_rows(report: str, first_header: str) -> list[list[str]]:
    """The rows (cells) of the report's table whose header starts with ``first_header``."""
    out, inside = [], False
    for line in report.splitlines():
        if line.startswith(f"| {first_header}"):
            inside, out = True, [line]
        elif inside and line.startswith("|"):
            out.append(line)
        elif inside:
            break
    return [[c.strip() for c in row.strip("|").split("|")] for row in out if "---" not in row]


# --------------------------------------------------------------------- sweeps that cannot mix
def test_a_different_sweep_is_refused_naming_what_differs_unless_appended(tmp_path, capsys):
    out = tmp_path / "out"
    args = tiny_sweep_args(out=out)
    assert cli.main([*args, "--time", "20"]) == 0
    before = (out / "episodes.jsonl").read_bytes()
    capsys.readouterr()
    # The same folder, another --time: refused, naming the difference; nothing is written.
    assert cli.main([*args, "--time", "10"]) == 2
    err = capsys.readouterr().err
    assert "--time: 10 s here, 20 s in the folder" in err
    assert "--append" in err and "another --out" in err
    assert (out / "episodes.jsonl").read_bytes() == before  # nothing ran, nothing was cut
    # The same sweep again resumes (nothing to do); with --append the other one runs too.
    assert cli.main([*args, "--time", "20"]) == 0
    assert len(lines(out)) == 1
    assert cli.main([*args, "--time", "10", "--append"]) == 0
    assert len(lines(out)) == 2
    meta = json.loads((out / "sweep.json").read_text())
    assert [s["identity"]["time_s"] for s in meta["sweeps"]] == [[20.0], [10.0]]
    # Both are this folder's sweeps now: either resumes without --append.
    assert cli.main([*args, "--time", "10"]) == 0
    report = (out / "report.md").read_text()
    # Never one row of n = 2: a row per time, and the header lists both sweeps' options.
    rows = table_rows(report, "map | robots | coord. | settings | method | n [seeds]")
    assert [(r[3], r[5]) for r in rows[1:]] == [("time_s=10", "1"), ("time_s=20", "1")]
    assert "This folder holds 2 sweeps" in report
    assert (
        "the `quick` preset with --maps, --robots, --coordination, --methods, --seeds, "
        "--time given): maps small; robots 2; coordination async; methods frontier; "
        "seeds 0; time 10 s; env defaults."
    ) in report
    # Units on every column of the measure tables.
    for header in (
        "map | robots | coord. | settings | method | n [seeds]",
        "map | robots | coord. | settings | method | SSIM",
    ):
        for cell in table_rows(report, header)[0][5:]:
            assert "[" in cell, cell
    assert "AE (paper_compat) [grey-level sum, paper script units]" in report


def test_env_settings_and_method_lists_are_part_of_the_identity(tmp_path):
    run_sweep(tiny_jobs(), tmp_path, workers=0, progress=False)
    with pytest.raises(SweepMismatchError, match=r"--env: unknown_cost=3 here, defaults in"):
        run_sweep(tiny_jobs(unknown_cost=3), tmp_path, workers=0, progress=False)
    with pytest.raises(
        SweepMismatchError,
        match=r"--methods: frontier, random here, frontier "
        r"in the folder",
    ):
        run_sweep(tiny_jobs(methods=("frontier", "random")), tmp_path, workers=0, progress=False)
    # The order options are given in is not part of it.
    run_sweep(
        build_jobs(["small"], [2], ["async"], ["frontier"], 1, TIME_S),
        tmp_path,
        workers=0,
        progress=False,
    )


def test_the_code_version_is_recorded_not_part_of_the_identity(tmp_path, monkeypatch):
    jobs = tiny_jobs(seeds=2)
    monkeypatch.setattr(episode, "code_version", lambda: "git aaaaaaa")
    run_sweep(jobs, tmp_path, workers=0, progress=False)
    path = tmp_path / "episodes.jsonl"
    path.write_text(lines(tmp_path)[0] + "\n")  # the second episode did not finish
    monkeypatch.setattr(episode, "code_version", lambda: "git bbbbbbb-dirty")
    assert run_sweep(jobs, tmp_path, workers=0, progress=False).ran == 1  # no refusal
    first, second = records(tmp_path)
    assert first["settings"]["code_version"] == "git aaaaaaa"
    assert second["settings"]["code_version"] == "git bbbbbbb-dirty"
    settings = second["settings"]
    assert settings["time_s"] == TIME_S and settings["env"]["max_time_s"] == TIME_S
    assert settings["env"]["unknown_cost"] > 0 and "method" in settings
    report = build_report(tmp_path).read_text()
    assert "git aaaaaaa (1 episodes); git bbbbbbb-dirty (1 episodes)" in report
    rows = table_rows(report, "map | robots | coord. | method | n [seeds]")
    assert len(rows) == 2 and rows[1][4] == "2"  # same settings: one row


def test_a_folder_from_before_identities_is_adopted_or_refused(tmp_path):
    run_sweep(tiny_jobs(), tmp_path, workers=0, progress=False)
    (tmp_path / "sweep.json").unlink()
    # Its episodes are all in this sweep: adopted.
    assert run_sweep(tiny_jobs(seeds=2), tmp_path, workers=0, progress=False).ran == 1
    (tmp_path / "sweep.json").unlink()
    with pytest.raises(SweepMismatchError, match="recorded no identity"):
        run_sweep(tiny_jobs(time_s=10.0), tmp_path, workers=0, progress=False)


# ---------------------------------------------------------------------------- crash safety
class _DiesOnce(policies.FrontierCoordinator):
    """Kills its own worker with SIGKILL after two decisions, the first time it runs."""

    name = "test_dies_once"
    marker: Path | None = None

    def reset(self, env):
        super().reset(env)
        self.steps = 0

    def act(self, observations, infos):
        self.steps += 1
        if self.steps == 3 and not self.marker.exists():
            self.marker.write_text("died")
            os.kill(os.getpid(), signal.SIGKILL)
        return super().act(observations, infos)


@needs_fork
def test_crash_a_worker_killed_mid_episode_loses_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(policies, "_REGISTRY", dict(policies._REGISTRY))
    policies.register(_DiesOnce.name, _DiesOnce)
    monkeypatch.setattr(_DiesOnce, "marker", tmp_path / "died")
    jobs = tiny_jobs(methods=("frontier", _DiesOnce.name))
    out = tmp_path / "out"
    done = run_sweep(jobs, out, workers=2, progress=False, log=quiet)
    assert (tmp_path / "died").exists()  # it did die, mid-episode
    assert (done.ran, done.failed) == (2, 0)  # run again in a fresh worker: finished
    assert {r["job"]["method"]: r["status"] for r in records(out)} == {
        "frontier": "ok",
        _DiesOnce.name: "ok",
    }
    assert run_sweep(jobs, out, workers=2, progress=False).ran == 0


SLOW_PARENT = textwrap.dedent("""
    import os, signal, sys, time
    import policies
    from evaluate import cli

    class Slow(policies.FrontierCoordinator):
        def act(self, observations, infos):
            time.sleep(0.2)
            return super().act(observations, infos)

    policies.register("test_slow", Slow)
    real_write, records = os.write, []

    def write(fd, data):  # killed while writing its second record, half of it on disk
        if b'"key"' in bytes(data):
            records.append(fd)
            if len(records) == 2:
                real_write(fd, bytes(data)[: len(data) // 2])
                os.kill(os.getpid(), signal.SIGKILL)
        return real_write(fd, data)

    os.write = write
    sys.exit(cli.main(sys.argv[1:]))
""")


@pytest.fixture(scope="module")
def killed_parent(tmp_path_factory):
    """A sweep in another process (frontier, then a slow method) killed with SIGKILL in the
    middle of writing its second record; while it ran, this process tried a sweep of its
    own on the same folder. Returns (folder, the parent's pid, what that try raised, the
    first record's line as the killed parent wrote it)."""
    out = tmp_path_factory.mktemp("killed") / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            SLOW_PARENT,
            *tiny_sweep_args(methods=("frontier", "test_slow"), time_s=TIME_S, out=out),
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    log = out / "episodes.jsonl"
    deadline = time.monotonic() + 120
    while not (log.exists() and log.read_bytes().endswith(b"\n")):
        assert parent.poll() is None, parent.stderr.read().decode()
        assert time.monotonic() < deadline, "the first episode did not finish"
        time.sleep(0.05)
    first = log.read_text()
    jobs = [Job("small", "small", 2, "async", m, 0, TIME_S) for m in ("frontier", "test_slow")]
    try:
        run_sweep(jobs, out, workers=0, progress=False, log=quiet)
        second_sweep = None
    except Exception as err:  # what it raised is what the tests look at
        second_sweep = err
    parent.wait(timeout=120)
    assert parent.returncode == -signal.SIGKILL, parent.stderr.read().decode()
    return out, parent.pid, second_sweep, first


def test_crash_two_sweeps_on_one_folder_the_second_is_refused(killed_parent):
    out, pid, second_sweep, first = killed_parent
    assert isinstance(second_sweep, SweepLockedError)
    assert f"pid {pid}" in str(second_sweep) and "another --out" in str(second_sweep)
    assert lines(out)[0] + "\n" == first  # the refused sweep touched nothing


def test_crash_the_parent_killed_mid_write_loses_nothing_and_resumes(killed_parent, monkeypatch):
    out, pid, _, first = killed_parent
    data = (out / "episodes.jsonl").read_text()
    assert data.startswith(first) and len(data) > len(first) and not data.endswith("\n")
    monkeypatch.setattr(policies, "_REGISTRY", dict(policies._REGISTRY))
    policies.register("test_slow", policies.FrontierCoordinator)
    seen = []
    jobs = [Job("small", "small", 2, "async", m, 0, TIME_S) for m in ("frontier", "test_slow")]
    done = run_sweep(jobs, out, workers=0, progress=False, log=seen.append)
    assert (done.ran, done.skipped) == (1, 1)
    assert any(f"lock left by pid {pid}" in w for w in seen)  # a stale lock: taken over
    assert any("partially written last line" in w for w in seen)
    assert lines(out)[0] + "\n" == first  # the finished episode, as it was
    assert [r["job"]["method"] for r in records(out)] == ["frontier", "test_slow"]


def test_crash_disk_full_on_a_record_keeps_the_log_whole_and_resumes(tmp_path, monkeypatch):
    jobs = tiny_jobs(seeds=3)
    real_write, writes = os.write, []

    def full_disk(fd, data):
        if b'"key"' in bytes(data):
            writes.append(fd)
            if len(writes) == 2:  # half of the second record fits, then the disk is full
                real_write(fd, bytes(data)[: len(data) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(store.os, "write", full_disk)
    with pytest.raises(OutputError, match=r"No space left on device.*1 finished episode"):
        run_sweep(jobs, tmp_path, workers=0, progress=False)
    monkeypatch.setattr(store.os, "write", real_write)
    data = (tmp_path / "episodes.jsonl").read_text()
    assert data.endswith("\n") and len(data.splitlines()) == 1  # the half line was cut off
    first = lines(tmp_path)[0]
    seen = []
    done = run_sweep(jobs, tmp_path, workers=0, progress=False, log=seen.append)
    assert (done.ran, done.skipped) == (2, 1) and not seen
    assert lines(tmp_path)[0] == first
    assert [r["job"]["seed"] for r in records(tmp_path)] == [0, 1, 2]


# ---------------------------------------------------------------------- honest statistics
def test_the_smallest_possible_p_against_hand_values():
    # 2 / C(n1 + n2, n1): the two most extreme of the equally likely orderings.
    assert smallest_p(3, 3) == pytest.approx(2 / 20) == pytest.approx(0.1)
    assert smallest_p(2, 2) == pytest.approx(2 / 6)
    assert smallest_p(4, 3) == pytest.approx(2 / 35)
    assert smallest_p(5, 5) == pytest.approx(2 / 252)
    assert smallest_p(1, 1) == 1.0
    # It is what the exact test gives for samples that do not overlap.
    assert mann_whitney([1, 2, 3], [4, 5, 6])[1] == pytest.approx(smallest_p(3, 3))
    assert mann_whitney([1, 2, 3, 4, 5], [6, 7, 8, 9, 10])[1] == pytest.approx(2 / 252)
    assert compare([1, 2, 3], [4, 5, 6])["verdict"] == "too few"
    assert compare([1, 2, 3, 4, 5], [6, 7, 8, 9, 10])["verdict"] == "reversed"
    assert compare([6, 7, 8, 9, 10], [1, 2, 3, 4, 5])["verdict"] == "significant"
    # Lower is better (RMSE, AE): lower values are the better side.
    assert (
        compare([1, 2, 3, 4, 5], [6, 7, 8, 9, 10], higher_is_better=False)["verdict"]
        == "significant"
    )


def test_bootstrap_intervals_stay_within_the_quantitys_range():
    # A normal-theory interval of these would reach 1.074 (coverage above 100 %) and -0.33
    # (a negative length): the bootstrap's stays inside, and the report's is seeded.
    high = summary([0.9, 0.95, 1.0], (0.0, 1.0))
    assert 0.9 <= high["ci_low"] <= high["ci_high"] <= 1.0
    low = summary([0.0, 0.01, 0.3], (0.0, float("inf")))
    assert low["ci_low"] >= 0.0
    assert summary([0.2, 0.5, 0.7, 0.9]) == summary([0.2, 0.5, 0.7, 0.9])
    assert summary([0.4, 0.4])["ci_low"] == summary([0.4, 0.4])["ci_high"] == 0.4


def test_a_significantly_reversed_claim_is_marked_apart_from_not_significant():
    def seeds(*coverage):
        return [
            {"metrics": {"coverage": c, "ssim": 0.5, "rmse": 0.1, "alignment_error_m": 0.1}}
            for c in coverage
        ]

    groups = {
        ("m", 3, "async", "", "acslam"): seeds(0.10, 0.11, 0.12, 0.13, 0.14),
        ("m", 3, "async", "", "mags"): seeds(0.50, 0.51, 0.52, 0.53, 0.54),
        ("m", 3, "sync", "", "acslam"): seeds(0.50, 0.52, 0.54),
        ("m", 3, "sync", "", "mags"): seeds(0.40, 0.41, 0.42),
    }
    text = "\n".join(claims(groups))
    line = next(t for t in text.splitlines() if "acslam covers more than mags" in t)
    assert (
        "holds in 1 of 2 here (0 significant, **1 significantly reversed**, 1 cannot be "
        "significant with these n" in line
    )
    assert "m 3R async: 12.0 vs 52.0 % (p = 0.0079, **significantly reversed**)" in line
    assert "m 3R sync: 52.0 vs 41.0 % (p = 0.1, cannot be significant with these n)" in line
    assert "3 vs 3 seeds: smallest possible p = 0.1" in text  # said once, at the top


def test_tables_i_and_ii_leave_out_timed_out_requests_when_asked():
    from evaluate.records import count_timed_out, pooled

    # Two episodes' records: 5 requests, 2 timed out (logged with PER_UNK = RAD = 0).
    managed = [
        {
            "per_unk": [60.0, 0.0, 50.0],
            "rad_m": [1.0, 0.0, 1.25],
            "merge_timeout": [False, True, False],
        },
        {"per_unk": [0.0, 40.0], "rad_m": [0.0, 1.5], "merge_timeout": [True, False]},
    ]
    assert pooled(managed, "per_unk") == [60.0, 0.0, 50.0, 0.0, 40.0]
    assert pooled(managed, "per_unk", answered_only=True) == [60.0, 50.0, 40.0]
    assert pooled(managed, "rad_m", answered_only=True) == [1.0, 1.25, 1.5]
    assert count_timed_out(managed) == 2
    # A record without a merge_timeout list counts every request as answered, none timed out.
    no_list = [{"per_unk": [60.0, 50.0], "rad_m": [1.0, 1.0]}]
    assert pooled(no_list, "per_unk", answered_only=True) == [60.0, 50.0]
    assert count_timed_out(no_list) == 0
