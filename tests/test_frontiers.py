"""Tests of the OpenCV frontier detector (Placed & Castellanos 2021, after getfrontier.py)."""

from __future__ import annotations

import numpy as np
import pytest

from acslam_env.frontiers import detect_frontiers
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN

# A non-square map (rows != cols) so a row/column mix-up shows.
H, W = 70, 60
# Free room: rows 10..49, cols 12..51 (40 x 40 cells), walls one cell outside it.
R0, R1, C0, C1 = 10, 49, 12, 51


def _room(open_side: str | None) -> np.ndarray:
    """The free 40x40 room inside unknown space, walled on all sides but ``open_side``."""
    cells = np.full((H, W), UNKNOWN, np.int8)
    cells[R0 : R1 + 1, C0 : C1 + 1] = FREE
    walls = {
        "low_row": (slice(R0 - 1, R0), slice(C0 - 1, C1 + 2)),
        "high_row": (slice(R1 + 1, R1 + 2), slice(C0 - 1, C1 + 2)),
        "low_col": (slice(R0 - 1, R1 + 2), slice(C0 - 1, C0)),
        "high_col": (slice(R0 - 1, R1 + 2), slice(C1 + 1, C1 + 2)),
    }
    for side, index in walls.items():
        if side != open_side:
            cells[index] = OCCUPIED
    return cells


# The boundary between the last free cell and the first unknown one lies half a cell past the
# free cells; along the side, the frontier's middle is the middle of the room's side.
MID_R, MID_C = (R0 + R1) / 2, (C0 + C1) / 2  # 29.5, 31.5
EXPECTED = {
    "high_col": (MID_R, C1 + 0.5),
    "low_col": (MID_R, C0 - 0.5),
    "high_row": (R1 + 0.5, MID_C),
    "low_row": (R0 - 0.5, MID_C),
}


@pytest.mark.parametrize("open_side", sorted(EXPECTED))
def test_one_open_side_gives_one_frontier_on_it(open_side):
    centroids, radii = detect_frontiers(_room(open_side))
    assert centroids.shape == (1, 2) and radii.shape == (1,)
    assert centroids.dtype == np.float64
    np.testing.assert_allclose(centroids[0], EXPECTED[open_side], atol=1.0)
    # The frontier spans most of the 40-cell side (less the parts masked next to the walls).
    assert 15.0 < radii[0] <= 20.5


def test_enclosed_room_has_no_frontier():
    centroids, radii = detect_frontiers(_room(None))
    assert centroids.shape == (0, 2) and radii.shape == (0,)


def test_all_unknown_or_all_free_has_no_frontier():
    assert len(detect_frontiers(np.full((20, 30), UNKNOWN, np.int8))[0]) == 0
    assert len(detect_frontiers(np.full((20, 30), FREE, np.int8))[0]) == 0


def _room_with_doors(doors: list[tuple[int, int]]) -> np.ndarray:
    """The enclosed room with openings in its high-column wall, rows [a, b) each."""
    cells = _room(None)
    for a, b in doors:
        cells[a:b, C1 + 1] = FREE
    return cells


def test_short_frontier_is_dropped():
    # A 12-cell door: what is left of its edge after masking near the wall ends is ~8 cells long,
    # an enclosing radius ~3.5 px, under the 5 px threshold.
    cells = _room_with_doors([(24, 36)])
    centroids, _ = detect_frontiers(cells)
    assert len(centroids) == 0
    centroids, radii = detect_frontiers(cells, min_radius_px=2.0)
    assert len(centroids) == 1 and 2.0 < radii[0] < 5.0
    np.testing.assert_allclose(centroids[0], (29.5, C1 + 1.5), atol=1.0)
    # A 24-cell door is long enough for the default threshold.
    centroids, radii = detect_frontiers(_room_with_doors([(18, 42)]))
    assert len(centroids) == 1 and radii[0] > 5.0


