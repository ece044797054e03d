"""Section ``lidar``: rays per second of ``Lidar.scan`` against the dense reference caster, and
the share of beams whose first wall cell both agree on."""

from __future__ import annotations

import numpy as np

from acslam_env.sensors.lidar import reference_first_hit_cells

from .common import (
    LIDAR_BEAMS,
    LIDAR_RANGE_M,
    SEED,
    SIM_MAP,
    SIM_ROBOTS,
    Budget,
    free_poses,
    median,
    timed,
)
from .figures import Figure, Report


def lidar_setup():
    """(world, lidar, rng): the ``SIM_MAP`` preset and the benchmark's lidar on it."""
    from acslam_env.sensors import Lidar, LidarSpec
    from acslam_env.world import make_preset

    world = make_preset(SIM_MAP)
    lidar = Lidar(world, LidarSpec(beams=LIDAR_BEAMS, range_m=LIDAR_RANGE_M))
    return world, lidar, np.random.default_rng(SEED)


def bench_lidar(budget: Budget, report: Report) -> None:
    report.section(
        f"lidar: {SIM_ROBOTS} robots x {LIDAR_BEAMS} beams, {LIDAR_RANGE_M:g} m, "
        f"0.05 m grid ('{SIM_MAP}')"
    )
    world, lidar, rng = lidar_setup()
    poses = free_poses(world, SIM_ROBOTS * budget.lidar_batches, rng).reshape(-1, SIM_ROBOTS, 3)
    lidar.scan(poses[0], rng)  # compile

    def scans() -> None:
        for batch in poses:
            lidar.scan(batch, rng)

    occupied = np.ascontiguousarray(world.occupied_mask())
    angles = lidar.angles_rad
    ref_poses = poses[: budget.reference_batches].reshape(-1, 3)

    def reference() -> None:
        for pose in ref_poses:
            reference_first_hit_cells(
                occupied, world.resolution_m, world.origin_xy_m, pose, angles, LIDAR_RANGE_M
            )

    fast_s, ref_s = [], []
    for _ in range(budget.micro_runs):  # interleaved: both see the same machine state
        fast_s.append(timed(scans))
        ref_s.append(timed(reference))
    rays = poses.shape[0] * poses.shape[1] * LIDAR_BEAMS
    fast = rays / median(fast_s)
    ref = len(ref_poses) * LIDAR_BEAMS / median(ref_s)
    report.add(
        Figure(
            "lidar.rays_per_s",
            "rays/s (Lidar.scan, batched)",
            fast,
            "rays/s",
            runs=budget.micro_runs,
            shortened=report.quick,
        )
    )
    report.add(
        Figure(
            "lidar.reference_rays_per_s",
            "rays/s of the dense brute-force reference",
            ref,
            "rays/s",
            runs=budget.micro_runs,
            shortened=report.quick,
        )
    )
    report.add(
        Figure(
            "lidar.speedup_vs_reference",
            "ratio: Lidar.scan / dense reference",
            fast / ref,
            "x",
            runs=budget.micro_runs,
            shortened=report.quick,
        )
    )
    agree = lidar_agreement(world, occupied, angles, ref_poses)
    report.add(
        Figure(
            "lidar.reference_agreement",
            "beams whose first wall cell agrees with it",
            agree,
            "%",
            note="noise-free cast_rays against the reference",
        )
    )


def lidar_agreement(world, occupied, angles, poses) -> float:
    from acslam_env.sensors.lidar import cast_rays

    same = total = 0
    for pose in poses:
        ranges, hits = cast_rays(
            occupied, world.resolution_m, world.origin_xy_m, pose[None], angles, LIDAR_RANGE_M
        )
        mine = first_hit_cells(
            ranges[0], hits[0], world.resolution_m, world.origin_xy_m, pose, angles
        )
        ref = reference_first_hit_cells(
            occupied, world.resolution_m, world.origin_xy_m, pose, angles, LIDAR_RANGE_M
        )
        same += int(np.all(mine == ref, axis=1).sum())
        total += len(angles)
    return 100.0 * same / total


def first_hit_cells(ranges, hits, resolution_m, origin_xy_m, pose, angles_rad) -> np.ndarray:
    """(B, 2) the cell each beam of a noise-free scan stopped in, (-1, -1) for no hit."""
    t = ranges / resolution_m + 1e-6  # just past the cell boundary the beam stopped at
    px = (pose[0] - origin_xy_m[0]) / resolution_m
    py = (pose[1] - origin_xy_m[1]) / resolution_m
    theta = pose[2] + angles_rad
    out = np.stack([np.floor(py + t * np.sin(theta)), np.floor(px + t * np.cos(theta))], 1).astype(
        np.int64
    )
    out[~hits] = -1
    return out
