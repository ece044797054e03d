"""``world.grid.disc_offsets``, the one "cells within a radius": each caller's rule, written out
here by hand (planning's goal disc and inflation, the frontier filter's discs, the footprint
kernel), gives the same offsets in the same order, over a sweep of radii that lands on the
boundaries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acslam_env.planning import (
    inflation_offsets,
    path_is_blocked,
    path_meets_inflation,
    traversal_cost,
)
from acslam_env.world.grid import FREE, OCCUPIED, RADIUS_EPS_CELLS, disc_offsets
from acslam_env.world.reachability import disc_kernel

RESOLUTIONS_M = (0.05, 0.1, 0.025, 0.03)


def _radii_cells() -> list[float]:
    """Radii [cells] on a fine sweep, on integers and half-integers, on the square roots of
    integers (a cell centre exactly on the circle) and just either side of them."""
    exact = [math.sqrt(k) for k in range(0, 50)] + [k / 2 for k in range(0, 14)]
    near = [r + s for r in exact for s in (-1e-4, -1e-9, 1e-9, 1e-4)]
    return sorted({*np.arange(0.0, 6.0, 0.01).tolist(), *exact, *(r for r in near if r >= 0)})


def _radii_m() -> list[tuple[float, float]]:
    """(radius [m], resolution [m]) pairs: round radii in metres, and radii that are cells
    exactly or nearly (the float divisions of real settings)."""
    pairs = []
    for res in RESOLUTIONS_M:
        pairs += [(r, res) for r in np.round(np.arange(0.0, 0.6, 0.005), 3)]
        pairs += [(r * res, res) for r in _radii_cells()[::7]]
    return pairs


def _square(g: int) -> tuple[np.ndarray, np.ndarray]:
    d = np.arange(-g, g + 1)
    return np.meshgrid(d, d, indexing="ij")


def test_small_radii_by_hand():
    plus = [[-1, 0], [0, -1], [0, 0], [0, 1], [1, 0]]
    assert disc_offsets(1.0).tolist() == plus  # centres at distance 1 count ...
    assert disc_offsets(1.0, strict=True).tolist() == [[0, 0]]  # ... but not strictly
    assert len(disc_offsets(math.sqrt(2.0))) == 9  # the corners are within sqrt 2 ...
    assert len(disc_offsets(math.sqrt(2.0) - 1e-9)) == 5  # ... and not just short of it
    assert len(disc_offsets(2.0)) == 13
    # In metres: a radius of 0.1 m on a 0.05 m grid is a radius of 2 cells.
    assert np.array_equal(disc_offsets(0.1, cell_size=0.05), disc_offsets(2.0))
    # To the squares: a radius of 0.6 cells reaches the four side neighbours' squares (0.5
    # away), not the diagonal ones (0.707 away).
    assert disc_offsets(0.6, to_square=True, strict=True).tolist() == plus
    assert len(disc_offsets(0.5, to_square=True, strict=True, squared_slack=-1e-9)) == 1
    assert disc_offsets(0.0).tolist() == [[0, 0]]
    assert len(disc_offsets(0.0, to_square=True, strict=True)) == 0


@pytest.mark.parametrize("g", range(0, 9))
def test_goal_disc_rule(g):
    """planning.paths' goal disc: dr² + dc² <= g², for an integer radius g [cells]."""
    dr, dc = _square(g)
    keep = dr**2 + dc**2 <= g * g
    by_hand = np.stack([dr[keep], dc[keep]], axis=1).astype(np.int64)
    shared = disc_offsets(g)
    assert shared.dtype == by_hand.dtype and np.array_equal(shared, by_hand)