def test_two_openings_give_two_frontiers():
    # Two 17-cell doors in the high-column wall (rows 12..28 and 31..47, wall rows 29..30
    # between them), unknown space beyond. (Not every placement is detected with the original's
    # Canny thresholds: see test_straight_free_unknown_edge_is_weak_with_original_thresholds.)
    cells = _room_with_doors([(12, 29), (31, 48)])
    centroids, radii = detect_frontiers(cells)
    assert len(centroids) == 2 and (radii > 5.0).all()
    rows = np.sort(centroids[:, 0])
    np.testing.assert_allclose(rows, [(12 + 28) / 2, (31 + 47) / 2], atol=1.5)
    np.testing.assert_allclose(centroids[:, 1], C1 + 1.5, atol=1.0)
    # And an opening on the opposite side makes a third.
    cells[15:45, C0 - 1] = FREE
    centroids, _ = detect_frontiers(cells)
    assert len(centroids) == 3
    left = centroids[centroids[:, 1] < MID_C]
    np.testing.assert_allclose(left, [((15 + 44) / 2, C0 - 1.5)], atol=1.0)


def test_straight_free_unknown_edge_is_weak_with_original_thresholds():
    # The doorway's cells are unknown (unseen), so the frontier is a straight free|unknown line
    # between two wall stubs: with Canny (0, 255) its edge is weak and unconnected, and dropped.
    cells = _room(None)
    cells[15:45, C0 - 1] = UNKNOWN
    assert len(detect_frontiers(cells)[0]) == 0
    centroids, _ = detect_frontiers(cells, canny_thresholds=(0.0, 100.0))
    np.testing.assert_allclose(centroids, [((15 + 44) / 2, C0 - 0.5)], atol=1.0)
    # The same happens, or not, to a free doorway depending on where it sits in the wall
    # (non-maximum suppression breaks ties on one side): a quirk of the original, kept.
    door = _room_with_doors([(32, 49)])
    assert len(detect_frontiers(door, min_radius_px=0.0)[0]) == 0
    assert len(detect_frontiers(door, canny_thresholds=(0.0, 100.0))[0]) == 1


def test_order_is_deterministic():
    cells = _room(None)
    cells[11:28, C1 + 1] = FREE
    cells[33:49, C1 + 1] = FREE
    a = detect_frontiers(cells)
    b = detect_frontiers(cells.copy())
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_any_other_cell_value_is_an_obstacle_in_any_integer_dtype():
    # The original's image starts black: values other than FREE / UNKNOWN are obstacles, in an
    # int8 map (read through a byte table) as in a wider one.
    cells = _room("right")
    cells[20:23, 20:23] = 55  # an odd value: an obstacle
    cells[30, 30] = -7
    expected = _room("right")
    expected[20:23, 20:23] = OCCUPIED
    expected[30, 30] = OCCUPIED
    reference = detect_frontiers(expected)
    for found in (
        detect_frontiers(cells),
        detect_frontiers(cells.astype(np.int64)),
        detect_frontiers(np.asfortranarray(cells)),
    ):
        np.testing.assert_array_equal(found[0], reference[0])
        np.testing.assert_array_equal(found[1], reference[1])


def test_closed_frontier_loop_reported_once_unless_keep_holes():
    # Free space all round an unknown patch: the frontier is a closed loop.
    cells = np.full((50, 64), FREE, np.int8)
    cells[15:35, 20:44] = UNKNOWN
    centroids, _ = detect_frontiers(cells)
    assert len(centroids) == 1
    np.testing.assert_allclose(centroids[0], ((15 + 34) / 2, (20 + 43) / 2), atol=1.0)
    # The original (RETR_LIST) also returns the loop's inner boundary: twice the same place.
    centroids, _ = detect_frontiers(cells, keep_holes=True)
    assert len(centroids) == 2
    np.testing.assert_allclose(centroids[0], centroids[1], atol=1.0)


