"""Placed's filter store (``frontier_memory_s``): what a robot's list holds over time.

The detectors are replaced by stubs that report chosen points at chosen times, so every
expected list is worked out by hand in the comments. Maps: 0.1 m cells, origin (0, 0); a cell
(row, col) has its centre at ((col + 0.5) * 0.1, (row + 0.5) * 0.1).
"""

from __future__ import annotations

import numpy as np
import pytest

from acslam_env.config import EnvConfig
from acslam_env.frontiers import candidates as candidates_module
from acslam_env.frontiers.candidates import FrontierList, FrontierStore
from acslam_env.world.grid import FREE, UNKNOWN, OccupancyGrid

RES = 0.1  # [m]
P_CELL, Q_CELL, P2_CELL = (20, 20), (20, 60), (20, 25)
P, Q, P2 = (2.05, 2.05), (6.05, 2.05), (2.55, 2.05)  # their centres [m]


class _Map:
    """What ``FrontierList.update`` reads of a robot's map: its version and the detectors' crop."""

    def __init__(self, cells: np.ndarray, version: int) -> None:
        self.grid = OccupancyGrid(cells, RES)
        self.version = version

    def crop_box(self, margin_cells: int) -> tuple[int, int, int, int]:
        return (0, 0, *self.grid.shape)

    def crop_grid(self, box: tuple[int, int, int, int]) -> OccupancyGrid:
        return self.grid


class _Reports:
    """A stand-in for the OpenCV detector: the cells (and radii) it reports on the next map."""

    def __init__(self) -> None:
        self.cells: list[tuple[int, int]] = []
        self.radius: list[float] = []

    def __call__(self, cells, min_radius_px, canny_thresholds):
        rc = np.array(self.cells, dtype=np.int64).reshape(-1, 2)
        return rc, np.array(self.radius, dtype=np.float64)


@pytest.fixture
def reports(monkeypatch: pytest.MonkeyPatch) -> _Reports:
    stub = _Reports()
    monkeypatch.setattr(candidates_module, "detect_frontiers", stub)
    return stub


def _config(memory_s: float) -> EnvConfig:
    # Placed's filter (the ahmed2024 values), the OpenCV detector only.
    return EnvConfig.from_kwargs(
        frontier_detectors=("opencv",),
        frontier_cluster_bandwidth_m=1.5,
        frontier_min_unknown_m2=0.45,
        frontier_unknown_radius_m=1.0,
        frontier_costmap_threshold=70,
        frontier_memory_s=memory_s,
    )


def _unknown(rows: int = 41, cols: int = 81) -> np.ndarray:
    # All unknown: about pi m² of unknown within 1 m of any point, costmap 0: every check passes.
    return np.full((rows, cols), UNKNOWN, dtype=np.int8)


def _report(reports: _Reports, *cells: tuple[int, int], radius: float = 6.0) -> None:
    reports.cells = list(cells)
    reports.radius = [radius] * len(cells)


def test_the_store_refreshes_exact_repeats_and_deletes_what_is_older_than_its_memory():
    store = FrontierStore(5.0)
    store.publish(np.array([[1.0, 1.0]]), np.array([6.0]), np.array([0.0]))
    store.publish(np.array([[3.0, 1.0]]), np.array([0.0]), np.array([3.0]))
    # (1, 1) again at t = 4 s: one point, stamped 4 s, still first; 1 mm away is another point.
    store.publish(np.array([[1.0, 1.0], [1.001, 1.0]]), np.array([7.0, 0.0]), np.array([4.0, 4.0]))
    np.testing.assert_array_equal(store.xy_m, [[1.0, 1.0], [3.0, 1.0], [1.001, 1.0]])
    np.testing.assert_array_equal(store.stamp_s, [4.0, 3.0, 4.0])
    np.testing.assert_array_equal(store.radius_px, [7.0, 0.0, 0.0])  # the larger radius
    # At 8.5 s: (3, 1) is 5.5 s old (> 5 s, deleted), the others 4.5 s.
    store.expire(8.5)
    np.testing.assert_array_equal(store.xy_m, [[1.0, 1.0], [1.001, 1.0]])
    # At 9 s they are exactly 5 s old: kept (Placed deletes those more than 5 s old) ...
    store.expire(9.0)
    assert len(store.xy_m) == 2
    # ... and gone just after.
    store.expire(9.01)
    assert store.xy_m.shape == (0, 2) and store.stamp_s.shape == (0,)


