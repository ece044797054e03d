"""Occupancy integration, classification and merging with known frames."""

import numpy as np
import pytest

from acslam_env.geometry import compose, inverse, relative, transform_points
from acslam_env.sensors import cast_rays
from acslam_env.slam import LogOddsMap, classify, merge_logodds
from acslam_env.slam.occupancy import HIT, OCC_ABOVE, PASS
from acslam_env.world import FREE, OCCUPIED, UNKNOWN


def test_one_beam_marks_cells_free_and_the_hit_occupied():
    lmap = LogOddsMap((10, 20), 0.1, (0.0, 0.0))
    # From the centre of cell (5, 2) east; the wall face is at x = 1.5 (cell column 15).
    lmap.integrate(np.array([0.25, 0.55, 0.0]), np.array([0.0]), np.array([1.25]), np.array([True]))
    row = lmap.evidence[5]
    assert (row[2:15] == PASS).all() and row[15] == HIT
    assert (row[16:] == 0).all() and (row[:2] == 0).all()
    assert (np.delete(lmap.evidence, 5, axis=0) == 0).all()
    np.testing.assert_allclose(lmap.logodds[5, 2], -0.4, rtol=1e-6)  # log(0.4 / 0.6) ≈ -0.405
    cells = classify(lmap.evidence)
    assert cells[5, 10] == FREE and cells[5, 15] == OCCUPIED and cells[0, 0] == UNKNOWN
    assert tuple(lmap.seen_box) == (5, 2, 6, 16)


def test_seen_box_bounds_every_touched_cell_from_outside_the_map_too():
    """The seen box grows once per beam, from the beam's first and last cells on the map: it
    is still the box of every touched cell when beams start off the map and cross it."""
    rng = np.random.default_rng(5)
    for pose in ([-0.7, 0.4, 0.3], [0.9, 0.6, -2.0], [2.6, -0.5, 2.2]):
        lmap = LogOddsMap((13, 21), 0.1, (0.0, 0.0))
        angles = rng.uniform(-np.pi, np.pi, 40)
        lmap.integrate(np.array(pose), angles, rng.uniform(0.2, 3.0, 40), rng.random(40) < 0.5)
        rows, cols = np.nonzero(lmap.evidence)
        expected = (rows.min(), cols.min(), rows.max() + 1, cols.max() + 1) if len(rows) else None
        box = tuple(int(v) for v in lmap.seen_box)
        assert box == expected


def test_a_miss_marks_free_to_max_range_only():
    lmap = LogOddsMap((10, 40), 0.1, (0.0, 0.0))
    lmap.integrate(np.array([0.05, 0.55, 0.0]), np.array([0.0]), np.array([2.0]), np.array([False]))
    assert (lmap.evidence[5, :20] < 0).all() and (lmap.evidence[5, 21:] == 0).all()
    assert (lmap.evidence <= 0).all()


