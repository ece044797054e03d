"""Sparse solvers of the damped normal equations (H + λ I) Δx = rhs of a pose graph.

Each is made once per ``PoseGraph.optimize`` call from the pattern of H (its structure is the
graph's) and then solves at every Levenberg-Marquardt iteration; ``solve`` returns None where
the damped matrix is not numerically positive definite (the optimiser then raises λ).
``LINEAR_SOLVERS`` names them for the ``pose_graph_solver`` setting.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit
from scipy.sparse.csgraph import reverse_cuthill_mckee

from acslam_env.slam.normal_equations import SystemPattern


def solve_spd(M: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray | None:
    """x with M x = rhs for a symmetric positive definite sparse M; None if that fails.

    scipy has no sparse Cholesky, so SuperLU is told what it may assume: symmetric mode, a
    minimum-degree ordering of Mᵀ+M (on the 2000-node benchmark it leaves about half the fill-in
    of the default COLAMD), and no pivoting off the diagonal, which an SPD matrix never needs.
    """
    try:
        lu = spla.splu(
            M.tocsc(),
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )
    except RuntimeError:  # "Factor is exactly singular": the caller raises λ and retries
        return None
    x = lu.solve(rhs)
    return x if np.isfinite(x).all() else None


class SuperLU:
    """SciPy's SuperLU on H + λ I as SciPy's sparse sum makes it (``solve_spd``): a fresh
    ordering and factorisation at every iteration."""

    def __init__(self, pattern: SystemPattern) -> None:
        self.pattern = pattern

    def solve(self, h_data: np.ndarray, lam: float, rhs: np.ndarray) -> np.ndarray | None:
        return solve_spd(self.pattern.damped(h_data, lam), rhs)


class LDLT:
    """Sparse LDLᵀ of H + λ I in compiled code, its ordering and symbolic analysis done once
    per call.

    The up-looking algorithm of T. A. Davis, "Algorithm 849: A concise sparse Cholesky
    factorization package", ACM TOMS 31(4), 2005 (LDL; QDLDL is the same): the elimination
    tree and the column counts of L come from H's structure alone, so every iteration does the
    numeric factorisation only. The ordering is the reverse Cuthill-McKee one of the graph's
    nodes (SciPy's csgraph, each node's 3 unknowns kept together): a chain with closures is a
    band with a few long links, and RCM keeps its profile, so its fill, small (on an episode's
    graphs it beats the node order 2.7x and SuperLU's MMD order 1.1x). Sequential and
    pivot-free, so two solves of one system give the same bits.
    """

    def __init__(self, pattern: SystemPattern) -> None:
        n = pattern.size // 3
        node_graph = sp.csr_matrix(
            (np.ones(len(pattern.indices)), (pattern.indices // 3, pattern.column // 3)),
            shape=(n, n),
        )
        nodes = reverse_cuthill_mckee(node_graph, symmetric_mode=True)
        self.perm = (3 * nodes[:, None].astype(np.int64) + np.arange(3)).ravel()  # new <- old
        inverse = np.empty_like(self.perm)
        inverse[self.perm] = np.arange(len(self.perm))
        rows, cols = inverse[pattern.indices], inverse[pattern.column]
        upper = np.flatnonzero(rows <= cols)  # H is symmetric: the permuted upper triangle
        upper = upper[np.lexsort((rows[upper], cols[upper]))]  # by column, rows sorted
        self.gather = upper  # H's data -> the permuted upper triangle's
        self.size = pattern.size
        self.ap = np.zeros(self.size + 1, dtype=np.int64)
        np.cumsum(np.bincount(cols[upper], minlength=self.size), out=self.ap[1:])
        self.ai = rows[upper].astype(np.int64)
        self.diagonal = self.ap[1:] - 1  # the diagonal closes each column
        self.parent, self.lp = _ldl_symbolic(self.size, self.ap, self.ai)

    def solve(self, h_data: np.ndarray, lam: float, rhs: np.ndarray) -> np.ndarray | None:
        ax = h_data[self.gather]
        ax[self.diagonal] += lam
        permuted, ok = _ldl_solve(
            self.size, self.ap, self.ai, ax, self.parent, self.lp, rhs[self.perm]
        )
        if not ok:
            return None
        x = np.empty_like(rhs)
        x[self.perm] = permuted
        return x if np.isfinite(x).all() else None


LINEAR_SOLVERS: dict[str, type[SuperLU] | type[LDLT]] = {"superlu": SuperLU, "ldlt": LDLT}
POSE_GRAPH_SOLVERS = tuple(LINEAR_SOLVERS)


@njit(cache=True)
def _ldl_symbolic(n, ap, ai):  # pragma: no cover - compiled
    """The elimination tree (``parent``, -1 at a root) and L's column pointers (``lp``) of the
    symmetric matrix whose upper triangle is (ap, ai) by column (Davis's ``ldl_symbolic``)."""
    parent = np.full(n, -1, dtype=np.int64)
    flag = np.empty(n, dtype=np.int64)
    lnz = np.zeros(n, dtype=np.int64)
    for k in range(n):
        flag[k] = k
        for p in range(ap[k], ap[k + 1]):
            i = ai[p]
            while i < k and flag[i] != k:  # walk from i up the tree to k
                if parent[i] == -1:
                    parent[i] = k
                lnz[i] += 1
                flag[i] = k
                i = parent[i]
    lp = np.zeros(n + 1, dtype=np.int64)
    for k in range(n):
        lp[k + 1] = lp[k] + lnz[k]
    return parent, lp


@njit(cache=True)
def _ldl_solve(n, ap, ai, ax, parent, lp, rhs):  # pragma: no cover - compiled
    """x with A x = rhs by A = L D Lᵀ (Davis's ``ldl_numeric``, then the three triangular
    solves); ok is False where a pivot D_kk is not positive (A not positive definite)."""
    li = np.empty(lp[n], dtype=np.int64)
    lx = np.empty(lp[n])
    d = np.empty(n)
    y = np.zeros(n)
    pattern = np.empty(n, dtype=np.int64)
    flag = np.empty(n, dtype=np.int64)
    lnz = np.zeros(n, dtype=np.int64)
    x = np.empty(n)
    for k in range(n):
        # The nonzero pattern of row k of L: the tree walks from A's column k, in top order.
        top = n
        flag[k] = k
        for p in range(ap[k], ap[k + 1]):
            i = ai[p]
            y[i] += ax[p]
            length = 0
            while flag[i] != k:
                pattern[length] = i
                length += 1
                flag[i] = k
                i = parent[i]
            while length > 0:
                top -= 1
                length -= 1
                pattern[top] = pattern[length]
        d[k] = y[k]
        y[k] = 0.0
        for t in range(top, n):
            i = pattern[t]
            yi = y[i]
            y[i] = 0.0
            end = lp[i] + lnz[i]
            for p in range(lp[i], end):
                y[li[p]] -= lx[p] * yi
            l_ki = yi / d[i]
            d[k] -= l_ki * yi
            li[end] = k
            lx[end] = l_ki
            lnz[i] += 1
        if not d[k] > 0.0:
            return x, False
    x[:] = rhs
    for j in range(n):  # L z = rhs
        for p in range(lp[j], lp[j + 1]):
            x[li[p]] -= lx[p] * x[j]
    for j in range(n):  # D w = z
        x[j] /= d[j]
    for j in range(n - 1, -1, -1):  # Lᵀ x = w
        for p in range(lp[j], lp[j + 1]):
            x[j] -= lx[p] * x[li[p]]
    return x, True
