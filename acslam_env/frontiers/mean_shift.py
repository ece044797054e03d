"""Mean shift clustering with a flat kernel, as Placed's filter node clusters frontier points.

D. Comaniciu and P. Meer, "Mean Shift: A Robust Approach Toward Feature Space Analysis",
IEEE TPAMI 24(5), 2002. With the flat (uniform) kernel of bandwidth h, one mean shift step
moves a point y to the mean of the data points within h of it,

    y <- mean{ x_i : ||x_i - y|| <= h },

and the iteration from any start converges to a mode of the kernel density estimate (their
Theorem 1). Placed's filter (``filter.py`` of JulioPlaced/active_graph_slam) runs scikit-learn's
``MeanShift(bandwidth=1.5)`` on the frontier points and keeps the cluster centres; the steps
here follow scikit-learn's implementation (no bin seeding):

1. Every data point is a seed; each seed is shifted until it moves by no more than
   ``1e-3 * h`` (or after ``max_iter`` steps).
2. A converged seed's *intensity* is the number of data points within h of it.
3. The converged seeds, by intensity (largest first; ties by their coordinates, largest first),
   are kept unless within h of a centre already kept: the cluster centres.
4. Each data point's label is its nearest centre.

Written without scikit-learn (not a dependency): the seeds' shifts in one compiled loop (each
seed's sum over the data points in their order, so the result does not depend on BLAS or on the
thread count), the centre selection in NumPy.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from acslam_env.errors import ConfigError

__all__ = ["mean_shift"]

_STOP_SHIFT = 1e-3  # a seed has converged when it moves no more than this times the bandwidth


def mean_shift(
    points: np.ndarray, bandwidth: float, max_iter: int = 300
) -> tuple[np.ndarray, np.ndarray]:
    """Cluster centres of ``points`` by flat-kernel mean shift, and each point's cluster.

    Args:
        points: (N, D) data points (here frontier points [m]).
        bandwidth: the kernel's radius h (same unit as ``points``), > 0.
        max_iter: most mean shift steps per seed.

    Returns:
        ``(centres, labels)``: (C, D) float64 cluster centres, by intensity (most points within
        ``bandwidth`` first), and (N,) int64 the index of each point's nearest centre. (0, D) and
        (0,) for no points; one point is its own centre.
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"points must be an (N, D) array, got shape {x.shape}")
    if not bandwidth > 0:
        raise ConfigError(f"bandwidth must be > 0, got {bandwidth}")
    if len(x) == 0:
        return np.empty((0, x.shape[1])), np.empty(0, dtype=np.int64)
    h2 = bandwidth * bandwidth
    seeds = _shift_seeds(np.ascontiguousarray(x), h2, _STOP_SHIFT * bandwidth, int(max_iter))
    intensity = _counts_within(seeds, x, h2)
    # Largest intensity first, ties by the coordinates, largest first (scikit-learn's order).
    order = np.lexsort((*(-seeds[:, d] for d in range(seeds.shape[1] - 1, -1, -1)), -intensity))
    c = seeds[_first_apart(seeds, order, h2)]
    labels = ((x[:, None, :] - c[None]) ** 2).sum(axis=-1).argmin(axis=1)
    return c, labels.astype(np.int64)


@njit(cache=True)
def _shift_seeds(x, h2, stop, max_iter):  # pragma: no cover - compiled
    """Every data point as a seed, each shifted to the mean of the points within sqrt(h2) of it
    until it moves by no more than ``stop`` or after ``max_iter`` steps. A seed with no point
    within reach (not possible with the flat kernel's means, which stay near their points)
    stays where it is."""
    n, dims = x.shape
    seeds = x.copy()
    total = np.empty(dims)
    for s in range(n):
        y = seeds[s]
        for _ in range(max_iter):
            total[:] = 0.0
            count = 0
            for i in range(n):
                d2 = 0.0
                for d in range(dims):
                    diff = y[d] - x[i, d]
                    d2 += diff * diff
                if d2 <= h2:
                    count += 1
                    for d in range(dims):
                        total[d] += x[i, d]
            if count == 0:
                break
            shift2 = 0.0
            for d in range(dims):
                moved = total[d] / count
                shift2 += (moved - y[d]) ** 2
                y[d] = moved
            if np.sqrt(shift2) <= stop:
                break
    return seeds


@njit(cache=True)
def _counts_within(y, x, h2):  # pragma: no cover - compiled
    """(S,) the number of points of ``x`` within sqrt(h2) of each point of ``y``."""
    counts = np.zeros(len(y), dtype=np.int64)
    for s in range(len(y)):
        for i in range(len(x)):
            d2 = 0.0
            for d in range(x.shape[1]):
                d2 += (y[s, d] - x[i, d]) ** 2
            if d2 <= h2:
                counts[s] += 1
    return counts


@njit(cache=True)
def _first_apart(seeds, order, h2):  # pragma: no cover - compiled
    """The seeds, taken in ``order``, that lie farther than sqrt(h2) from every one kept
    before them: indices into ``seeds``."""
    kept = np.empty(len(order), dtype=np.int64)
    n = 0
    for k in order:
        near = False
        for j in range(n):
            d2 = 0.0
            for d in range(seeds.shape[1]):
                d2 += (seeds[k, d] - seeds[kept[j], d]) ** 2
            if d2 <= h2:
                near = True
                break
        if not near:
            kept[n] = k
            n += 1
    return kept[:n]