def test_bad_inputs_raise():
    with pytest.raises(ValueError):
        detect_frontiers(np.zeros(10, np.int8))
    with pytest.raises(ValueError):
        detect_frontiers(np.zeros((5, 5), np.int8), min_radius_px=-1.0)


def test_unknown_fraction_of_a_disc_by_hand():
    from acslam_env.frontiers import unknown_fraction
    from acslam_env.world import FREE, UNKNOWN, OccupancyGrid

    cells = np.full((5, 7), FREE, dtype=np.int8)
    cells[2, 3] = UNKNOWN  # the centre
    cells[1, 3] = UNKNOWN  # the cell below it
    cells[0, 0] = UNKNOWN  # far away: outside the disc
    grid = OccupancyGrid(cells, 1.0)
    # Radius 1 cell: the centre and its 4 neighbours; 2 of the 5 are unknown.
    np.testing.assert_allclose(unknown_fraction(grid, np.array([[3.5, 2.5]]), 1.0), [0.4])
    # At the corner (0, 0), 2 of the 5 disc cells fall outside the grid and count as unknown,
    # with the unknown corner itself: 3 of 5.
    np.testing.assert_allclose(unknown_fraction(grid, np.array([[0.5, 0.5]]), 1.0), [0.6])


def _table_config(**settings):
    from acslam_env.config import EnvConfig

    return EnvConfig.from_kwargs(**settings)


def test_a_full_table_keeps_a_fair_share_of_each_robots_own_frontiers():
    from acslam_env.frontiers.candidates import candidate_table

    # robot_0: 40 large frontiers 2 m apart; robot_1: 5 RRT points (radius 0), which rank
    # after every contour, far from the others. 32 rows, 2 robots: 16 reserved for each.
    big = np.column_stack([np.arange(40) * 2.0, np.zeros(40)])
    small = np.column_stack([np.arange(5) * 2.0, np.full(5, 50.0)])
    cfg = _table_config(max_candidates=32, candidate_merge_radius_m=0.5, blacklist_radius_m=0.0)
    table = candidate_table([big, small], [np.full(40, 9.0), np.zeros(5)], [], cfg)
    assert len(table.xy_m) == 32
    assert table.seen_by[:, 1].sum() == 5  # all of robot_1's list: fewer than its 16
    # The order stays the table's: the 27 contours by x, then the RRT points by x.
    np.testing.assert_array_equal(table.xy_m[:27], big[:27])
    np.testing.assert_array_equal(table.xy_m[27:], small)
    # When everything fits, nothing is reserved: every row, in the table's order.
    roomy = candidate_table(
        [big, small],
        [np.full(40, 9.0), np.zeros(5)],
        [],
        _table_config(max_candidates=64, candidate_merge_radius_m=0.5, blacklist_radius_m=0.0),
    )
    np.testing.assert_array_equal(roomy.xy_m, np.vstack([big, small]))


def test_reserved_rows_by_hand():
    from acslam_env.frontiers.candidates import _reserved_rows

    # 6 points, 3 robots, 3 rows: one reserved each. Robot 0 owns rows 0-3, robot 1 row 4,
    # robot 2 row 5; row 1 is seen by robots 0 and 1.
    seen = np.zeros((6, 3), dtype=bool)
    seen[[0, 1, 2, 3], 0] = True
    seen[[1, 4], 1] = True
    seen[5, 2] = True
    # Robot 0 takes row 0; robot 1's first unchosen row is 1 (shared); robot 2 takes row 5.
    np.testing.assert_array_equal(_reserved_rows(seen, 3), [0, 1, 5])
    np.testing.assert_array_equal(_reserved_rows(seen, 6), np.arange(6))
    # 4 rows: quota 1 each as with 3 rows, and one more row by the order (row 2).
    np.testing.assert_array_equal(_reserved_rows(seen, 4), [0, 1, 2, 5])
