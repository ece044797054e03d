"""The speed benchmark (``python -m evaluate bench``): the CI smoke test runs ``--quick`` and
checks that it completes, prints every figure and writes valid JSON with every key. Nothing here
asserts a speed: the figures depend on the machine."""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import policies
from evaluate import bench

REPO = Path(__file__).resolve().parents[1]

EXPECTED = [
    "lidar.rays_per_s",
    "lidar.reference_rays_per_s",
    "lidar.speedup_vs_reference",
    "lidar.reference_agreement",
    "mapping.scans_per_s",
    "sim.ticks_per_s",
    "sim.robot_ticks_per_s",
    "sim.episode_ticks_per_s",
    "sim.episode_robot_ticks_per_s",
    "sim.episode_wall_s",
    *(
        f"sim.share.{part}"
        for part in (
            "lidar",
            "mapping",
            "slam_optimisation",
            "map_rebuild",
            "merge",
            "frontiers",
            "planning",
            "coordinator",
            "rest",
        )
    ),
    *(
        f"decisions.{name}.{what}"
        for name in policies.scripted()
        for what in ("per_s", "latency_median_ms", "latency_p95_ms")
    ),
    *(
        f"decisions.planner.{key}.{what}"
        for key in ("full", "coarse")
        for what in ("latency_median_ms", "wall_s", "coverage")
    ),
    *(
        f"maps.{what}"
        for what in (
            "merge_ms",
            "merge_scratch_ms",
            "frontiers_ms",
            "frontiers_scratch_ms",
            "total_ms",
            "total_scratch_ms",
            "speedup",
        )
    ),
    "willow.wall_s",
    "willow.peak_memory_mib",
    *(f"scaling.robots.{n}" for n in (1, 2, 4, 8, 16)),
    "scaling.robots_ratio",
    *(f"scaling.map.{a}" for a in (150, 1200, 2000, 8000)),
    "scaling.map_ratio",
    "rl.central_decisions_per_s",
    "rl.central_vec_decisions_per_s",
    "protocol.paper_wall_s",
]
# The speed targets the benchmark's figures must meet: (figure, op, value).
TARGETS = [
    ("sim.robot_ticks_per_s", ">=", 5000.0),
    ("sim.episode_robot_ticks_per_s", ">=", 3000.0),
    ("willow.wall_s", "<=", 5.0),
    ("willow.peak_memory_mib", "<=", 400.0),
    ("scaling.robots_ratio", ">=", 0.7),
    ("scaling.map_ratio", ">=", 0.7),
    ("decisions.acslam.latency_median_ms", "<=", 10.0),
    ("rl.central_decisions_per_s", ">=", 100.0),
    ("rl.central_vec_decisions_per_s", ">=", 180.0),
    ("protocol.paper_wall_s", "<=", 1800.0),
]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = bench.main(["--quick", "--json", str(out)])
    return status, printed.getvalue(), json.loads(out.read_text(encoding="utf-8"))


@pytest.mark.slow
def test_quick_completes_and_writes_every_key(quick_run):
    status, _, data = quick_run
    assert status == 0
    assert data["quick"] is True
    for key in ("cpu", "cores", "python", "numpy", "numba"):
        assert data["machine"][key], key
    figures = data["figures"]
    assert [k for k in EXPECTED if k not in figures] == []
    for key, figure in figures.items():
        assert set(figure) >= {"label", "value", "unit", "target", "met", "runs", "shortened"}
        value = figure["value"]
        if (key.startswith("willow.") or key == "rl.central_vec_decisions_per_s") and (
            value is None
        ):
            assert figure["note"], "a Willow or multi-process figure without a value says why"
            continue
        assert isinstance(value, float) and math.isfinite(value) and value >= 0, key
        if figure["target"] is None:
            assert figure["met"] is None, key
    for key, op, value in TARGETS:
        assert figures[key]["target"] == {"op": op, "value": value}, key
    # --quick shortens the Willow episode, so its targets are not judged.
    assert figures["willow.wall_s"]["shortened"] and figures["willow.wall_s"]["met"] is None
    assert isinstance(figures["sim.robot_ticks_per_s"]["met"], bool)


