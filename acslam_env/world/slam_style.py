"""Floor plans drawn as a SLAM system draws them: ragged walls and unknown speckle.

Public real maps (``aws_hospital``, ``willow_garage``) were made by SLAM: their walls are ragged,
a cell or two thick here and three there, partly the edge between free and unknown, and their free
space is dotted with cells no scan reached. A procedural plan (:mod:`acslam_env.world.floorplan`)
has straight walls of one thickness, so distances to its walls take few values and many paths tie
exactly; a SLAM-made map has distances of every value, which is where planning ties break on the
last bits of a float. :func:`slam_style` turns a clean plan into such a map, to test on maps like
the real ones without shipping more of them.

Every random draw comes from one ``np.random.default_rng(seed)``, and every step is integer or
boolean arithmetic: the same arguments give the same grid on any machine.
"""

from __future__ import annotations

import numpy as np

from acslam_env.errors import ConfigError
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

__all__ = ["slam_style"]


def _neighbours_any(mask: np.ndarray) -> np.ndarray:
    """Cells with an 8-neighbour in ``mask`` (the grid's edge has none beyond it)."""
    padded = np.pad(mask, 1)
    out = np.zeros_like(mask)
    H, W = mask.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                out |= padded[1 + dr : 1 + dr + H, 1 + dc : 1 + dc + W]
    return out


def slam_style(
    grid: OccupancyGrid,
    seed: int,
    *,
    ragged_cells: int = 2,
    wall_growth: float = 0.4,
    speckle: float = 3e-4,
) -> OccupancyGrid:
    """``grid`` as a SLAM-made map: walls grown raggedly, free space dotted with unknown cells.

    Walls grow into the free space one cell layer at a time, ``ragged_cells`` times: each free
    cell touching a wall (8-neighbourhood) becomes ``UNKNOWN`` with probability
    ``wall_growth``, so walls end up 0 to ``ragged_cells`` cells thicker, varying cell by cell
    (and diagonal edges appear everywhere). Then each free cell becomes ``UNKNOWN`` with
    probability ``speckle`` (the cells no scan reached). Walls never shrink, so the plan's rooms
    stay closed: the free space only loses cells.

    A map_server ground truth reads ``UNKNOWN`` as a wall (:func:`acslam_env.world.load_map`), as
    real SLAM-made maps read; :func:`acslam_env.world.map_loader.save_map` writes it as grey 205.

    Args:
        grid: the clean plan (FREE / OCCUPIED), e.g. from :func:`generate_floorplan`.
        seed: seed (>= 0) of the one generator every draw comes from.
        ragged_cells: how many layers walls may grow by [cells], >= 0.
        wall_growth: probability [-] in [0, 1] that a free cell touching a wall joins it, per
            layer.
        speckle: probability [-] in [0, 1] that a free cell is left unknown.

    Returns:
        A FREE / OCCUPIED / UNKNOWN grid of the same shape, resolution and origin.

    Raises:
        ConfigError: a setting is out of range.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if isinstance(ragged_cells, bool) or int(ragged_cells) != ragged_cells or ragged_cells < 0:
        raise ConfigError(f"ragged_cells must be an integer >= 0 [cells], got {ragged_cells!r}")
    for name, p in (("wall_growth", wall_growth), ("speckle", speckle)):
        if not 0.0 <= p <= 1.0:
            raise ConfigError(f"{name} must be a probability in [0, 1], got {p!r}")
    rng = np.random.default_rng(seed)
    cells = grid.cells.copy()
    for _ in range(int(ragged_cells)):
        touching = _neighbours_any(cells != FREE) & (cells == FREE)
        cells[touching & (rng.random(cells.shape) < wall_growth)] = UNKNOWN
    free = cells == FREE
    cells[free & (rng.random(cells.shape) < speckle)] = UNKNOWN
    cells[(cells != FREE) & (cells != UNKNOWN)] = OCCUPIED
    return OccupancyGrid(cells, grid.resolution_m, grid.origin_xy_m)
