"""The evaluation harness: records, resume, failures, the report and the command line, on tiny
sweeps (the ``small`` preset, 20 simulated seconds)."""

import json
import math
import multiprocessing
import os
import sys
import types

import numpy as np
import pytest

import policies
from acslam_env import make_preset
from acslam_env.errors import ConfigError
from acslam_env.world import FREE, OCCUPIED
from evaluate import cli
from evaluate.episode import Job, parse_method, run_job
from evaluate.jobs import build_jobs
from evaluate.paper_comparison import claims, paper_comparison
from evaluate.report import busy_time_s, compute_line, duration_text
from evaluate.statistics import mann_whitney, summary
from evaluate.store import EpisodeLog, OutputError
from evaluate.sweep import run_sweep
from evaluate.tables import paper_coverage_table, series_at
from sweep_args import tiny_sweep_args

TIME_S = 20.0


def tiny_jobs(seeds: int = 2, methods=("frontier",), **env) -> list[Job]:
    return build_jobs(["small"], [2], ["async"], list(methods), seeds, TIME_S, env)


def records(out) -> list[dict]:
    return [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]


def without_timing(record: dict) -> dict:
    return {k: v for k, v in record.items() if k != "timing"}


def test_a_record_holds_the_settings_metrics_and_series():
    record, cells = run_job(Job("small", "small", 2, "async", "acslam", 0, TIME_S, save_map=True))
    assert record["status"] == "ok" and record["error"] is None
    assert record["job"]["method"] == "acslam" and record["settings"]["env"]["num_robots"] == 2
    m = record["metrics"]
    assert 0 < m["coverage"] <= 1 and m["distance_m"] > 0
    assert m["ssim"] <= 1 and m["rmse"] >= 0 and 0 <= m["acceptance_index"] <= 1
    assert record["series"]["time_s"] == [0.0, 10.0, 20.0]
    assert record["series"]["coverage"][-1] == pytest.approx(m["coverage"])
    management = record["management"]
    assert len(management["points_before"]) == len(management["per_unk"]) > 0
    assert len(record["robots"]["distance_m"]) == 2
    assert cells is not None and cells.shape == make_preset("small").shape
    json.dumps(record, allow_nan=False)  # plain JSON
    # The paper scripts' coverage needs a map's fixed area: not recorded on other maps.
    assert "coverage_paper" not in m and "coverage_paper" not in record["series"]


def test_a_record_on_a_paper_map_holds_the_paper_scripts_measures():
    record, cells = run_job(
        Job(
            "willow_garage",
            "willow_garage",
            2,
            "async",
            "frontier",
            0,
            TIME_S,
            env={"start_layout": "paper"},
            save_map=True,
        )
    )
    assert record["status"] == "ok", record.get("traceback")
    m, series = record["metrics"], record["series"]
    known = np.count_nonzero((cells == FREE) | (cells == OCCUPIED))
    assert m["coverage_paper"] == pytest.approx(known * 0.05**2 / 2071.95)
    assert len(series["coverage_paper"]) == len(series["time_s"]) == 3
    assert series["coverage_paper"][-1] == pytest.approx(m["coverage_paper"])
    assert -1 <= m["ssim_paper_compat_cropped"] <= 1 and m["rmse_paper_compat_cropped"] >= 0


def test_sweep_resumes_after_an_interruption_and_a_torn_write(tmp_path):
    jobs = tiny_jobs(seeds=2)
    first = run_sweep(jobs, tmp_path, workers=0, progress=False)
    assert (first.ran, first.skipped, first.failed) == (2, 0, 0)
    whole = records(tmp_path)
    # Interrupted while writing the second line: half of it is on disk.
    path = tmp_path / "episodes.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + lines[1][: len(lines[1]) // 2])
    seen = []
    again = run_sweep(jobs, tmp_path, workers=0, progress=False, log=seen.append)
    assert (again.ran, again.skipped) == (1, 1)
    assert any("partially written last line" in w for w in seen)
    rerun = records(tmp_path)
    assert len(rerun) == 2
    # Seeded: the episode run again is the same apart from its wall-clock fields.
    assert without_timing(rerun[1]) == without_timing(whole[1])
    assert run_sweep(jobs, tmp_path, workers=0, progress=False).ran == 0


