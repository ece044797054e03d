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

Written in NumPy (scikit-learn is not a dependency); all seeds move at once.
"""

from __future__ import annotations

import numpy as np

from acslam_env.errors import ConfigError

__all__ = ["mean_shift"]

_STOP_SHIFT = 1e-3  # a seed has converged when it moves no more than this times the bandwidth


def mean_shift(points: np.ndarray, bandwidth: float,
               max_iter: int = 300) -> tuple[np.ndarray, np.ndarray]:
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
    seeds = x.copy()
    active = np.ones(len(seeds), dtype=bool)
    for _ in range(max_iter):
        if not active.any():
            break
        y = seeds[active]
        within = ((y[:, None, :] - x[None]) ** 2).sum(axis=-1) <= h2  # (S, N)
        # A seed always has its own data point within h at the start; a seed could in principle
        # drift away from every point (not with the flat kernel's means), so it stays then.
        count = within.sum(axis=1)
        moved = np.where(count[:, None] > 0, (within @ x) / np.maximum(count, 1)[:, None], y)
        shift = np.sqrt(((moved - y) ** 2).sum(axis=1))
        seeds[active] = moved
        still = shift > _STOP_SHIFT * bandwidth
        active[np.flatnonzero(active)[~still]] = False
    intensity = (((seeds[:, None, :] - x[None]) ** 2).sum(axis=-1) <= h2).sum(axis=1)
    # Largest intensity first, ties by the coordinates, largest first (scikit-learn's order).
    order = np.lexsort((*(-seeds[:, d] for d in range(seeds.shape[1] - 1, -1, -1)), -intensity))
    centres: list[np.ndarray] = []
    for k in order:
        if centres and (((np.asarray(centres) - seeds[k]) ** 2).sum(axis=1) <= h2).any():
            continue
        centres.append(seeds[k])
    c = np.asarray(centres)
    labels = ((x[:, None, :] - c[None]) ** 2).sum(axis=-1).argmin(axis=1)
    return c, labels.astype(np.int64)