def test_inflation_rule():
    """planning.costmap.inflation_offsets: float32 centre distances <= the radius plus the
    tolerance (the cost map's rule), with no box cut. Cutting the disc to a box of
    floor(radius + tolerance) in float64 differs only where the radius plus the tolerance lies
    within float32 rounding below an integer n: there the cost map blocks the cells at distance
    n and the box-cut offsets leave them out. The sweep reaches that case."""
    differed = 0
    for radius_m, res in _radii_m():
        radius_cells = radius_m / res
        g = int(np.floor(radius_cells + RADIUS_EPS_CELLS))
        dr, dc = _square(g + 1)
        dist_cells = np.sqrt((dr**2 + dc**2).astype(np.float64)).astype(np.float32)
        keep = dist_cells <= np.float32(radius_cells + RADIUS_EPS_CELLS)
        in_box = (np.abs(dr) <= g) & (np.abs(dc) <= g)
        box_cut = np.stack([dr[keep & in_box], dc[keep & in_box]], axis=1).astype(np.int64)
        shared = inflation_offsets(float(radius_m), float(res))
        assert not shared.flags.writeable
        assert np.array_equal(shared, np.stack([dr[keep], dc[keep]], axis=1)), (radius_m, res)
        if not np.array_equal(shared, box_cut):
            differed += 1
            assert np.floor(np.float32(radius_cells + RADIUS_EPS_CELLS)) == g + 1, (radius_m, res)
    assert differed  # the sweep reaches that case


def test_inflation_offsets_agree_with_the_cost_map_at_a_rounding_radius():
    """Where the radius plus the tolerance rounds up to 2 cells in float32, the cost map blocks
    the cells 2 cells from an obstacle: so does ``path_meets_inflation``."""
    res = 0.03
    radius_m = (2.0 - RADIUS_EPS_CELLS) * res
    assert np.floor(radius_m / res + RADIUS_EPS_CELLS) == 1.0
    obstacle = np.zeros((9, 9), dtype=bool)
    obstacle[4, 4] = True
    cells = np.where(obstacle, OCCUPIED, FREE).astype(np.int8)
    cost = traversal_cost(cells, radius_m, res)
    path = np.array([[4, 6]])  # 2 cells from the obstacle
    assert path_is_blocked(cost, path)
    assert path_meets_inflation(obstacle, path, radius_m, res)


def test_unknown_fraction_rule():
    """frontiers.filter's disc of PER_UNK / RAD: d² res² <= radius², in metres."""
    for radius_m, res in _radii_m():
        r = int(np.ceil(radius_m / res))
        dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
        disc = (dx**2 + dy**2) * res**2 <= radius_m**2
        by_hand = np.stack([dy[disc], dx[disc]], axis=1)
        shared = disc_offsets(radius_m, cell_size=res)
        assert shared.dtype == by_hand.dtype and np.array_equal(shared, by_hand), (radius_m, res)


def test_inscribed_rule():
    """frontiers.filter's unknown area and costmap value: dr² + dc² <= (radius + tolerance)²
    [cells]."""
    for radius_m, res in _radii_m():
        radius_cells = radius_m / res
        g = int(np.floor(radius_cells + RADIUS_EPS_CELLS))
        dy, dx = np.mgrid[-g : g + 1, -g : g + 1]
        disc = dx**2 + dy**2 <= (radius_cells + RADIUS_EPS_CELLS) ** 2
        by_hand = np.stack([dy[disc], dx[disc]], axis=1)
        shared = disc_offsets(radius_m / res + RADIUS_EPS_CELLS)
        assert shared.dtype == by_hand.dtype and np.array_equal(shared, by_hand), (radius_m, res)


def test_footprint_kernel_rule():
    """world.reachability.disc_kernel: the cells whose square comes strictly closer than the
    radius (less a squared slack of 1e-9) to the middle cell's centre, and the middle cell."""
    for radius_m, res in _radii_m():
        k = math.ceil(radius_m / res + 0.5)
        offsets = np.arange(-k, k + 1, dtype=np.float64)
        gap = np.maximum(np.abs(offsets) - 0.5, 0.0)
        dist2 = gap[:, None] ** 2 + gap[None, :] ** 2
        r_cells = radius_m / res
        by_hand = dist2 < r_cells**2 - 1e-9
        by_hand[k, k] = True
        shared = disc_kernel(radius_m, res)
        assert shared.dtype == np.uint8, (radius_m, res)
        assert np.array_equal(shared, by_hand.astype(np.uint8)), (radius_m, res)


def test_float32_distances_take_no_slack():
    with pytest.raises(ValueError, match="squared_slack"):
        disc_offsets(2.0, float32=True, squared_slack=1e-9)
