"""What is derived from the robots' maps is updated on the cells that changed, and equals the
from-scratch result bit for bit: each map's classification (``LogOddsMap.cells``, which the
frontier detector's crop reads) and the merged map (``MapMerger``'s warps)."""

from __future__ import annotations

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env.slam import LogOddsMap, classify, merge_logodds


def _check_every_decision(env) -> int:
    """Run ``env``'s episode with the ``frontier`` coordinator, comparing at every decision
    point (before it is taken) the incremental results with the from-scratch ones; returns the
    number of decisions."""
    sim = env.unwrapped.sim
    world = sim.world
    decide = sim.decide
    decisions = 0

    def checked_decide(*args, **kwargs):
        nonlocal decisions
        decisions += 1
        maps = [robot.map for robot in sim.robots]
        for lmap in maps:
            np.testing.assert_array_equal(lmap.cells, classify(lmap.evidence))
            r0, c0, r1, c1 = box = lmap.crop_box(2)
            np.testing.assert_array_equal(
                lmap.crop_grid(box).cells, classify(lmap.evidence[r0:r1, c0:c1])
            )
        incremental = sim.merged_logodds()
        frames = sim.merger.merge_from_local
        placed = [i for i, pose in enumerate(frames) if pose is not None]
        scratch = merge_logodds(
            [maps[i] for i in placed],
            [frames[i] for i in placed],
            world.shape,
            world.resolution_m,
            world.origin_xy_m,
        )
        assert incremental.dtype == scratch.dtype
        np.testing.assert_array_equal(incremental, scratch)
        return decide(*args, **kwargs)

    sim.decide = checked_decide
    policies.run_episode(env, policies.make("frontier"), 0)
    return decisions


@pytest.mark.parametrize("map_merge", ["known", "estimated"])
def test_incremental_maps_equal_from_scratch_at_every_decision(map_merge, monkeypatch):
    # Count the map corrections that moved scans, so that the test covers them.
    moved = []
    move_scans = LogOddsMap.move_scans

    def counted(self, *args, **kwargs):
        version = self.version
        placed = move_scans(self, *args, **kwargs)
        moved.append(self.version - version)
        return placed

    monkeypatch.setattr(LogOddsMap, "move_scans", counted)
    env = acslam_env.parallel_env(
        map="small", num_robots=3, max_time_s=90.0, map_merge=map_merge, merge_period_s=20.0
    )
    assert _check_every_decision(env) > 5
    assert any(moved), "no map correction moved a scan: the test misses that path"


def test_a_change_the_map_did_not_report_makes_the_whole_map_changed():
    lmap = LogOddsMap((20, 30), 0.1, (0.0, 0.0))
    watcher = lmap.watch()
    assert watcher.take(lmap.version) == (0, 0, 20, 30)  # a new reader: everything
    assert watcher.take(lmap.version) is None
    lmap.integrate(np.array([1.0, 1.0, 0.0]), np.array([0.0]), np.array([0.5]), np.array([True]))
    r0, c0, r1, c1 = watcher.take(lmap.version)
    assert (r0, c0, r1, c1) == (10, 10, 11, 16)  # the beam's row, from its cell to the hit's
    lmap.evidence[0, 0] = -100  # written outside integrate: the version says so
    lmap.version += 1
    assert watcher.take(lmap.version) == (0, 0, 20, 30)
    np.testing.assert_array_equal(lmap.cells, classify(lmap.evidence))


def test_a_change_off_the_world_grid_changes_no_merged_pixel():
    """A robot's map is larger than the building (room for drift): a scan that changes only
    cells whose world pixels lie off the world grid changes nothing in the merge (it once made
    an empty box of negative size: office, 3 robots, mags, seed 2, 600 s)."""
    from acslam_env.slam.merge import _MapWarp
    from acslam_env.world import OccupancyGrid

    world = OccupancyGrid(np.zeros((20, 30), dtype=np.int8), 0.1, (0.0, 0.0))
    local = LogOddsMap((60, 80), 0.1, (-2.0, -2.0))  # 2 m of room around the world's 3 x 2 m
    warp = _MapWarp(local, world)
    identity = np.zeros(3)
    assert warp.update(local, identity) == (0, 0, 20, 30)  # the first update: the whole grid
    # A change 2 m beyond the world's top-right corner (local cells from (40, 50) on).
    local.evidence[45:50, 65:70] = 7
    local.version += 1
    local._changed((45, 65, 50, 70), local.version - 1)
    before = warp.warped.copy()
    assert warp.update(local, identity) is None
    np.testing.assert_array_equal(warp.warped, before)
    # A change inside it is still read.
    local.evidence[25:27, 25:27] = 9
    local.version += 1
    local._changed((25, 25, 27, 27), local.version - 1)
    box = warp.update(local, identity)
    assert box is not None and warp.warped[5:7, 5:7].min() == 9
