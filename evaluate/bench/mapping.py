"""Section ``mapping``: scans per second of ``LogOddsMap.integrate``."""

from __future__ import annotations

import time

import numpy as np

from .common import LIDAR_BEAMS, LIDAR_RANGE_M, SIM_MAP, Budget, free_poses, median
from .figures import Figure, Report
from .lidar import lidar_setup


def bench_mapping(budget: Budget, report: Report) -> None:
    from acslam_env.slam.occupancy import LogOddsMap

    report.section(
        f"scan integration: LogOddsMap.integrate, {LIDAR_BEAMS} beams, "
        f"{LIDAR_RANGE_M:g} m, a '{SIM_MAP}'-sized map"
    )
    world, lidar, rng = lidar_setup()
    poses = free_poses(world, budget.mapping_scans, rng)
    ranges, hits = lidar.scan(poses, rng)
    ranges = ranges.astype(np.float32)  # as the SLAM stores its keyframe scans
    angles = lidar.angles_rad

    def new_map() -> LogOddsMap:
        return LogOddsMap(world.shape, world.resolution_m, world.origin_xy_m)

    new_map().integrate(poses[0], angles, ranges[0], hits[0])  # compile
    times = []
    for _ in range(budget.micro_runs):
        lmap = new_map()
        start = time.perf_counter()
        for k in range(len(poses)):
            lmap.integrate(poses[k], angles, ranges[k], hits[k])
        times.append(time.perf_counter() - start)
    report.add(
        Figure(
            "mapping.scans_per_s",
            "scans/s integrated into the occupancy grid",
            len(poses) / median(times),
            "scans/s",
            runs=budget.micro_runs,
            shortened=report.quick,
        )
    )
