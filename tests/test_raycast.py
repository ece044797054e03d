"""The cell walk (Amanatides & Woo) on hand-worked rays, and its users built on it.

Cell (row j, column i) is the square [i, i + 1) x [j, j + 1) in cell units; points are (x, y) =
(column, row); cells are listed as (row, column).
"""

import numpy as np
import pytest

from acslam_env.reward import ray_cells
from acslam_env.sensors import cast_rays
from acslam_env.slam.occupancy import LogOddsMap
from acslam_env.world import next_cell, segment_cells, start_walk, t_exit


def cells(*rc):
    return np.array(rc, dtype=np.int64).reshape(-1, 2)


def test_walk_state_by_hand():
    # Ray (0.5, 0.5) + t (3, 1): next column boundary x = 1 at t = 1/6, then every 1/3; next
    # row boundary y = 1 at t = 1/2, then every 1.
    walk = start_walk(0.5, 0.5, 3.0, 1.0)
    assert (walk.x, walk.y, walk.step_x, walk.step_y) == (0, 0, 1, 1)
    assert walk.t_max_x == pytest.approx(1 / 6) and walk.t_delta_x == pytest.approx(1 / 3)
    assert walk.t_max_y == 0.5 and walk.t_delta_y == 1.0
    assert t_exit(walk) == pytest.approx(1 / 6)
    walk, t_enter = next_cell(walk)
    assert (walk.x, walk.y) == (1, 0) and t_enter == pytest.approx(1 / 6)
    assert walk.t_max_x == pytest.approx(1 / 2)
    # Going down and left from (2.25, 1.75): boundaries x = 2 at t = 0.25 / 2, y = 1 at 0.75.
    walk = start_walk(2.25, 1.75, -2.0, -1.0)
    assert (walk.x, walk.y, walk.step_x, walk.step_y) == (2, 1, -1, -1)
    assert (walk.t_max_x, walk.t_max_y, walk.t_delta_x, walk.t_delta_y) == (0.125, 0.75, 0.5, 1.0)


def test_segment_visits_exactly_these_cells():
    # (0.5, 0.5) -> (3.5, 1.25): columns cross at t = 1/6, 1/2, 5/6, the row at t = 2/3.
    np.testing.assert_array_equal(
        segment_cells((0.5, 0.5), (3.5, 1.25)), cells((0, 0), (0, 1), (0, 2), (1, 2), (1, 3))
    )
    # The same backwards visits the same cells in reverse.
    np.testing.assert_array_equal(
        segment_cells((3.5, 1.25), (0.5, 0.5)), cells((1, 3), (1, 2), (0, 2), (0, 1), (0, 0))
    )
    # Steep, going down and left: (1.5, 3.5) -> (0.25, 0.5) crosses y = 3 at t = 1/6, x = 1 at
    # t = 0.4 (y = 2.3), y = 2 at t = 1/2, y = 1 at t = 5/6.
    np.testing.assert_array_equal(
        segment_cells((1.5, 3.5), (0.25, 0.5)), cells((3, 1), (2, 1), (2, 0), (1, 0), (0, 0))
    )


def test_through_a_corner_the_row_step_comes_first():
    # (0.5, 0.5) -> (3.5, 1.5) passes exactly through the corner (2, 1) at t = 1/2: the row
    # step is taken there, then the column step at the same t.
    np.testing.assert_array_equal(
        segment_cells((0.5, 0.5), (3.5, 1.5)), cells((0, 0), (0, 1), (1, 1), (1, 2), (1, 3))
    )
    # A diagonal passes through a corner at every step (t = 1/4, 3/4, exact in binary).
    np.testing.assert_array_equal(
        segment_cells((0.5, 0.5), (2.5, 2.5)), cells((0, 0), (1, 0), (1, 1), (2, 1), (2, 2))
    )


def test_along_a_cell_boundary():
    # On the line y = 1 the ray lies in row 1 (the cell whose lower edge it runs along), both
    # ways; it never steps a row.
    np.testing.assert_array_equal(
        segment_cells((0.5, 1.0), (3.5, 1.0)), cells((1, 0), (1, 1), (1, 2), (1, 3))
    )
    np.testing.assert_array_equal(
        segment_cells((3.5, 1.0), (0.5, 1.0)), cells((1, 3), (1, 2), (1, 1), (1, 0))
    )
    np.testing.assert_array_equal(
        segment_cells((2.0, 0.5), (2.0, 2.5)), cells((0, 2), (1, 2), (2, 2))
    )
    # Starting on a boundary and leaving it backwards: the start cell (floor) is left at t = 0.
    walk = start_walk(3.0, 0.5, -2.0, 0.0)
    assert walk.x == 3 and walk.t_max_x == 0.0 and walk.t_max_y == 1e30
    np.testing.assert_array_equal(
        segment_cells((3.0, 0.5), (1.0, 0.5)), cells((0, 3), (0, 2), (0, 1))
    )
    # Ending exactly on a boundary (crossed at t = 1, exact here): the cell beyond it counts.
    np.testing.assert_array_equal(
        segment_cells((0.0, 0.5), (2.0, 0.5)), cells((0, 0), (0, 1), (0, 2))
    )


