"""Quality of a map against the ground truth, both in the world frame (same shape, same cells).

Cells are compared as occupancy values o(cell): FREE 0, OCCUPIED 1, UNKNOWN 0.5, so an unknown
cell is half wrong against either truth. The ground truth has no unknown cells. Which cells count
(the region Ω) is the caller's choice; ``evaluation_region`` gives the one the harness uses: the
ground truth's reachable free area plus the walls bounding it (occupied cells 8-adjacent to it),
i.e. what the team could have mapped.

- SSIM (Wang et al., IEEE TIP 2004): ``skimage.metrics.structural_similarity`` of the occupancy
  images o(map), o(truth), uniform window ``win_size`` x ``win_size`` cells (7 by default),
  ``data_range`` = 1 (o lies in [0, 1]), K1 = 0.01, K2 = 0.03; the mean of the local SSIM map
  over Ω. In [-1, 1]; 1 for identical maps.
- RMSE = sqrt(mean_{c ∈ Ω} (o_map(c) - o_truth(c))²), in [0, 1]; 0 for identical maps.
- Alignment error AE [m]: the mean, over the ground-truth wall cells W that the map knows (not
  UNKNOWN), of the Euclidean distance from the cell to the nearest cell the map marks OCCUPIED
  (exact: :func:`acslam_env.world.distance.distance_cells`, as float32), times the cell side.
  Walls the team never saw are left out, so AE measures where the drawn walls are, not how much
  was explored: a map shifted by k cells across a straight wall has AE = k · res. NaN when W has
  no known cell or the map has no wall.
- Acceptance index (Birk & Carpin, Proc. IEEE 2006): agr / (agr + dis) over the cells of Ω known
  in both maps, agr the cells where both say FREE or both OCCUPIED, dis where one says FREE and
  the other OCCUPIED. In [0, 1]; NaN when no cell is known in both.

``paper_compat`` variants reproduce the map-quality script published with the paper (Ahmed et
al., MFI 2024, Table III) on map_saver images (``map_saver_image``: free 254, unknown 205,
occupied 0, uint8), for comparison with its numbers only; they are not measures to rely on:

1. the map image is resized (``cv2.resize``, bilinear) to the truth's shape, without
   registration. The script's map is the saved merged map, whose extent grows with exploration
   (it spans what the robots know); ``crop_known=True`` repeats that on a map in the world
   frame by first cropping it to the bounding box of its known (not unknown) pixels. Without
   the crop, a map in the world frame has the truth's shape and is not resized;
2. both are binarised at 100 (``cv2.threshold(img, 100, 255, THRESH_BINARY)``): on map_saver
   grey levels this makes walls 0 and both free *and unknown* 255, so only walls are compared;
3. SSIM: ``structural_similarity(b_truth, b_map, win_size=125)`` on the uint8 images
   (data_range 255 from the dtype; the window is cut to the largest odd size that fits a
   smaller image, where the script would fail);
4. AE: ``sum(abs(b_truth - b_map))`` with the difference taken in uint8, which wraps: a wall
   the map has and the truth lacks counts 255 - 0 = 255, a true wall the map lacks counts
   0 - 255 = 1 (numpy sums the uint8 values in uint64, so the sum itself does not wrap);
5. "RMSE": ``sqrt(mean(b_map - b_truth) ** 2)``, the square taken after the mean, so it is the
   mean of the uint8 difference the other way round, which wraps the other way: a missed wall
   counts 255, an extra wall 1. The script prints the average of it divided by 10, which is
   the scale of Table III.
"""

from __future__ import annotations

import cv2
import numpy as np

from acslam_env.world.distance import distance_cells
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN

SSIM_WIN_SIZE = 7  # cells: skimage's default uniform window
SSIM_DATA_RANGE = 1.0  # occupancy values lie in [0, 1]
PAPER_THRESHOLD = 100  # grey level the paper's script binarises at
PAPER_SSIM_WIN_SIZE = 125  # px, as in the paper's script
MAP_SAVER_FREE, MAP_SAVER_UNKNOWN, MAP_SAVER_OCCUPIED = 254, 205, 0  # map_saver grey levels


def occupancy_values(cells: np.ndarray) -> np.ndarray:
    """int8 cells -> float64 occupancy o: FREE 0, OCCUPIED 1, UNKNOWN 0.5."""
    values = np.full(cells.shape, 0.5)
    values[cells == FREE] = 0.0
    values[cells == OCCUPIED] = 1.0
    return values


