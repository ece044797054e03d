"""The measures of ``acslam_env.metrics`` on hand-made grids, against values worked out by hand."""

import math

import numpy as np
import pytest

from acslam_env import metrics
from acslam_env.world import FREE, OCCUPIED, UNKNOWN

RES_M = 0.05


def room(rows: int = 40, cols: int = 50) -> np.ndarray:
    """A free room with a one-cell wall all round and a wall stub inside (not symmetric)."""
    cells = np.full((rows, cols), FREE, dtype=np.int8)
    cells[[0, -1], :] = OCCUPIED
    cells[:, [0, -1]] = OCCUPIED
    cells[10:25, 30] = OCCUPIED
    return cells


def test_coverage_counts_free_cells_inside_the_reachable_area_only():
    reachable = np.zeros((4, 4), dtype=bool)
    reachable[:2, :] = True  # 8 cells
    merged = np.full((4, 4), UNKNOWN, dtype=np.int8)
    merged[0, :] = FREE  # 4 reachable
    merged[1, :2] = FREE  # 2 reachable
    merged[3, :] = FREE  # 4 free but not reachable: not counted
    merged[1, 2] = OCCUPIED
    assert metrics.coverage(merged, reachable) == pytest.approx(6 / 8)
    assert metrics.explored_area_m2(merged, 0.1) == pytest.approx(10 * 0.01)
    assert metrics.coverage(merged, np.zeros((4, 4), dtype=bool)) == 0.0


def test_paper_coverage_counts_free_and_occupied_cells_over_the_fixed_area():
    merged = np.full((4, 5), UNKNOWN, dtype=np.int8)
    merged[0, :] = FREE  # 5 free
    merged[1, :2] = FREE  # 2 free
    merged[2, 1:4] = OCCUPIED  # 3 walls: the script counts them too
    # (7 + 3) cells x 0.5² m = 2.5 m² known; over 10 m²: 0.25; over 2 m²: 1.25, not clipped.
    assert metrics.coverage_paper(merged, 0.5, 10.0) == pytest.approx(0.25)
    assert metrics.coverage_paper(merged, 0.5, 2.0) == pytest.approx(1.25)
    assert math.isnan(metrics.coverage_paper(merged, 0.5, None))  # a map without a fixed area
    for bad in (0.0, -1.0, math.inf, "10"):
        with pytest.raises(ValueError, match="area_m2"):
            metrics.coverage_paper(merged, 0.5, bad)


def test_the_paper_areas_are_the_plot_scripts_on_the_shipped_paper_maps():
    from acslam_env.world import paper_area_m2

    assert paper_area_m2("willow_garage") == 2071.95
    assert paper_area_m2("aws_hospital") == 1243.37
    for other in ("hospital", "office", "aws_small_house", "maps/willow_garage.yaml"):
        assert paper_area_m2(other) is None


def test_time_to_coverage_interpolates_between_samples():
    t = np.array([0.0, 10.0, 20.0, 30.0])
    c = np.array([0.2, 0.4, 0.8, 0.85])
    assert metrics.time_to_coverage_s(t, c, 0.5) == pytest.approx(12.5)  # 10 + 0.1/0.4 * 10
    assert metrics.time_to_coverage_s(t, c, 0.8) == pytest.approx(20.0)
    assert metrics.time_to_coverage_s(t, c, 0.1) == 0.0
    assert math.isnan(metrics.time_to_coverage_s(t, c, 0.9))
    with pytest.raises(ValueError, match="one length"):
        metrics.time_to_coverage_s(t, c[:2], 0.5)


def test_overlap_is_the_area_known_to_two_robots():
    known = np.zeros((3, 3, 3), dtype=bool)
    known[0, :, :2] = True  # robot 0: left two columns
    known[1, :, 1:] = True  # robot 1: right two columns
    known[2, 0, 0] = True  # robot 2: one cell robot 0 knows too
    # Column 1 (3 cells) plus cell (0, 0): 4 cells of 0.5 m x 0.5 m.
    assert metrics.overlap_area_m2(known, 0.5) == pytest.approx(4 * 0.25)
    assert metrics.overlap_share(known) == pytest.approx(4 / 9)
    assert metrics.overlap_share(np.zeros((2, 3, 3), dtype=bool)) == 0.0