def test_a_failing_episode_is_recorded_and_the_sweep_goes_on(tmp_path):
    # build_jobs rejects a bad setting up front; a job made by hand reaches the episode.
    bad = Job("small", "small", 2, "async", "frontier", 0, TIME_S, {"lidar_range_m": -1.0})
    jobs = [*tiny_jobs(seeds=1), bad]
    done = run_sweep(jobs, tmp_path, workers=0, progress=False, log=lambda _: None)
    assert (done.ran, done.failed) == (2, 1)
    ok, failed = records(tmp_path)
    assert ok["status"] == "ok"
    assert failed["status"] == "failed" and "lidar_range_m" in failed["error"]
    assert "Traceback" in failed["traceback"]
    # Kept on a rerun, run again when asked.
    assert run_sweep(jobs, tmp_path, workers=0, progress=False).ran == 0
    assert (
        run_sweep(
            jobs, tmp_path, workers=0, progress=False, retry_failed=True, log=lambda _: None
        ).ran
        == 1
    )


def test_same_seed_in_a_worker_process_gives_the_same_record(tmp_path):
    jobs = tiny_jobs(seeds=1, methods=("mags",))
    run_sweep(jobs, tmp_path / "here", workers=0, progress=False)
    run_sweep(jobs, tmp_path / "worker", workers=1, progress=False)
    here, worker = records(tmp_path / "here")[0], records(tmp_path / "worker")[0]
    assert here["timing"]["pid"] != worker["timing"]["pid"]
    assert without_timing(here) == without_timing(worker)


class _KillsItsWorker(policies.FrontierCoordinator):
    """A coordinator whose process dies at once (as if killed)."""

    name = "test_kills_worker"

    def reset(self, env):
        os._exit(1)


@pytest.mark.skipif(
    multiprocessing.get_start_method() != "fork",
    reason="the test coordinator reaches the workers by fork",
)
def test_a_dying_worker_is_retried_then_recorded(tmp_path, monkeypatch):
    # Registered for this test only: the registry is the package's, shared by every test.
    monkeypatch.setattr(policies, "_REGISTRY", dict(policies._REGISTRY))
    policies.register(_KillsItsWorker.name, _KillsItsWorker)
    jobs = tiny_jobs(seeds=1) + tiny_jobs(seeds=1, methods=(_KillsItsWorker.name,))
    done = run_sweep(jobs, tmp_path, workers=2, progress=False, log=lambda _: None)
    assert (done.ran, done.failed) == (2, 1)
    by_method = {r["job"]["method"]: r for r in records(tmp_path)}
    assert by_method["frontier"]["status"] == "ok"
    dead = by_method[_KillsItsWorker.name]
    assert dead["status"] == "failed" and "worker process" in dead["error"]
    assert dead["timing"]["attempts"] == 3


def test_an_unwritable_output_folder_is_a_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError, match="file"):
        run_sweep(tiny_jobs(seeds=1), blocker / "out", workers=0, progress=False)


def test_a_failed_write_names_the_folder_and_keeps_the_records(tmp_path, monkeypatch):
    jobs = tiny_jobs(seeds=2)
    calls = []

    def full_disk(self, record, kept):
        if calls:
            raise OutputError(
                f"cannot write the sweep's output in {self.out_dir}: No space left on device"
            )
        calls.append(record)
        real_append(self, record, kept)

    real_append = EpisodeLog.append
    monkeypatch.setattr(EpisodeLog, "append", full_disk)
    with pytest.raises(OutputError, match=str(tmp_path)):
        run_sweep(jobs, tmp_path, workers=0, progress=False)
    assert len(records(tmp_path)) == 1