@pytest.mark.slow
def test_quick_prints_every_figure(quick_run):
    _, text, data = quick_run
    for key, figure in data["figures"].items():
        assert figure["label"] in text, key
    shares = [
        f["value"]
        for k, f in data["figures"].items()
        if k.startswith("sim.share.") and k != "sim.share.profiled_wall_s"
    ]
    assert sum(shares) == pytest.approx(100.0, abs=0.5)  # the rest closes the sum
    assert data["missing"] == [], "every part of the time shares has a method to time"


def test_profiler_exclusive_times_and_inheritance():
    profiler = bench.Profiler()
    inner = profiler.wrap(lambda: None, "mapping", inherit=("map_rebuild",))

    def rebuild():
        inner()
        inner()

    outer = profiler.wrap(rebuild, "map_rebuild")
    outer()
    inner()
    assert profiler.calls == {"map_rebuild": 1, "mapping": 1}  # the two inside were inherited
    assert all(t >= 0 for t in profiler.totals.values())


def test_profiler_patches_are_undone():
    from acslam_env.sensors import Lidar

    before = Lidar.__dict__["scan"]
    missing: list[str] = []
    with bench.Profiler().installed(missing):
        assert Lidar.__dict__["scan"] is not before
    assert Lidar.__dict__["scan"] is before


def test_figure_verdicts():
    target = bench.Target(">=", 2.0)
    assert bench.Figure("k", "l", 3.0, "u", target).met is True
    assert bench.Figure("k", "l", 1.0, "u", target).met is False
    assert bench.Figure("k", "l", 1.0, "u", target, judged=False).met is None
    assert bench.Figure("k", "l", None, "u", target).met is None
    assert bench.Figure("k", "l", float("nan"), "u").to_json()["value"] is None


def test_cli_dispatches_to_the_benchmark():
    done = subprocess.run(
        [sys.executable, "-m", "evaluate", "bench", "--help"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "--quick" in done.stdout and "--json" in done.stdout


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="VmHWM and the quirk are Linux's")
def test_a_child_s_peak_memory_is_its_own_not_its_parent_s():
    # The Willow figure's child is started by the benchmark's process, which holds hundreds of
    # MiB by then; Linux carries ru_maxrss over the exec, the child's VmHWM starts afresh.
    ballast = np.ones(300 * 2**20 // 8)  # 300 MiB resident here
    code = (
        "import resource; from evaluate.bench.common import peak_rss_mib; "
        "print(peak_rss_mib(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    ).stdout.split()
    own, inherited = float(out[0]), float(out[1])
    assert ballast.sum() > 0
    assert inherited >= 300  # the quirk the figure must not read
    assert 5 < own < 250  # Python, NumPy, OpenCV and the package, not the parent's 300 MiB


def test_env_settings_reach_every_bench_env_and_a_bad_one_is_refused(capsys):
    from evaluate.bench import common, runner
    from evaluate.cli import main as evaluate_main

    common.set_env_overrides({"planner_resolution_m": 0.2})
    try:
        env = common.make_env("small", 2, 10.0)
        assert env.unwrapped.config.planner_resolution_m == 0.2
        # A section's own setting wins over the run's.
        env = common.make_env("small", 2, 10.0, planner_resolution_m=None)
        assert env.unwrapped.config.planner_resolution_m is None
    finally:
        common.set_env_overrides({})
    assert common.env_overrides() == {}
    assert runner._parser().parse_args(["--env", "pose_graph_solver=ldlt"]).env == [
        "pose_graph_solver=ldlt"
    ]
    assert evaluate_main(["bench", "--only", "lidar", "--env", "no_such_setting=1"]) == 2
    assert "no_such_setting" in capsys.readouterr().err