def test_identical_maps_score_perfectly():
    truth = room()
    reachable = truth == FREE
    q = metrics.map_quality_scores(truth.copy(), truth, reachable, RES_M)
    assert q["ssim"] == pytest.approx(1.0)
    assert q["rmse"] == 0.0
    assert q["alignment_error_m"] == 0.0
    assert q["acceptance_index"] == 1.0
    assert q["ssim_paper_compat"] == pytest.approx(1.0)
    assert q["rmse_paper_compat"] == 0.0
    assert q["alignment_error_paper_compat"] == 0.0


@pytest.mark.parametrize("shift_cells", [1, 3, 6])
def test_a_known_shift_gives_shift_times_resolution(shift_cells):
    truth = np.full((30, 60), FREE, dtype=np.int8)
    truth[:, 20] = OCCUPIED  # one straight wall, top to bottom
    mapped = np.full_like(truth, FREE)
    mapped[:, 20 + shift_cells] = OCCUPIED
    walls = metrics.bounding_walls(truth, truth == FREE)
    assert walls[:, 20].all() and walls.sum() == 30
    assert metrics.alignment_error_m(mapped, walls, RES_M) == pytest.approx(shift_cells * RES_M)
    # True walls the map never saw are not counted: the top half unknown changes nothing.
    mapped[:15] = UNKNOWN
    assert metrics.alignment_error_m(mapped, walls, RES_M) == pytest.approx(shift_cells * RES_M)


def test_alignment_error_is_nan_without_walls_to_compare():
    truth = room()
    walls = metrics.bounding_walls(truth, truth == FREE)
    assert math.isnan(metrics.alignment_error_m(np.full_like(truth, FREE), walls, RES_M))
    assert math.isnan(metrics.alignment_error_m(np.full_like(truth, UNKNOWN), walls, RES_M))


def test_rmse_counts_unknown_as_half_wrong():
    truth = np.full((10, 10), FREE, dtype=np.int8)
    mapped = truth.copy()
    mapped.flat[:25] = UNKNOWN  # (0.5)² each
    mapped.flat[25:35] = OCCUPIED  # 1² each
    assert metrics.occupancy_rmse(mapped, truth) == pytest.approx(math.sqrt((25 * 0.25 + 10) / 100))
    region = np.zeros((10, 10), dtype=bool)
    region.flat[50:] = True  # only untouched cells
    assert metrics.occupancy_rmse(mapped, truth, region) == 0.0


def test_acceptance_index_counts_cells_known_in_both():
    truth = np.array([[FREE, FREE, OCCUPIED, OCCUPIED, FREE]], dtype=np.int8)
    mapped = np.array([[FREE, OCCUPIED, OCCUPIED, UNKNOWN, FREE]], dtype=np.int8)
    assert metrics.acceptance_index(mapped, truth) == pytest.approx(3 / 4)
    assert math.isnan(metrics.acceptance_index(np.full_like(truth, UNKNOWN), truth))


def test_ssim_is_local_to_the_region():
    truth = room(60, 60)
    mapped = truth.copy()
    mapped[50:59, 45:59] = UNKNOWN  # far from the region below
    region = np.zeros_like(truth, dtype=bool)
    region[1:30, 1:30] = True
    assert metrics.ssim(mapped, truth, region) == pytest.approx(1.0)
    assert metrics.ssim(mapped, truth) < 0.99
    with pytest.raises(ValueError, match="one shape"):
        metrics.ssim(mapped[:-1], truth)


