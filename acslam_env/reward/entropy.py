"""The multi-robot code's reward variant: D-optimality plus a ray-entropy and a distance term.

Reference: M. F. Ahmed et al., "Efficient Frontier Management for Collaborative Active SLAM",
MFI 2024; its multi-robot code (``MF-Ahmed/aslam_rosbot``, ``thesis_ws/.../controller_graphD.py``
and ``functions.py``: ``compute_entropy``, ``count_digits_before_decimal``), whose reward adds a
ray-entropy term and a distance term to Placed's D-optimality (``acslam_env.reward.chain``).
"""

from __future__ import annotations

import numpy as np

from acslam_env.slam.occupancy import FREE_THRESHOLD, OCC_THRESHOLD
from acslam_env.world.grid import world_to_cell
from acslam_env.world.raycast import segment_cells

__all__ = [
    "DISTANCE_DECAY_PER_M",
    "digits_before_decimal",
    "entropy_variant_reward",
    "mean_ray_entropy",
    "ray_cells",
]

DISTANCE_DECAY_PER_M = 0.6  # the entropy variant's exp(-0.6 d) ("decay_factor") [1/m]


def digits_before_decimal(x: float) -> int:
    """The digits before the decimal point as ``count_digits_before_decimal`` counts them: the
    characters of ``str(x)`` before its ``'.'``, or all of them when there is none.

    So 123.4 -> 3, 0.5 -> 1 (the "0"), 9.99 -> 1, -12.5 -> 3 (the sign counts), and Python's
    scientific notation from 1e16 on gives 1e16 -> 5 ("1e+16") but 1.5e16 -> 1 ("1.5e+16").
    """
    s = str(float(x))
    return s.index(".") if "." in s else len(s)


def entropy_variant_reward(spann: float, mean_entropy: float, distance_m: float) -> float:
    """The multi-robot code's reward R = spann + (1 - H) · 10^digits(spann) + exp(-0.6 d).

    The factor 10^digits (``eta``) lifts the inverse entropy 1 - H in [0, 1] to the order of
    magnitude of spann, so it counts as much as the D-optimality; the last term prefers near
    goals (at most 1).

    Quirk not kept: the public code's ``compute_entropy`` returns d in *cells* of the map
    (0.05 m), so its exp(-0.6 d) is below 1e-5 beyond 1 m; here d is in metres. (Pass d in
    cells to reproduce it.) Its goals more than 350 cells away get -inf; not kept.

    Args:
        spann: the D-optimality reward of the goal (``hallucinated_reward``).
        mean_entropy: H in [0, 1] bits along the ray to the goal (``mean_ray_entropy``).
        distance_m: d >= 0, the Euclidean distance from the robot to the goal [m].
    """
    eta = 10.0 ** digits_before_decimal(spann)
    return float(spann + (1.0 - mean_entropy) * eta + np.exp(-DISTANCE_DECAY_PER_M * distance_m))


# Bresenham's error term after i column and j row steps is (2j + 1)|Δc| - (2i + 1)|Δr|: it steps
# a column exactly when the segment between the two cell centres crosses its next column boundary
# no later than its next row boundary, so its walk is that segment's cell walk, except at a tie
# (the segment passes through a corner), where it steps the column and the cell walk the row.
# Moving the segment by ε, this shift [cells], along its column direction brings every column
# crossing ε / |Δc| earlier in t; distinct crossings are at least 1 / (2 |Δc| |Δr|) apart, so
# only the ties change order while |Δr| < 1 / (2 ε) = 500 000 cells (rounding is ~1e-13).
_COLUMN_FIRST_SHIFT = 1e-6


def ray_cells(from_rc: tuple[int, int], to_rc: tuple[int, int]) -> np.ndarray:
    """The cells of the public code's ``ray_tracing``: a 4-connected walk of 1 + |Δc| + |Δr|
    cells from ``from_rc`` to ``to_rc``, both included, each step along x (columns) while its
    error term is >= 0, else along y.

    That is Bresenham's walk: the cells the segment between the two cells' centres crosses, with
    the column step first where it passes exactly through a corner; computed as the cell walk
    (:func:`acslam_env.world.raycast.segment_cells`) of that segment moved by
    ``_COLUMN_FIRST_SHIFT`` along its columns.

    Returns:
        int64 (1 + |Δr| + |Δc|, 2) (row, col) cells.
    """
    r0, c0 = (int(v) for v in from_rc)
    r1, c1 = (int(v) for v in to_rc)
    shift = _COLUMN_FIRST_SHIFT if c1 > c0 else -_COLUMN_FIRST_SHIFT
    return segment_cells((c0 + 0.5 + shift, r0 + 0.5), (c1 + 0.5 + shift, r1 + 0.5))


_CELL_MODELS = ("logodds", "public_code")


def mean_ray_entropy(
    logodds: np.ndarray,
    resolution_m: float,
    origin_xy_m: tuple[float, float],
    from_xy_m: np.ndarray,
    to_xy_m: np.ndarray,
    cell_model: str = "logodds",
) -> float:
    """Mean binary entropy H [bits] of the map's cells on the straight ray between two points.

    H_cell = -p log2 p - (1 - p) log2 (1 - p), p = 1 - 1 / (1 + exp(l)) the occupancy probability
    of the cell's log-odds l (0 log 0 = 0): 1 bit for an unknown cell (l = 0), about 0.058 bits
    for a cell at the ±5 clamp. As the public ``compute_entropy``: base-2 logs, the cells of
    ``ray_cells`` between the points' cells (both ends included), the plain mean over them.
    Cells outside the grid count as unknown (l = 0) (the public code reads them as occupied), and
    points map to cells by flooring (the public code truncates toward zero).

    Quirk, optional: the public code does not use the map's probabilities; it gives an unknown
    cell p = 0.1 (H = 0.469) and a free or occupied cell p = 0.45 (H = 0.993), so its 1 - H
    favours rays through *unknown* space, where the log-odds entropy favours rays through known
    space. ``cell_model="public_code"`` reproduces it (cells classified by the map's
    thresholds).

    Args:
        logodds: (H, W) the map's log-odds, row = y, row 0 the lowest y.
        resolution_m: cell side [m].
        origin_xy_m: lower-left corner of cell (0, 0) in the map's frame [m].
        from_xy_m, to_xy_m: (2,) the ray's ends in the map's frame [m] (robot, goal).
        cell_model: ``"logodds"`` or ``"public_code"``.
    """
    if cell_model not in _CELL_MODELS:
        raise ValueError(f"cell_model is {cell_model!r}; allowed: {', '.join(_CELL_MODELS)}")
    grid = np.asarray(logodds)
    a = world_to_cell(np.asarray(from_xy_m, dtype=np.float64).reshape(2), resolution_m, origin_xy_m)
    b = world_to_cell(np.asarray(to_xy_m, dtype=np.float64).reshape(2), resolution_m, origin_xy_m)
    cells = ray_cells((a[0], a[1]), (b[0], b[1]))
    rows, cols = grid.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < rows) & (cells[:, 1] >= 0) & (cells[:, 1] < cols)
    log_odds = np.zeros(len(cells))
    log_odds[inside] = grid[cells[inside, 0], cells[inside, 1]]
    if cell_model == "public_code":
        known = (log_odds < FREE_THRESHOLD) | (log_odds > OCC_THRESHOLD)
        p = np.where(known, 0.45, 0.1)
    else:
        p = 1.0 - 1.0 / (1.0 + np.exp(log_odds))
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(p > 0, p * np.log2(p), 0.0) + np.where(p < 1, (1 - p) * np.log2(1 - p), 0.0))
    return float(h.mean())
