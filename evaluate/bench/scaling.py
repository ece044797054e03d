"""Section ``scaling``: robot-ticks/s against the team size and against the plan's area."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .common import (
    SIM_ROBOTS,
    TARGET_MAP_RATIO,
    TARGET_ROBOTS_RATIO,
    Budget,
    median,
)
from .episodes import timed_episode
from .figures import Figure, Report, Target

SCALING_ROBOTS = (1, 2, 4, 8, 16)
SCALING_ROBOTS_MAP = "office"
SCALING_START_SPREAD_M = 4.0  # the env's default (1 m) has no room for 16 robots
# (nominal free area [m²], map): a preset name, or ("office", area) for a procedural plan.
SCALING_MAPS: tuple[tuple[int, str | tuple[str, float]], ...] = (
    (150, "small"),
    (1200, ("office", 1200.0)),
    (2000, "office"),
    (8000, ("office", 8000.0)),
)
PROCEDURAL_SEED = 2


def bench_scaling(budget: Budget, report: Report) -> None:
    from acslam_env.world import FREE, generate_floorplan, make_preset
    from acslam_env.world.map_loader import save_map

    short = report.quick
    report.section(
        f"scaling: robot-ticks/s (ticks only), {budget.scaling_time_s:g} s "
        f"episodes, slam=pose_graph; robots start within {SCALING_START_SPREAD_M:g} m"
    )

    def measure(map_spec: str, robots: int, **settings: Any) -> tuple[float, int]:
        values = [
            timed_episode(map_spec, robots, budget.scaling_time_s, **settings).robot_ticks_per_s
            for _ in range(budget.scaling_runs)
        ]
        return median(values), len(values)

    by_robots: dict[int, float] = {}
    for robots in SCALING_ROBOTS:
        value, n = measure(SCALING_ROBOTS_MAP, robots, start_spread_m=SCALING_START_SPREAD_M)
        by_robots[robots] = value
        report.add(
            Figure(
                f"scaling.robots.{robots}",
                f"{robots:>2} robot(s) on '{SCALING_ROBOTS_MAP}'",
                value,
                "rt/s",
                runs=n,
                shortened=short,
            )
        )
    lo, hi = SCALING_ROBOTS[0], SCALING_ROBOTS[-1]
    report.add(
        Figure(
            "scaling.robots_ratio",
            f"{hi} robots / {lo} robot",
            by_robots[hi] / by_robots[lo],
            "",
            Target(">=", TARGET_ROBOTS_RATIO),
            shortened=short,
        )
    )
    by_area: dict[int, float] = {}
    with tempfile.TemporaryDirectory(prefix="acslam-bench-") as tmp:
        for nominal, source in SCALING_MAPS:
            if isinstance(source, str):
                world, map_spec, name = make_preset(source), source, f"'{source}'"
            else:
                kind, area = source
                world = generate_floorplan(kind, area, PROCEDURAL_SEED)
                map_spec = str(save_map(world, Path(tmp) / f"{kind}_{nominal}.yaml"))
                name = f"{kind} plan, seed {PROCEDURAL_SEED}"
            free_m2 = float(np.count_nonzero(world.cells == FREE)) * world.resolution_m**2
            value, n = measure(map_spec, SIM_ROBOTS)
            by_area[nominal] = value
            report.add(
                Figure(
                    f"scaling.map.{nominal}",
                    f"~{nominal} m² ({name}), {SIM_ROBOTS} robots",
                    value,
                    "rt/s",
                    runs=n,
                    shortened=short,
                    note=f"free area {free_m2:.0f} m², grid {world.shape[1]} x {world.shape[0]}",
                )
            )
    report.add(
        Figure(
            "scaling.map_ratio",
            "~8000 m² / ~1200 m²",
            by_area[8000] / by_area[1200],
            "",
            Target(">=", TARGET_MAP_RATIO),
            shortened=short,
        )
    )