def test_paper_compat_wraps_and_ignores_unknown():
    truth = np.full((130, 130), FREE, dtype=np.int8)
    truth[60:62, 60:65] = OCCUPIED  # 10 wall cells
    mapped = np.full_like(truth, FREE)
    mapped[5, 5:9] = OCCUPIED  # 4 walls the truth lacks
    scores = metrics.paper_compat_scores(
        metrics.map_saver_image(mapped), metrics.map_saver_image(truth)
    )
    # b_truth - b_map in uint8: an extra wall 255 - 0 = 255, a missed wall 0 - 255 wraps to 1.
    assert scores["alignment_error_paper_compat"] == 4 * 255 + 10 * 1
    # mean(b_map - b_truth) in uint8: the other way round, a missed wall 255, an extra one 1.
    assert scores["rmse_paper_compat"] == pytest.approx((10 * 255 + 4 * 1) / 130**2)
    # Binarised at 100, unknown (205) is white like free (254): an empty map scores as the
    # truth's free space does.
    blank = metrics.paper_compat_scores(
        metrics.map_saver_image(np.full_like(truth, UNKNOWN)),
        metrics.map_saver_image(np.full_like(truth, FREE)),
    )
    assert blank["alignment_error_paper_compat"] == 0.0


def test_paper_compat_resizes_without_registration():
    truth = metrics.map_saver_image(np.full((140, 140), FREE, dtype=np.int8))
    half = metrics.map_saver_image(np.full((70, 70), FREE, dtype=np.int8))
    scores = metrics.paper_compat_scores(half, truth)
    assert scores["ssim_paper_compat"] == pytest.approx(1.0)


def test_paper_compat_crops_a_growing_map_to_its_known_box_before_resizing():
    truth = room(130, 130)
    truth[64, 20:110] = OCCUPIED
    # The saved merged map: the truth inside a margin of unknown (its extent is what the robots
    # know, plus the rest of map_merge's canvas). Cropped to the known box it is the truth.
    padded = np.full((160, 150), UNKNOWN, dtype=np.int8)
    padded[20:150, 15:145] = truth
    image, truth_image = metrics.map_saver_image(padded), metrics.map_saver_image(truth)
    np.testing.assert_array_equal(metrics.known_bounding_box(image), truth_image)
    cropped = metrics.paper_compat_scores(image, truth_image, crop_known=True)
    assert cropped == {
        "ssim_paper_compat": pytest.approx(1.0),
        "rmse_paper_compat": 0.0,
        "alignment_error_paper_compat": 0.0,
    }
    # Resized whole, the margin squeezes the walls off their places.
    assert metrics.paper_compat_scores(image, truth_image)["ssim_paper_compat"] < 0.5
    # A map known in its left half only (world frame, the truth's shape): cropped to 130 x 65,
    # stretched back to 130 x 130 (bilinear, source x = (x + 0.5) / 2 - 0.5). The left wall
    # gets a second column (x = 1 is 0.75 wall + 0.25 free = 63.5 <= 100: wall) on the 128
    # rows between the top and bottom walls, and the right wall is missing on those rows:
    # AE = 128 x 255 (extra) + 128 x 1 (missed, wrapped).
    walls_only = np.full((130, 130), FREE, dtype=np.int8)
    walls_only[[0, -1], :] = OCCUPIED
    walls_only[:, [0, -1]] = OCCUPIED
    half = np.full_like(walls_only, UNKNOWN)
    half[:, :65] = walls_only[:, :65]
    scores = metrics.paper_compat_scores(
        metrics.map_saver_image(half), metrics.map_saver_image(walls_only), crop_known=True
    )
    assert scores["alignment_error_paper_compat"] == 128 * 255 + 128 * 1
    # An all-unknown map has no known box: it is compared whole.
    blank = metrics.map_saver_image(np.full_like(truth, UNKNOWN))
    assert metrics.known_bounding_box(blank).shape == blank.shape


def test_ate_is_the_rms_of_position_errors():
    assert metrics.absolute_trajectory_error_m(np.array([3.0, 4.0])) == pytest.approx(
        math.sqrt(12.5)
    )
    assert metrics.absolute_trajectory_error_m(np.array([])) == 0.0