def test_the_command_line_runs_a_sweep_and_the_report_rebuilds(tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main(
        tiny_sweep_args(
            maps=("small", str(tmp_path / "missing.yaml")),
            methods=("frontier", "acslam"),
            seeds=2,
            time_s=TIME_S,
            out=out,
        )
    )
    assert rc == 0
    report = (out / "report.md").read_text()
    for part in (
        "## Claims",
        "acslam covers more than frontier",
        "Mann-Whitney",
        "PER_UNK usage",
        "RAD usage",
        "Table III",
        "paper_compat",
        "missing.yaml",
    ):
        assert part in report
    for figure in (
        "coverage_over_time.png",
        "final_coverage.png",
        "frontier_points.png",
        "maps_small.png",
        "map_images/truth_small.png",
    ):
        assert (out / figure).exists(), figure
    (out / "report.md").unlink()
    assert cli.main(["report", str(out)]) == 0
    assert (out / "report.md").read_text() == report
    assert "report:" in capsys.readouterr().out


def test_bad_settings_are_clear_errors(capsys):
    with pytest.raises(ConfigError, match="available"):
        build_jobs(["small"], [2], ["async"], ["nope"], 1, TIME_S)
    with pytest.raises(ConfigError, match="robots"):
        build_jobs(["small"], [0], ["async"], ["frontier"], 1, TIME_S)
    with pytest.raises(ConfigError, match="share the name"):
        build_jobs(["a/x.yaml", "b/x.yaml"], [2], ["async"], ["frontier"], 1, TIME_S)
    assert parse_method("rl:models/ppo.zip") == ("rl", {"path": "models/ppo.zip"})
    assert parse_method("acslam") == ("acslam", {})
    assert parse_method("mags:candidates=merged") == ("mags", {"candidates": "merged"})
    assert parse_method("acslam:max_pts=5,per_unk=0.6") == (
        "acslam",
        {"max_pts": 5, "per_unk": 0.6},
    )
    with pytest.raises(ConfigError, match="NAME:PATH"):
        parse_method("rl:")
    assert cli.main(["--methods", "nope", "--no-progress"]) == 2
    assert "unknown coordinator" in capsys.readouterr().err
    # --env: values read as JSON, checked against the env's settings before any episode runs.
    assert cli.parse_env_settings(
        ['frontier_detectors=["opencv","rrt_global"]', "slam=odometry", "unknown_cost=3"]
    ) == {"frontier_detectors": ["opencv", "rrt_global"], "slam": "odometry", "unknown_cost": 3}
    with pytest.raises(ConfigError, match="NAME=VALUE"):
        cli.parse_env_settings(["unknown_cost"])
    with pytest.raises(ConfigError, match=r"unknown setting 'unknown_cots' \(did you mean"):
        build_jobs(["small"], [2], ["async"], ["frontier"], 1, TIME_S, {"unknown_cots": 3})
    with pytest.raises(ConfigError, match=r"unknown_cost.*\[1.0, 1000.0\]"):
        build_jobs(["small"], [2], ["async"], ["frontier"], 1, TIME_S, {"unknown_cost": 0.5})
    with pytest.raises(ConfigError, match="set by --robots"):
        build_jobs(["small"], [2], ["async"], ["frontier"], 1, TIME_S, {"num_robots": 4})
    # 0 is a value given, not "use the preset's": it reaches the checks.
    assert cli.main(["--seeds", "0", "--no-progress"]) == 2
    assert "--seeds must be at least 1, got 0" in capsys.readouterr().err
    assert cli.main(["--time", "0", "--no-progress"]) == 2
    assert "--time must be > 0" in capsys.readouterr().err


def test_ray_backend_without_ray_names_the_package(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ConfigError, match="pip install ray"):
        run_sweep(tiny_jobs(seeds=1), tmp_path, backend="ray", progress=False)


def test_ray_backend_runs_the_episode_function(tmp_path, monkeypatch):
    """A stand-in for ray that runs each task at once: the backend's bookkeeping."""
    fake = types.ModuleType("ray")
    fake.exceptions = types.SimpleNamespace(RayError=RuntimeError)
    fake.init = lambda **kwargs: fake.__dict__.setdefault("init_kwargs", kwargs)

    class Ref:  # hashable, as Ray's object refs are
        def __init__(self, value):
            self.value = value

    def remote(**options):
        def wrap(fn):
            return types.SimpleNamespace(remote=lambda *a: Ref(fn(*a)))

        return wrap

    fake.remote = remote
    fake.wait = lambda refs, num_returns: (refs[:num_returns], refs[num_returns:])
    fake.get = lambda ref: ref.value
    monkeypatch.setitem(sys.modules, "ray", fake)
    jobs = tiny_jobs(seeds=1)
    assert run_sweep(jobs, tmp_path, backend="ray", progress=False).ran == 1
    assert records(tmp_path)[0]["status"] == "ok"
    assert "py_modules" in fake.init_kwargs["runtime_env"]


def test_statistics_against_hand_values():
    s = summary([1.0, 2.0, 3.0, None])
    assert s["n"] == 3 and s["mean"] == 2.0 and s["std"] == pytest.approx(1.0)
    # Percentile bootstrap: a resample of 3 values is all the smallest with probability
    # 1/27 = 3.7 % > 2.5 %, so the 95 % interval is exactly [min, max].
    assert (s["ci_low"], s["ci_high"]) == (1.0, 3.0)
    u, p = mann_whitney([1, 2, 3], [4, 5, 6])
    assert u == 0.0 and p == pytest.approx(0.1)  # exact: 2 of the 20 orderings are as extreme


def test_wall_time_of_a_resumed_sweep_leaves_out_the_gap():
    # Two workers overlapping in [0, 15], then, after a 5 s gap, a resumed run in [20, 25].
    assert busy_time_s([(20, 25), (0, 10), (5, 15), (21, 22)]) == 20.0
    records = [
        {
            "timing": {
                "started_at": f"2026-01-01T00:00:{s:02d}+00:00",
                "wall_s": w,
                "host": "h",
                "pid": pid,
            }
        }
        for s, w, pid in [(0, 10.0, 1), (5, 10.0, 2), (20, 5.0, 3)]
    ]
    line = compute_line(records)
    assert "in 3 worker processes" in line
    assert "25 s of worker time" in line and "20 s of wall time" in line  # not "0.01 h"


def test_the_paper_comparison_sets_hand_values_beside_the_published_ones():
    def record(coverage, management=None):
        return {
            "metrics": {"coverage": coverage, "ssim_paper_compat": 0.5, "rmse_paper_compat": 40.0},
            "management": management,
        }

    managed = {
        "points_before": [10, 10],
        "points_after": [2, 3],
        "per_unk": [60.0, 40.0],
        "rad_m": [1.0, 1.5],
    }
    groups = {
        ("aws_hospital", 3, "async", "", "acslam"): [record(0.9, managed)],
        ("aws_hospital", 3, "async", "", "mags"): [record(0.8)],
        ("aws_hospital", 3, "async", "", "frontier"): [record(0.7)],
    }
    rows = [line for line in paper_comparison(groups) if line.startswith("| aws")]
    # 90 - (80 + 70) / 2 = +15 pp; 1 - 5 / 20 = 75 % cut; one request at 60 %, one at 40 %.
    assert rows[0].endswith("| +7.5 | +15.0 |")
    assert rows[1].endswith("| 72-85 % | 75-75 % |")
    assert rows[2].endswith("| 67.3 / 4.3 / 28.2 % | 50.0 / 0.0 / 50.0 % |")
    assert rows[3].endswith("| 76.2 / 5.1 / 8.5 % | 50.0 / 0.0 / 50.0 % |")
    assert rows[4].endswith("| 0.74 / 4.89 | 0.50 / 4.00 |")
    assert paper_comparison({("office", 3, "async", "", "acslam"): [record(0.9)]}) == []
    willow = {("willow_garage", *k[1:]): v for k, v in groups.items()}
    fig4 = [line for line in paper_comparison(willow) if "Fig. 4" in line]
    assert fig4[0].endswith("- frontier, 3R async (Fig. 4) [pp] | +6.7 | +20.0 |")
    assert fig4[1].endswith("- mags, 3R async (Fig. 4) [pp] | +13.0 | +10.0 |")


def test_the_paper_coverage_table_reads_the_series_at_600_and_1200_s():
    def record(time_s, series_time, coverage, paper):
        return {
            "job": {"time_s": time_s},
            "metrics": {"coverage": coverage[-1], "coverage_paper": paper[-1]},
            "series": {"time_s": series_time, "coverage": coverage, "coverage_paper": paper},
        }

    full = record(1200.0, [0.0, 590.0, 610.0, 1200.0], [0.1, 0.5, 0.7, 0.9], [0.2, 0.6, 0.8, 1.05])
    # Interpolated between the samples around 600 s; at 1200 s the last sample.
    assert series_at(full, "coverage", 600.0) == pytest.approx(0.6)
    assert series_at(full, "coverage_paper", 600.0) == pytest.approx(0.7)
    assert series_at(full, "coverage_paper", 1200.0) == pytest.approx(1.05)  # not clipped
    # Terminated at 800 s of a 1200 s episode: its map stays, its last value holds.
    ended = record(1200.0, [0.0, 800.0], [0.1, 0.95], [0.2, 1.0])
    assert series_at(ended, "coverage", 1200.0) == pytest.approx(0.95)
    short = record(300.0, [0.0, 300.0], [0.1, 0.4], [0.2, 0.5])
    assert series_at(short, "coverage", 600.0) is None  # it never ran that long
    assert (
        series_at({"job": {"time_s": 1200.0}, "series": {"time_s": [0.0]}}, "coverage_paper", 600.0)
        is None
    )

    groups = {("willow_garage", 3, "async", "", "acslam"): [full, ended]}
    rows = [line for line in paper_coverage_table(groups) if line.startswith("| willow")]
    # Means over the two seeds (ended: 600 s interpolated between 0 and 800 s).
    at_600 = (0.6 + (0.1 + 0.85 * 600 / 800)) / 2, (0.7 + (0.2 + 0.8 * 600 / 800)) / 2
    assert rows[0].startswith(
        f"| willow_garage | 3 | async | acslam | 2 | {100 * at_600[0]:.1f} ± "
    )
    assert f"| {100 * at_600[1]:.1f} ± " in rows[0]
    assert rows[0].endswith("| 92.5 ± 3.5 | 102.5 ± 3.5 |")  # at the end: 90, 95 and 105, 100
    assert (
        paper_coverage_table(
            {
                ("small", 2, "async", "", "frontier"): [
                    {"job": {"time_s": 20.0}, "metrics": {"coverage": 0.5}}
                ]
            }
        )
        == []
    )


def test_the_paper_comparison_gives_the_coverage_gain_by_the_papers_measure_too():
    def record(coverage, paper, ssim_cropped):
        return {
            "metrics": {
                "coverage": coverage,
                "coverage_paper": paper,
                "ssim_paper_compat": 0.5,
                "rmse_paper_compat": 40.0,
                "ssim_paper_compat_cropped": ssim_cropped,
                "rmse_paper_compat_cropped": 50.0,
            }
        }

    groups = {
        ("aws_hospital", 3, "async", "", "acslam"): [record(0.9, 1.02, 0.6)],
        ("aws_hospital", 3, "async", "", "mags"): [record(0.8, 0.9, 0.7)],
        ("aws_hospital", 3, "async", "", "frontier"): [record(0.7, 0.7, 0.3)],
    }
    rows = [line for line in paper_comparison(groups) if line.startswith("| aws")]
    assert rows[0].endswith("| +7.5 | +15.0 |")  # ours: 90 - (80 + 70) / 2
    assert "by the paper script's coverage" in rows[1]
    assert rows[1].endswith("| +7.5 | +22.0 |")  # 102 - (90 + 70) / 2
    cropped = [line for line in rows if "cropped" in line]
    assert cropped[0].startswith("| aws_hospital (HOS) | acslam SSIM / RMSE (paper_compat, cropped")
    assert cropped[0].endswith("| 0.74 / 4.89 | 0.60 / 5.00 |")


def test_the_map_quality_claim_counts_settings_and_significance():
    def records(ssim, rmse, ae):  # three seeds, spread so that 3 vs 3 can reach p = 0.1 only
        return [
            {
                "metrics": {
                    "coverage": 0.9,
                    "ssim": ssim + d,
                    "rmse": rmse + d,
                    "alignment_error_m": ae + d,
                }
            }
            for d in (0.0, 0.01, 0.02)
        ]

    groups = {
        ("m", 2, "async", "", "acslam"): records(0.8, 0.2, 0.3),
        ("m", 2, "async", "", "mags"): records(0.7, 0.3, 0.2),
        ("m", 2, "async", "", "frontier"): records(0.9, 0.1, 0.4),
    }
    text = "\n".join(claims(groups))
    # Against mags: SSIM and RMSE better, AE worse; against frontier only AE better. With 3
    # seeds a side the exact two-sided p is at least 0.1: nothing can be significant.
    never = "0 significant, 0 significantly reversed, 1 cannot be significant with these n"
    assert (
        "acslam maps better than mags** (the paper's Table III text: lower RMSE and AE, "
        f"higher SSIM): higher SSIM in 1 of 1 ({never}); lower RMSE in 1 of 1 "
        f"({never}); lower AE in 0 of 1 ({never})."
    ) in text
    assert (
        f"higher SSIM in 0 of 1 ({never}); lower RMSE in 0 of 1 ({never}); "
        f"lower AE in 1 of 1 ({never})."
    ) in text
    assert "3 vs 3 seeds: smallest possible p = 0.1" in text


def test_management_usage_and_reduction():
    from evaluate.paper_numbers import per_unk_usage, points_reduction, rad_usage

    assert points_reduction([10, 20, 10], [2, 4, 2]) == pytest.approx(0.8)
    assert math.isnan(points_reduction([], []))
    assert per_unk_usage([60, 60, 50, 40, 20]) == pytest.approx({"60": 0.4, "50": 0.2, "<=40": 0.4})
    assert rad_usage([1.0, 1.25, 1.5, 2.0]) == pytest.approx(
        {"1.00": 0.25, "1.25": 0.25, ">=1.50": 0.5}
    )
    assert all(math.isnan(v) for v in rad_usage([]).values())


def test_durations_read_in_seconds_minutes_or_hours():
    assert [duration_text(s) for s in (42, 750, 11520)] == ["42 s", "12.5 min", "3.20 h"]