def _neighbours(mask: np.ndarray) -> np.ndarray:
    """Cells 8-adjacent to ``mask`` or in it."""
    return cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


def bounding_walls(truth_cells: np.ndarray, reachable: np.ndarray) -> np.ndarray:
    """Ground-truth OCCUPIED cells 8-adjacent to the reachable free area: bool (H, W)."""
    return (truth_cells == OCCUPIED) & _neighbours(reachable)


def evaluation_region(truth_cells: np.ndarray, reachable: np.ndarray) -> np.ndarray:
    """Ω = the reachable free area plus the walls bounding it: bool (H, W)."""
    return np.asarray(reachable, dtype=bool) | bounding_walls(truth_cells, reachable)


def _check_pair(map_cells: np.ndarray, truth_cells: np.ndarray) -> None:
    if map_cells.shape != truth_cells.shape:
        raise ValueError(
            f"the map {map_cells.shape} and the ground truth {truth_cells.shape} "
            "must have one shape: compare them in the world frame"
        )


def _region(region: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    return np.ones(shape, dtype=bool) if region is None else np.asarray(region, dtype=bool)


def ssim(
    map_cells: np.ndarray,
    truth_cells: np.ndarray,
    region: np.ndarray | None = None,
    win_size: int = SSIM_WIN_SIZE,
) -> float:
    """Mean SSIM of the occupancy images over ``region`` (all cells when None); see the module.

    Only the region's bounding box, padded by the window, is computed: cells further away do
    not enter any window centred in the region.
    """
    from skimage.metrics import structural_similarity

    _check_pair(map_cells, truth_cells)
    mask = _region(region, map_cells.shape)
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return float("nan")
    pad = win_size // 2
    r0, r1 = max(rows.min() - pad, 0), min(rows.max() + pad + 1, mask.shape[0])
    c0, c1 = max(cols.min() - pad, 0), min(cols.max() + pad + 1, mask.shape[1])
    a = occupancy_values(map_cells[r0:r1, c0:c1])
    b = occupancy_values(truth_cells[r0:r1, c0:c1])
    if min(a.shape) < win_size:
        raise ValueError(
            f"SSIM needs a region at least {win_size} cells on each side, got {a.shape}"
        )
    _, local = structural_similarity(a, b, win_size=win_size, data_range=SSIM_DATA_RANGE, full=True)
    return float(local[mask[r0:r1, c0:c1]].mean())


def occupancy_rmse(
    map_cells: np.ndarray, truth_cells: np.ndarray, region: np.ndarray | None = None
) -> float:
    """sqrt(mean over ``region`` of (o_map - o_truth)²), in [0, 1]; NaN for an empty region."""
    _check_pair(map_cells, truth_cells)
    mask = _region(region, map_cells.shape)
    if not mask.any():
        return float("nan")
    diff = occupancy_values(map_cells[mask]) - occupancy_values(truth_cells[mask])
    return float(np.sqrt(np.mean(diff**2)))


def alignment_error_m(map_cells: np.ndarray, truth_walls: np.ndarray, resolution_m: float) -> float:
    """Mean distance [m] from the true wall cells the map knows to the nearest mapped wall.

    Args:
        map_cells: int8 (H, W) map in the world frame.
        truth_walls: bool (H, W): the ground-truth wall cells to check (``bounding_walls``).
        resolution_m: cell side [m].
    """
    walls = np.asarray(truth_walls, dtype=bool)
    if map_cells.shape != walls.shape:
        raise ValueError(
            f"the map {map_cells.shape} and the wall mask {walls.shape} must have one shape"
        )
    checked = walls & (map_cells != UNKNOWN)
    mapped = map_cells == OCCUPIED
    if not checked.any() or not mapped.any():
        return float("nan")
    # Exact, rounded to float32: what cv2.distanceTransform(DIST_L2, DIST_MASK_PRECISE) gives
    # with several threads; its one-thread path is off in the last bits, by buffer alignment.
    distance_px = distance_cells(mapped).astype(np.float32)
    return float(distance_px[checked].mean()) * resolution_m


def acceptance_index(
    map_cells: np.ndarray, truth_cells: np.ndarray, region: np.ndarray | None = None
) -> float:
    """Birk & Carpin's agr / (agr + dis) over the cells of ``region`` known in both maps."""
    _check_pair(map_cells, truth_cells)
    mask = _region(region, map_cells.shape)
    a, b = map_cells[mask], truth_cells[mask]
    known = (a != UNKNOWN) & (b != UNKNOWN)
    agree = np.count_nonzero(known & (a == b))
    disagree = np.count_nonzero(known & (a != b))
    return float(agree / (agree + disagree)) if agree + disagree else float("nan")


def map_saver_image(cells: np.ndarray) -> np.ndarray:
    """int8 cells -> the uint8 grey levels ROS map_saver writes: free 254, unknown 205, wall 0."""
    image = np.full(cells.shape, MAP_SAVER_UNKNOWN, dtype=np.uint8)
    image[cells == FREE] = MAP_SAVER_FREE
    image[cells == OCCUPIED] = MAP_SAVER_OCCUPIED
    return image


def known_bounding_box(map_image: np.ndarray) -> np.ndarray:
    """``map_image`` cut to the bounding box of its known pixels (not ``MAP_SAVER_UNKNOWN``):
    the extent of a merged map as map_merge publishes and map_saver saves it. The whole image
    when no pixel is known."""
    image = np.asarray(map_image)
    rows, cols = np.nonzero(image != MAP_SAVER_UNKNOWN)
    if rows.size == 0:
        return image
    return image[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]


def paper_compat_scores(
    map_image: np.ndarray, truth_image: np.ndarray, crop_known: bool = False
) -> dict[str, float]:
    """The paper's published SSIM, "RMSE" and AE on uint8 map_saver images (see the module).

    Args:
        map_image, truth_image: uint8 map_saver images (``map_saver_image``), any shapes.
        crop_known: crop the map image to its known bounding box (``known_bounding_box``)
            before resizing it onto the truth, as the script's growing saved map is (step 1).

    Returns:
        ``ssim_paper_compat``, ``rmse_paper_compat`` (the script's per-map value; Table III
        shows it / 10) and ``alignment_error_paper_compat`` (a sum of grey levels, no unit).
    """
    from skimage.metrics import structural_similarity

    truth = np.asarray(truth_image, dtype=np.uint8)
    image: np.ndarray = np.asarray(map_image, dtype=np.uint8)
    if crop_known:
        image = np.ascontiguousarray(known_bounding_box(image))
    if image.shape != truth.shape:
        image = cv2.resize(image, (truth.shape[1], truth.shape[0]))
    _, b_truth = cv2.threshold(truth, PAPER_THRESHOLD, 255, cv2.THRESH_BINARY)
    _, b_map = cv2.threshold(image, PAPER_THRESHOLD, 255, cv2.THRESH_BINARY)
    win = min(PAPER_SSIM_WIN_SIZE, *truth.shape)
    win -= 1 - win % 2  # largest odd size that fits
    score = structural_similarity(b_truth, b_map, win_size=win)
    alignment = np.sum(np.abs(b_truth - b_map))  # uint8 difference: wraps, as in the script
    rmse = np.sqrt(np.mean(b_map - b_truth) ** 2)
    return {
        "ssim_paper_compat": float(score),
        "rmse_paper_compat": float(rmse),
        "alignment_error_paper_compat": float(alignment),
    }


def map_quality_scores(
    map_cells: np.ndarray, truth_cells: np.ndarray, reachable: np.ndarray, resolution_m: float
) -> dict[str, float]:
    """Every measure of this module for a map in the world frame, Ω = ``evaluation_region``.

    Returns:
        ``ssim``, ``rmse``, ``alignment_error_m``, ``acceptance_index`` and the three
        ``*_paper_compat`` values (of the map_saver images of the whole grids).
    """
    region = evaluation_region(truth_cells, reachable)
    return {
        "ssim": ssim(map_cells, truth_cells, region),
        "rmse": occupancy_rmse(map_cells, truth_cells, region),
        "alignment_error_m": alignment_error_m(
            map_cells, bounding_walls(truth_cells, reachable), resolution_m
        ),
        "acceptance_index": acceptance_index(map_cells, truth_cells, region),
        **paper_compat_scores(map_saver_image(map_cells), map_saver_image(truth_cells)),
    }
