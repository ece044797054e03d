"""Section ``willow``: wall time and peak memory of a 1200 s, 3-robot ``acslam`` episode on the
Willow Garage map, in a child process (so that its peak memory is its own)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .common import (
    REPO_ROOT,
    SEED,
    TARGET_WILLOW_PEAK_MIB,
    TARGET_WILLOW_WALL_S,
    WILLOW_YAML,
    Budget,
    env_overrides,
    make_env,
    median,
    peak_rss_mib,
    set_env_overrides,
)
from .episodes import timed_episode
from .figures import Figure, Report, Target

# This package's name as imported (evaluate from a checkout, acslam_evaluate once installed).
CHILD_CODE = (
    f"import sys; from {__package__}.willow import child_main; sys.exit(child_main(sys.argv[1:]))"
)


def child_main(argv: Sequence[str]) -> int:
    """The Willow episode, in a fresh process: ``argv[0]`` is a JSON object of map, robots,
    time_s, coordinator, seed, warmup_time_s. Prints one JSON line: wall_s, sim_time_s, steps,
    coverage, peak_rss_mib (this process's peak resident size, ``common.peak_rss_mib``),
    warmup_rss_mib."""
    import policies

    spec = json.loads(argv[0])
    set_env_overrides(spec["env"])
    if spec["warmup_time_s"] > 0:
        timed_episode(
            "small",
            spec["robots"],
            spec["warmup_time_s"],
            coordinator=spec["coordinator"],
            done_coverage=0.99,
        )
    warm_rss = peak_rss_mib()
    start = time.perf_counter()
    env = make_env(spec["map"], spec["robots"], spec["time_s"])
    agent = policies.make(spec["coordinator"])
    outcome = policies.run_episode(env, agent, spec["seed"])
    wall = time.perf_counter() - start
    steps = outcome.decisions
    info = next(iter(outcome.infos.values()), {})
    peak = peak_rss_mib()
    print(
        json.dumps(
            {
                "wall_s": wall,
                "sim_time_s": float(env.unwrapped.sim.time_s),
                "steps": steps,
                "coverage": info.get("coverage"),
                "peak_rss_mib": peak,
                "warmup_rss_mib": warm_rss,
            }
        )
    )
    return 0


def run_child(spec: dict[str, Any], timeout_s: float) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH")) if p)
    try:
        done = subprocess.run(
            [sys.executable, "-c", CHILD_CODE, json.dumps(spec)],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            cwd=REPO_ROOT,
            env=env,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout_s:g} s"}
    if done.returncode != 0:
        tail = (done.stderr or "").strip().splitlines()[-1:] or ["no output"]
        return {"error": f"child failed ({done.returncode}): {tail[0]}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_willow(budget: Budget, report: Report, yaml_path: Path = WILLOW_YAML) -> None:
    short = budget.willow_time_s < 1200.0
    report.section(
        f"Willow Garage: 3 robots, acslam, {budget.willow_time_s:g} s episode"
        f"{' (shortened: --quick; targets not judged)' if short else ''}, "
        "in a child process"
    )
    spec = {
        "map": str(yaml_path),
        "robots": 3,
        "time_s": budget.willow_time_s,
        "coordinator": "acslam",
        "seed": SEED,
        "warmup_time_s": budget.warmup_time_s,
        "env": env_overrides(),
    }
    results: list[dict[str, Any]] = []
    note = ""
    if not yaml_path.exists():
        note = f"{yaml_path} not found: left out"
    else:
        spent = 0.0
        while len(results) < max(budget.willow_runs, 1):
            result = run_child(spec, budget.willow_timeout_s)
            if "error" in result:
                note = result["error"]
                break
            results.append(result)
            spent += result["wall_s"]
            if spent > budget.willow_budget_s:
                break
    if results:
        first = results[0]
        note = (
            f"{len(results)} run(s); reached {first['sim_time_s']:g} s simulated, "
            f"{first['steps']} decisions, coverage {first['coverage'] or 0:.2f}; "
            f"{first['warmup_rss_mib']:.0f} MiB after the warm-up"
        )
    wall = median([r["wall_s"] for r in results]) if results else None
    peak = median([r["peak_rss_mib"] for r in results]) if results else None
    report.add(
        Figure(
            "willow.wall_s",
            "wall time of the episode",
            wall,
            "s",
            Target("<=", TARGET_WILLOW_WALL_S),
            runs=len(results),
            shortened=short,
            judged=not short,
            note=note,
        )
    )
    report.add(
        Figure(
            "willow.peak_memory_mib",
            "peak memory (child VmHWM)",
            peak,
            "MiB",
            Target("<=", TARGET_WILLOW_PEAK_MIB),
            runs=len(results),
            shortened=short,
            judged=not short,
            note="" if results else note,
        )
    )