def test_zero_length_ray():
    np.testing.assert_array_equal(segment_cells((1.5, 2.5), (1.5, 2.5)), cells((2, 1)))
    walk = start_walk(1.5, 2.5, 0.0, 0.0)
    assert (walk.x, walk.y) == (1, 2) and t_exit(walk) == 1e30  # never leaves its cell


def test_the_walk_knows_no_grid():
    # It goes on into negative cells; what lies outside a grid is for the caller to decide.
    np.testing.assert_array_equal(
        segment_cells((0.5, 0.5), (-1.5, 0.5)), cells((0, 0), (0, -1), (0, -2))
    )


def test_random_segments_cross_every_sampled_cell_four_connected():
    rng = np.random.default_rng(11)
    for _ in range(200):
        a, b = rng.uniform(-20.0, 20.0, (2, 2))
        walk = segment_cells(a, b)
        ca, cb = np.floor(a).astype(int)[::-1], np.floor(b).astype(int)[::-1]
        np.testing.assert_array_equal(walk[0], ca)
        np.testing.assert_array_equal(walk[-1], cb)
        assert len(walk) == 1 + np.abs(cb - ca).sum()
        assert (np.abs(np.diff(walk, axis=0)).sum(axis=1) == 1).all()
        t = np.linspace(0.0, 1.0, 20001)[:, None]
        sampled = np.unique(np.floor(a + t * (b - a)).astype(int)[:, ::-1], axis=0)
        assert {tuple(c) for c in sampled} <= {tuple(c) for c in walk}


# --------------------------------------------------------------- the users of the walk


def _bresenham(r0, c0, r1, c1):
    """The public code's ``ray_tracing`` walk, written out as it is there."""
    dx, dy = abs(c1 - c0), abs(r1 - r0)
    x, y = c0, r0
    x_inc = 1 if c1 > c0 else -1
    y_inc = 1 if r1 > r0 else -1
    error = dx - dy
    out = []
    for _ in range(1 + dx + dy):
        out.append((y, x))
        if error >= 0:
            x += x_inc
            error -= 2 * dy
        else:
            y += y_inc
            error += 2 * dx
    return np.array(out, dtype=np.int64)


def test_ray_cells_is_bresenham_column_first_at_corners():
    # The diagonal: Bresenham steps the column first at every corner (the bare cell walk of
    # test_through_a_corner_the_row_step_comes_first steps the row).
    np.testing.assert_array_equal(
        ray_cells((0, 0), (2, 2)), cells((0, 0), (0, 1), (1, 1), (1, 2), (2, 2))
    )
    for dr in range(-12, 13):
        for dc in range(-12, 13):
            np.testing.assert_array_equal(
                ray_cells((5, 7), (5 + dr, 7 + dc)), _bresenham(5, 7, 5 + dr, 7 + dc)
            )
    rng = np.random.default_rng(5)
    for r0, c0, r1, c1 in rng.integers(-500, 3000, (300, 4)):
        np.testing.assert_array_equal(ray_cells((r0, c0), (r1, c1)), _bresenham(r0, c0, r1, c1))


def test_lidar_ray_leaving_the_grid_hits_its_edge():
    occ = np.zeros((4, 6), dtype=bool)
    poses = np.array([[0.5, 1.5, 0.0], [0.5, 1.5, np.pi / 2]])
    ranges, hits = cast_rays(occ, 1.0, (0.0, 0.0), poses, np.zeros(1), 8.0)
    np.testing.assert_allclose(ranges[:, 0], [5.5, 2.5])  # out through x = 6, y = 4
    assert hits.all()
    ranges, hits = cast_rays(occ, 1.0, (0.0, 0.0), poses, np.zeros(1), 2.0)
    np.testing.assert_allclose(ranges[:, 0], [2.0, 2.0])
    assert not hits.any()


def test_map_update_along_a_row_boundary_by_hand():
    # A beam east along y = 1 from x = 0.5 (row 1), hitting at 2.5 cells: cells 0, 1 free, the
    # hit pushed half a cell in lands in column 3.
    lmap = LogOddsMap((3, 5), 1.0, (0.0, 0.0))
    lmap.integrate(np.array([0.5, 1.0, 0.0]), np.zeros(1), np.array([2.5]), np.array([True]))
    expected = np.zeros((3, 5), dtype=np.int32)
    expected[1, :3] = -8
    expected[1, 3] = 17
    np.testing.assert_array_equal(lmap.evidence, expected)
    np.testing.assert_array_equal(lmap.seen_box, [1, 0, 2, 4])
