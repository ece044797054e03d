"""Lidar ray casting against a dense brute-force reference and hand-worked geometry."""

import numpy as np
import pytest

from acslam_env.sensors import Lidar, LidarSpec, cast_rays, reference_first_hit_cells
from acslam_env.world import FREE, OCCUPIED, OccupancyGrid


def _room(rows: int = 60, cols: int = 90) -> np.ndarray:
    """A non-square walled room (so row/col mix-ups show) with a pillar and a diagonal wall."""
    occ = np.zeros((rows, cols), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[20:26, 50:58] = True
    for k in range(25):
        occ[35 + k // 2, 10 + k] = True
    return occ


def test_axis_aligned_ranges_by_hand():
    occ = np.zeros((20, 40), dtype=bool)
    occ[:, 30] = True  # wall at x in [1.5, 1.55) m
    occ[15, :] = True  # wall at y in [0.75, 0.8) m
    angles = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2])
    ranges, hits = cast_rays(occ, 0.05, (0.0, 0.0), np.array([[0.52, 0.21, 0.0]]), angles, 8.0)
    # East: wall face at x = 1.5; north: face at y = 0.75; west/south: the grid's edge.
    np.testing.assert_allclose(ranges[0], [1.5 - 0.52, 0.75 - 0.21, 0.52, 0.21], atol=1e-9)
    assert hits.all()


def test_max_range_without_hit():
    occ = np.zeros((400, 400), dtype=bool)
    ranges, hits = cast_rays(
        occ, 0.05, (0.0, 0.0), np.array([[10.0, 10.0, 0.3]]), np.array([0.0, 1.0]), 2.0
    )
    np.testing.assert_allclose(ranges, 2.0)
    assert not hits.any()


def test_first_hit_cell_matches_dense_reference():
    occ = _room()
    rng = np.random.default_rng(3)
    free = np.argwhere(~occ)
    res, origin = 0.05, (-1.0, 2.0)
    spec = LidarSpec()
    angles = spec.beam_angles_rad()
    same = total = 0
    for _ in range(6):
        r, c = free[rng.integers(len(free))]
        pose = np.array(
            [
                origin[0] + (c + rng.random()) * res,
                origin[1] + (r + rng.random()) * res,
                rng.uniform(-np.pi, np.pi),
            ]
        )
        ranges, hits = cast_rays(occ, res, origin, pose[None], angles, spec.range_m)
        ref = reference_first_hit_cells(occ, res, origin, pose, angles, spec.range_m)
        # The cell a beam of that range ends in: just past the surface along the beam.
        theta = pose[2] + angles
        end = pose[:2] + (ranges[0] + 1e-6)[:, None] * np.stack([np.cos(theta), np.sin(theta)], 1)
        cells = np.floor((end - origin) / res).astype(int)[:, ::-1]
        same += int((cells == ref).all(axis=1).sum())
        total += len(angles)
        assert hits.all()
    assert same / total >= 0.99


def test_noise_has_the_configured_spread_and_is_seeded():
    world = OccupancyGrid(np.where(_room(), OCCUPIED, FREE).astype(np.int8), 0.05)
    lidar = Lidar(world, LidarSpec(beams=360, noise_std_m=0.02))
    pose = np.array([[1.0, 1.0, 0.0]])
    exact, _ = cast_rays(world.occupied_mask(), 0.05, (0, 0), pose, lidar.angles_rad, 8.0)
    noisy_a, _ = lidar.scan(pose, np.random.default_rng(7))
    noisy_b, _ = lidar.scan(pose, np.random.default_rng(7))
    np.testing.assert_array_equal(noisy_a, noisy_b)
    assert np.std(noisy_a - exact) == pytest.approx(0.02, rel=0.15)


def test_batched_over_robots_equals_one_by_one():
    occ = _room()
    poses = np.array([[0.5, 0.5, 0.1], [2.0, 1.2, -2.0], [3.9, 2.5, 3.0]])
    angles = LidarSpec().beam_angles_rad()
    batched, _ = cast_rays(occ, 0.05, (0, 0), poses, angles, 8.0)
    for i, pose in enumerate(poses):
        single, _ = cast_rays(occ, 0.05, (0, 0), pose[None], angles, 8.0)
        np.testing.assert_array_equal(batched[i], single[0])


def test_full_turn_has_no_duplicate_beam():
    angles = LidarSpec(beams=4).beam_angles_rad()
    np.testing.assert_allclose(angles, [-np.pi, -np.pi / 2, 0.0, np.pi / 2])


def test_line_of_sight():
    occ = np.zeros((20, 40), dtype=bool)
    occ[:, 20] = True  # a wall at x in [1.0, 1.05)
    lidar = Lidar(OccupancyGrid(np.where(occ, OCCUPIED, FREE).astype(np.int8), 0.05), LidarSpec())
    assert lidar.line_of_sight(np.array([0.2, 0.5]), np.array([0.9, 0.8]))
    assert not lidar.line_of_sight(np.array([0.2, 0.5]), np.array([1.5, 0.5]))