def test_scan_of_a_room_reproduces_its_walls():
    occ = np.zeros((40, 60), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    angles = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    pose = np.array([1.5, 1.0, 0.3])
    ranges, hits = cast_rays(occ, 0.05, (0.0, 0.0), pose[None], angles, 8.0)
    lmap = LogOddsMap(occ.shape, 0.05, (0.0, 0.0))
    lmap.integrate(pose, angles, ranges[0], hits[0])
    cells = classify(lmap.evidence)
    seen = cells != UNKNOWN
    # Every seen cell agrees with the truth, and most of the room interior is seen.
    assert ((cells == OCCUPIED) == occ)[seen].mean() > 0.99
    assert (cells[1:-1, 1:-1] == FREE).mean() > 0.95


def test_se2_round_trip():
    a = np.array([1.0, -2.0, 0.7])
    b = np.array([0.3, 0.4, -2.9])
    np.testing.assert_allclose(compose(a, relative(a, b)), b, atol=1e-12)
    np.testing.assert_allclose(compose(a, inverse(a)), 0.0, atol=1e-12)
    # A point 1 m ahead of a robot at (1, -2) facing 90 degrees is at (1, -1).
    np.testing.assert_allclose(
        transform_points(np.array([1.0, -2.0, np.pi / 2]), np.array([[1.0, 0.0]])),
        [[1.0, -1.0]],
        atol=1e-12,
    )


def test_merge_with_known_start_pose_lands_in_the_world_frame():
    # A robot whose frame is rotated 90 degrees and shifted: a cell it marks occupied 1 m
    # ahead of its start must land 1 m along the world's +y from the start.
    start = np.array([2.0, 1.0, np.pi / 2])
    lmap = LogOddsMap((80, 80), 0.05, (-2.0, -2.0))
    lmap.integrate(np.zeros(3), np.array([0.0]), np.array([1.0]), np.array([True]))
    merged = merge_logodds([lmap], [start], (80, 100), 0.05, (0.0, 0.0))
    occupied = np.argwhere(classify(merged) == OCCUPIED)
    assert len(occupied) == 1
    row, col = occupied[0]
    # The hit cell's centre is (1.025, 0.025) in the robot's frame, so (1.975, 2.025) in the
    # world: column 39, row 40. The free cells run from the start (row 20) up to it.
    assert (row, col) == (40, 39)
    free = np.argwhere(classify(merged) == FREE)
    assert set(free[:, 1]) == {39} and free[:, 0].min() == 20 and free[:, 0].max() == 39


def test_merge_adds_the_evidence_of_two_robots():
    a = LogOddsMap((10, 10), 0.1, (0.0, 0.0))
    b = LogOddsMap((10, 10), 0.1, (0.0, 0.0))
    a.evidence[3, 3] = b.evidence[3, 3] = OCC_ABOVE // 2 + 1  # each below the threshold
    merged = merge_logodds([a, b], [np.zeros(3), np.zeros(3)], (10, 10), 0.1, (0.0, 0.0))
    assert merged[3, 3] == 2 * (OCC_ABOVE // 2 + 1)
    assert classify(a.evidence)[3, 3] == UNKNOWN and classify(merged)[3, 3] == OCCUPIED


def _two_scans_of_a_room():
    """A 2 x 3 m room, 360 beams, two poses: (occupied, angles, poses, ranges, hits)."""
    occ = np.zeros((40, 60), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    poses = np.array([[1.5, 1.0, 0.3], [1.0, 1.2, -0.4]])
    ranges, hits = cast_rays(occ, 0.05, (0.0, 0.0), poses, angles, 8.0)
    return occ, angles, poses, ranges, hits


def test_a_scan_taken_out_leaves_the_map_as_before():
    occ, angles, poses, ranges, hits = _two_scans_of_a_room()
    lmap = LogOddsMap(occ.shape, 0.05, (0.0, 0.0))
    lmap.integrate(poses[0], angles, ranges[0], hits[0])
    before = lmap.evidence.copy()
    lmap.integrate(poses[1], angles, ranges[1], hits[1])
    lmap.integrate(poses[1], angles, ranges[1], hits[1], sign=-1)
    assert np.array_equal(lmap.evidence, before)


@pytest.mark.parametrize("moving", [(1,), (0, 1), (0, 1, 2)])
def test_complete_move_rebuilds_to_the_same_map(moving):
    """With ``complete``, a map whose scans mostly move is rebuilt from them: the same
    evidence, seen box, version and placed poses as moving them one by one."""
    occ, angles, poses, ranges, hits = _two_scans_of_a_room()
    poses = np.vstack([poses, poses[:1] + np.array([0.3, 0.2, 0.4])])
    ranges = np.vstack([ranges, ranges[:1]])
    hits = np.vstack([hits, hits[:1]])
    scans = list(zip(ranges.astype(np.float32), hits, strict=True))
    new = poses.copy()
    new[list(moving)] += [0.25, -0.3, 0.1]  # far enough to grow the seen box
    maps = []
    for complete in (False, True):
        lmap = LogOddsMap(occ.shape, 0.05, (0.0, 0.0))
        for pose, scan in zip(poses, scans, strict=True):
            lmap.integrate(pose, angles, *scan)
        placed = lmap.move_scans(angles, scans, poses, new, 0.01, 8.0, complete=complete)
        maps.append((lmap, placed))
    (one_by_one, placed_a), (rebuilt, placed_b) = maps
    np.testing.assert_array_equal(placed_a, placed_b)
    assert np.array_equal(one_by_one.evidence, rebuilt.evidence)
    np.testing.assert_array_equal(one_by_one.seen_box, rebuilt.seen_box)
    assert one_by_one.version == rebuilt.version


def test_move_scans_moves_only_the_scans_beyond_the_tolerance():
    occ, angles, poses, ranges, hits = _two_scans_of_a_room()
    scans = list(zip(ranges.astype(np.float32), hits, strict=True))
    lmap = LogOddsMap(occ.shape, 0.05, (0.0, 0.0))
    for pose, scan in zip(poses, scans, strict=True):
        lmap.integrate(pose, angles, *scan)
    # Scan 0 moves by 0.001 m + 8 m x 0.0005 rad = 0.005 m (< 0.01 m, stays); scan 1 by 0.2 m.
    new = poses + np.array([[0.001, 0.0, 0.0005], [0.2, 0.0, 0.0]])
    placed = lmap.move_scans(angles, scans, poses, new, tolerance_m=0.01, range_m=8.0)
    np.testing.assert_array_equal(placed, [poses[0], new[1]])
    expected = LogOddsMap(occ.shape, 0.05, (0.0, 0.0))
    for pose, scan in zip(placed, scans, strict=True):
        expected.integrate(pose, angles, *scan)
    assert np.array_equal(lmap.evidence, expected.evidence)
