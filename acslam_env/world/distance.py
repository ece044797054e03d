"""Exact Euclidean distance transform of a grid, in integer arithmetic.

Meijster, Roerdink & Hesselink, "A general algorithm for computing distance transforms in linear
time", Mathematical Morphology and its Applications to Image and Signal Processing, 2000: a
column pass (distance to the nearest feature cell in the same column) and a row pass (the lower
envelope of the parabolas ``(x - u)² + g(u)²``), both linear in the number of cells.

Every step is integer arithmetic, so the squared distances are exact, and :func:`distance_cells`
takes one correctly rounded square root of each: the result depends only on the input values,
never on the memory layout of the buffer, the number of threads or the CPU's vector unit.
(``cv2.distanceTransform(DIST_L2, DIST_MASK_PRECISE)`` does not: with one OpenCV thread, as under
``taskset -c 0``, its float32 distances of 6 cells and more are off by up to 1.4e-5 cells, and
which cells are off depends on the alignment of the input buffer; with several threads they are
the correctly rounded ones. Planning costs made from them broke path ties differently.)

Distances are between cell *centres*, in cells: a cell's distance is that from its centre to the
centre of the nearest feature cell (0 on a feature cell).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["distance_cells", "squared_distance_cells"]


@njit(cache=True)
def _squared_edt(feature, limit):  # pragma: no cover - compiled
    """int64 (H, W) ``min(d², limit²)``, d the distance [cells] to the nearest True cell."""
    H, W = feature.shape
    limit2 = np.int64(limit) * limit
    # Column pass: g[r, c] = min(|r - r'|, limit), r' the nearest feature row in column c.
    g = np.empty((H, W), np.int32)
    for c in range(W):
        g[0, c] = 0 if feature[0, c] else limit
    for r in range(1, H):
        for c in range(W):
            above = g[r - 1, c] + 1
            g[r, c] = 0 if feature[r, c] else (above if above < limit else limit)
    for r in range(H - 2, -1, -1):
        for c in range(W):
            below = g[r + 1, c] + 1
            if below < g[r, c]:
                g[r, c] = below
    # Row pass: the lower envelope of the parabolas (x - u)² + g(u)² along each row. A parabola
    # with g(u) >= limit is left out: it is nowhere below limit², so no result below limit²
    # needs it, and every result below limit² is exact.
    out = np.empty((H, W), np.int64)
    s = np.empty(W, np.int64)  # the parabolas of the envelope (their u), left to right
    t = np.empty(W, np.int64)  # the first x each one is lowest from
    for r in range(H):
        row = g[r]
        q = -1
        for u in range(W):
            if row[u] >= limit:
                continue
            gu = np.int64(row[u]) * row[u]
            while q >= 0:
                sq = s[q]
                tq = t[q]
                if (tq - sq) ** 2 + np.int64(row[sq]) * row[sq] <= (tq - u) ** 2 + gu:
                    break
                q -= 1
            if q < 0:
                q = 0
                s[0] = u
                t[0] = 0
            else:
                sq = s[q]
                # 1 + Sep(s_q, u): the first x where parabola u is below parabola s_q.
                w = 1 + (u * u - sq * sq + gu - np.int64(row[sq]) * row[sq]) // (2 * (u - sq))
                if w < W:
                    q += 1
                    s[q] = u
                    t[q] = w
        for x in range(W - 1, -1, -1):
            if q < 0:
                out[r, x] = limit2
                continue
            sq = s[q]
            d2 = (x - sq) ** 2 + np.int64(row[sq]) * row[sq]
            out[r, x] = d2 if d2 < limit2 else limit2
            if x == t[q]:
                q -= 1
    return out


def squared_distance_cells(feature: np.ndarray, limit_cells: int | None = None) -> np.ndarray:
    """Exact squared Euclidean distance [cells²] from each cell to the nearest feature cell.

    Args:
        feature: (H, W) array, truthy on the feature cells (e.g. obstacles).
        limit_cells: distances are wanted only below this [cells], an integer >= 1: every cell at
            that distance or farther reads ``limit_cells²`` (about twice as fast for a small
            limit). Default ``H + W``: no cell of the grid is that far from another.

    Returns:
        int64 (H, W): ``min(d², limit_cells²)``; 0 on feature cells, ``limit_cells²`` everywhere
        when there is none.
    """
    feature = np.asarray(feature)
    if feature.ndim != 2:
        raise ValueError(f"feature must be a 2-D array, got shape {feature.shape}")
    H, W = feature.shape
    limit = H + W if limit_cells is None else limit_cells
    if int(limit) != limit or not 1 <= limit < 2**30:
        raise ValueError(f"limit_cells must be an integer in [1, 2**30), got {limit_cells}")
    return _squared_edt(np.ascontiguousarray(feature, dtype=np.bool_), np.int64(limit))


def distance_cells(feature: np.ndarray) -> np.ndarray:
    """Euclidean distance [cells] from each cell centre to the nearest feature cell centre.

    The square root of :func:`squared_distance_cells`, correctly rounded (IEEE 754), so equal
    inputs give bit-identical outputs on any buffer, thread count or CPU.

    Args:
        feature: (H, W) array, truthy on the feature cells.

    Returns:
        float64 (H, W): 0 on feature cells; ``H + W`` everywhere when there is none.
    """
    return np.sqrt(squared_distance_cells(feature).astype(np.float64))