def test_a_point_stays_after_the_detector_stops_reporting_it_until_it_is_5_s_old(reports):
    memory = FrontierList(_config(5.0), np.random.default_rng(0))
    fresh = FrontierList(_config(0.0), np.random.default_rng(0))
    # t = 0: P reported. Both lists: [P].
    _report(reports, P_CELL)
    for fl in (memory, fresh):
        xy, _ = fl.update(_Map(_unknown(), 1), np.zeros(2), 0, 0.0)
        np.testing.assert_allclose(xy, [P])
    # t = 3 s, a new map: only Q reported (4 m from P, so not in P's 1.5 m cluster). The store
    # holds P (3 s old) and Q; each is its own centre, equal intensity, by x largest first.
    _report(reports, Q_CELL)
    xy, _ = memory.update(_Map(_unknown(), 2), np.zeros(2), 0, 3.0)
    np.testing.assert_allclose(xy, [Q, P])
    # Today's list is made afresh from the current detections: [Q].
    xy, _ = fresh.update(_Map(_unknown(), 2), np.zeros(2), 0, 3.0)
    np.testing.assert_allclose(xy, [Q])
    # t = 5 s, same map: P exactly 5 s old, still there.
    xy, _ = memory.update(_Map(_unknown(), 2), np.zeros(2), 0, 5.0)
    np.testing.assert_allclose(xy, [Q, P])
    # t = 5.5 s: P is 5.5 s old and leaves the store; Q, reported at every update, stays.
    xy, _ = memory.update(_Map(_unknown(), 3), np.zeros(2), 0, 5.5)
    np.testing.assert_allclose(xy, [Q])
    np.testing.assert_allclose(memory.store.xy_m, [Q])


def _around_p(unknown_cells: int) -> np.ndarray:
    """A free map with ``unknown_cells`` (a multiple of 5, at most 40) unknown cells, all within
    1 m (10 cells) of P's cell (20, 20): a block at row offsets 1..5 and column offsets
    1..unknown_cells / 5 (the farthest, 5² + 8² = 89 <= 10², is inside the disc)."""
    cells = np.full((41, 81), FREE, dtype=np.int8)
    cells[21:26, 21 : 21 + unknown_cells // 5] = UNKNOWN
    return cells


def test_a_stored_point_leaves_the_list_once_its_surroundings_are_explored(reports):
    memory = FrontierList(_config(5.0), np.random.default_rng(0))
    _report(reports, P_CELL)
    xy, _ = memory.update(_Map(_unknown(), 1), np.zeros(2), 0, 0.0)
    np.testing.assert_allclose(xy, [P])
    # t = 1 s: nothing reported; 8 x 5 = 40 unknown cells within 1 m of P: 0.40 m² < 0.45 m²:
    # the check drops P's centre from the list...
    _report(reports)
    xy, _ = memory.update(_Map(_around_p(40), 2), np.zeros(2), 0, 1.0)
    assert xy.shape == (0, 2)
    # ... but not P from the store (a centre that fails a check removes nothing there): with
    # the map all unknown again at t = 2 s, P is listed again.
    np.testing.assert_allclose(memory.store.xy_m, [P])
    xy, _ = memory.update(_Map(_unknown(), 3), np.zeros(2), 0, 2.0)
    np.testing.assert_allclose(xy, [P])
    # A fully explored (free) map: 0 m² of unknown, dropped; at 5.5 s P leaves the store too.
    xy, _ = memory.update(_Map(_around_p(0), 4), np.zeros(2), 0, 3.0)
    assert xy.shape == (0, 2)
    memory.update(_Map(_around_p(0), 5), np.zeros(2), 0, 5.5)
    assert memory.store.xy_m.shape == (0, 2)


def test_new_detections_are_clustered_with_the_stored_points(reports):
    memory = FrontierList(_config(5.0), np.random.default_rng(0))
    _report(reports, P_CELL, radius=6.0)
    memory.update(_Map(_unknown(), 1), np.zeros(2), 0, 0.0)
    # t = 1 s: P2, 0.5 m from P, reported instead. The store holds both; from either seed the
    # 1.5 m ball holds both, so one centre at their mean ((2.05 + 2.55) / 2, 2.05) = (2.30,
    # 2.05), with the larger of their radii.
    _report(reports, P2_CELL, radius=9.0)
    xy, radius = memory.update(_Map(_unknown(), 2), np.zeros(2), 0, 1.0)
    np.testing.assert_allclose(xy, [(2.30, 2.05)])
    np.testing.assert_allclose(radius, [9.0])


class _RRTStub:
    """An RRT detector that finds the given points at the given iterations."""

    def __init__(self, xy_m: list[tuple[float, float]], at: list[int]) -> None:
        self.result = (np.array(xy_m, dtype=np.float64), np.array(at, dtype=np.int64))

    def step_found(self, grid, robot_xy_m, iterations):
        return self.result


def test_rrt_points_are_dated_by_the_iteration_that_found_them(reports):
    memory = FrontierList(_config(5.0), np.random.default_rng(0))
    _report(reports)
    # 100 iterations between t = 0 and t = 10 s, 0.1 s each: the point found at iteration 9
    # is dated 0 + 10 * 0.1 = 1.0 s, the one at iteration 49 at 5.0 s. At 10 s the first is
    # 9 s old (deleted), the second exactly 5 s (kept).
    memory.rrt = [_RRTStub([P, Q], [9, 49])]
    xy, radius = memory.update(_Map(_unknown(), 1), np.zeros(2), 100, 10.0)
    np.testing.assert_allclose(memory.store.stamp_s, [5.0])
    np.testing.assert_allclose(xy, [Q])
    np.testing.assert_array_equal(radius, [0.0])  # an RRT point has no contour
