"""The linearised pose-graph problem: edge errors, χ², Jacobians and the normal equations H Δx = -b.

Grisetti, Kümmerle, Stachniss, Burgard, "A Tutorial on Graph-Based SLAM" (2010), Eqs. 28-35:
for every edge <i, j> the error e_ij = t2v(Z_ij⁻¹ (X_i⁻¹ X_j)), its Jacobians A_ij, B_ij, and the
four 3x3 blocks it adds to H (node 0, the gauge, removed), in compiled code. ``SystemPattern``
holds where those blocks go (the graph's structure), so each Levenberg-Marquardt iteration of
``acslam_env.slam.pose_graph`` only fills in values.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

#
# The kernels below do, edge by edge, the same IEEE operations in the same order as the NumPy
# expressions they replaced (the golden replay relies on it, tests/test_pose_graph.py checks the
# bits): ``geometry.relative`` for the errors, ``np.einsum("ek,ekl,el->")`` for χ², the stacked
# ``@`` of 3x3 blocks (OpenBLAS's dgemm: a fused multiply-add chain over k = 0, 1, 2) for the
# blocks of H, and ``np.bincount``'s left-to-right sums for the scatter into H and b.

_TWO_PI = 2.0 * math.pi
# np.einsum reduces through a buffer of 8192 elements: χ²'s 9 terms per edge are summed in
# partial sums of 910 edges (8190 terms), each added to the total.
_CHI2_EDGES_PER_PARTIAL_SUM = 910


@intrinsic
def _fma(typingctx, a, b, c):  # pragma: no cover - compiled
    """a·b + c with one rounding (LLVM's llvm.fma: the FMA instruction where the CPU has one)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fn = builder.module.declare_intrinsic(
            "llvm.fma", [double], ir.FunctionType(double, [double, double, double])
        )
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True)
def _wrap(angle_rad):  # pragma: no cover - compiled
    """``geometry.wrap_angle`` of one float (numba's float ``%`` is Python's and NumPy's)."""
    return (angle_rad + math.pi) % _TWO_PI - math.pi


@njit(cache=True)
def _errors_kernel(poses, ei, ej, ez):  # pragma: no cover - compiled
    """e_ij = t2v(Z_ij⁻¹ (X_i⁻¹ X_j)) as ``relative(ez, relative(poses[ei], poses[ej]))``."""
    out = np.empty((len(ei), 3))
    for k in range(len(ei)):
        i, j = ei[k], ej[k]
        # ⊖x_i, then ⊕ x_j (geometry.inverse, geometry.compose).
        c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        a0 = -c * poses[i, 0] - s * poses[i, 1]
        a1 = s * poses[i, 0] - c * poses[i, 1]
        a2 = _wrap(-poses[i, 2])
        c, s = math.cos(a2), math.sin(a2)
        r0 = a0 + c * poses[j, 0] - s * poses[j, 1]
        r1 = a1 + s * poses[j, 0] + c * poses[j, 1]
        r2 = _wrap(a2 + poses[j, 2])
        # ⊖z_ij, then ⊕ the relative pose.
        c, s = math.cos(ez[k, 2]), math.sin(ez[k, 2])
        z0 = -c * ez[k, 0] - s * ez[k, 1]
        z1 = s * ez[k, 0] - c * ez[k, 1]
        z2 = _wrap(-ez[k, 2])
        c, s = math.cos(z2), math.sin(z2)
        out[k, 0] = z0 + c * r0 - s * r1
        out[k, 1] = z1 + s * r0 + c * r1
        out[k, 2] = _wrap(z2 + r2)
    return out


@njit(cache=True)
def _chi2_kernel(errors, info):  # pragma: no cover - compiled
    """Σ e_ijᵀ Ω_ij e_ij, summed as ``np.einsum("ek,ekl,el->")`` sums it."""
    total = 0.0
    partial = 0.0
    for k in range(len(errors)):
        for r in range(3):
            for c in range(3):
                partial = errors[k, r] * info[k, r, c] * errors[k, c] + partial
        if (k + 1) % _CHI2_EDGES_PER_PARTIAL_SUM == 0:
            total = partial + total
            partial = 0.0
    return partial + total


@njit(cache=True)
def _matmul3(a, b, transpose_a):  # pragma: no cover - compiled
    """a @ b (or aᵀ @ b) of 3x3 matrices, each entry an FMA chain over k = 0, 1, 2."""
    out = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            if transpose_a:
                acc = a[0, r] * b[0, c]
                acc = _fma(a[1, r], b[1, c], acc)
                acc = _fma(a[2, r], b[2, c], acc)
            else:
                acc = a[r, 0] * b[0, c]
                acc = _fma(a[r, 1], b[1, c], acc)
                acc = _fma(a[r, 2], b[2, c], acc)
            out[r, c] = acc
    return out


@njit(cache=True)
def _system_kernel(poses, ei, ej, ez, info, source, slot, nnz, size):  # pragma: no cover
    """H's data (in ``SystemPattern``'s layout) and b, as ``linear_system`` defines them."""
    num_edges = len(ei)
    errors = _errors_kernel(poses, ei, ej, ez)
    blocks = np.empty((num_edges, 4, 3, 3))  # ii, ij, ji, jj
    g = np.empty((2, num_edges, 3))  # A_ijᵀ Ω e_ij and B_ijᵀ Ω e_ij
    a = np.empty((3, 3))
    b = np.zeros((3, 3))
    for k in range(num_edges):
        xi, xj = poses[ei[k]], poses[ej[k]]
        ci, si = math.cos(xi[2]), math.sin(xi[2])
        cz, sz = math.cos(ez[k, 2]), math.sin(ez[k, 2])
        cs, ss = ci * cz - si * sz, si * cz + ci * sz
        dx, dy = xj[0] - xi[0], xj[1] - xi[1]
        # B and A = -B with its last column replaced, signed zeros included (jacobians).
        b[0, 0], b[0, 1], b[1, 0], b[1, 1], b[2, 2] = cs, ss, -ss, cs, 1.0
        for r in range(3):
            for c in range(3):
                a[r, c] = -b[r, c]
        a[0, 2] = -ss * dx + cs * dy
        a[1, 2] = -cs * dx - ss * dy
        omega_a = _matmul3(info[k], a, False)
        omega_b = _matmul3(info[k], b, False)
        blocks[k, 0] = _matmul3(a, omega_a, True)
        blocks[k, 1] = _matmul3(a, omega_b, True)
        blocks[k, 2] = _matmul3(b, omega_a, True)
        blocks[k, 3] = _matmul3(b, omega_b, True)
        for r in range(3):
            g[0, k, r] = omega_a[0, r] * errors[k, 0]
            g[0, k, r] = omega_a[1, r] * errors[k, 1] + g[0, k, r]
            g[0, k, r] = omega_a[2, r] * errors[k, 2] + g[0, k, r]
            g[1, k, r] = omega_b[0, r] * errors[k, 0]
            g[1, k, r] = omega_b[1, r] * errors[k, 1] + g[1, k, r]
            g[1, k, r] = omega_b[2, r] * errors[k, 2] + g[1, k, r]
    flat = blocks.ravel()
    data = np.zeros(nnz)
    for t in range(len(source)):
        data[slot[t]] += flat[source[t]]
    rhs = np.zeros(size)
    for side in range(2):  # all b_i terms, then all b_j terms
        nodes = ei if side == 0 else ej
        for k in range(num_edges):
            if nodes[k] > 0:  # node 0, the gauge, has no unknowns
                for r in range(3):
                    rhs[3 * (nodes[k] - 1) + r] += g[side, k, r]
    return data, rhs


def edge_errors(poses: np.ndarray, ei: np.ndarray, ej: np.ndarray, ez: np.ndarray) -> np.ndarray:
    """e_ij = t2v(Z_ij⁻¹ (X_i⁻¹ X_j)), shape (E, 3); the angle wrapped to [-π, π)."""
    return _errors_kernel(poses, ei, ej, ez)


def chi2_of(errors: np.ndarray, info: np.ndarray) -> float:
    """Σ e_ijᵀ Ω_ij e_ij."""
    return float(_chi2_kernel(errors, info))


def jacobians(
    poses: np.ndarray, ei: np.ndarray, ej: np.ndarray, ez: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A_ij = ∂e_ij/∂x_i and B_ij = ∂e_ij/∂x_j, each (E, 3, 3) (Grisetti et al., Eq. 32-33).

    With e_ij = [R_ijᵀ (R_iᵀ (t_j - t_i) - t_ij);  θ_j - θ_i - θ_ij]:

        A_ij = [[-R_ijᵀ R_iᵀ,  R_ijᵀ (∂R_iᵀ/∂θ_i) (t_j - t_i)],     B_ij = [[R_ijᵀ R_iᵀ, 0],
                [ 0,            -1                          ]]              [0,           1]]

    (NumPy's version of what ``_system_kernel`` computes per edge; the tests' reference.)
    """
    xi, xj = poses[ei], poses[ej]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(ez[:, 2]), np.sin(ez[:, 2])
    # R_ijᵀ R_iᵀ = R(θ_i + θ_ij)ᵀ: one rotation by the sum of the angles.
    cs, ss = ci * cz - si * sz, si * cz + ci * sz
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    # R_ijᵀ ∂R_iᵀ/∂θ_i (t_j - t_i) = ∂R(θ_i + θ_ij)ᵀ/∂θ_i (t_j - t_i).
    d0 = -ss * dx + cs * dy
    d1 = -cs * dx - ss * dy
    E = len(ei)
    B = np.zeros((E, 3, 3))
    B[:, 0, 0], B[:, 0, 1] = cs, ss
    B[:, 1, 0], B[:, 1, 1] = -ss, cs
    B[:, 2, 2] = 1.0
    A = -B
    A[:, 0, 2], A[:, 1, 2] = d0, d1
    return A, B


class SystemPattern:
    """Where the Jacobian blocks of a graph's edges go in H (node 0, the gauge, removed).

    H is what SciPy's COO -> CSC conversion makes of the four 3x3 blocks of every edge as one
    triplet list: a stable counting sort by column, a sort of each column's rows
    (``csr_sort_indices``), then a left-to-right sum of each run of equal rows. That work
    depends on the graph's structure only, so it is done here once, on tags (the triplets'
    positions as values): ``source`` is the entry of the (E, 4, 3, 3) blocks at each position
    of the sorted, unsummed CSC data, ``slot`` the entry of H's data it is added to. Adding the
    values in that order (one pass, left to right, as ``np.bincount`` did) gives H bit for bit
    as the conversion would, without sorting at every Levenberg-Marquardt iteration. ``diagonal``
    is the position of each diagonal entry in H's data (the damping adds λ there); a column
    without one (a node no edge touches) gets a stored zero, as ``H + λ I`` would add it.
    """

    def __init__(self, ei: np.ndarray, ej: np.ndarray, num_nodes: int) -> None:
        n = num_nodes - 1  # unknown nodes: 1..N-1
        self.size = 3 * n
        # Block rows and columns in the reduced system (node k -> block k-1; node 0 -> -1).
        bi, bj = ei - 1, ej - 1
        block_row = np.stack([bi, bi, bj, bj], axis=1)  # (E, 4): blocks ii, ij, ji, jj
        block_col = np.stack([bi, bj, bi, bj], axis=1)
        r3 = np.arange(3)
        rows = 3 * block_row[:, :, None, None] + r3[None, None, :, None]  # (E, 4, 3, 1)
        cols = 3 * block_col[:, :, None, None] + r3[None, None, None, :]  # (E, 4, 1, 3)
        rows, cols = np.broadcast_arrays(rows, cols)
        keep = np.broadcast_to(((block_row >= 0) & (block_col >= 0))[:, :, None, None], rows.shape)
        kept = np.flatnonzero(keep.ravel())
        rows, cols = rows[keep], cols[keep]
        # SciPy's conversion, on tags.
        by_col = np.argsort(cols, kind="stable")
        indptr = np.zeros(self.size + 1, dtype=np.int32)
        np.cumsum(np.bincount(cols, minlength=self.size), out=indptr[1:])
        tagged = sp.csc_matrix(
            (by_col.astype(np.float64), rows[by_col].astype(np.int32), indptr),
            shape=(self.size, self.size),
        )
        tagged.sort_indices()
        self.source = kept[tagged.data.astype(np.int64)]
        indices = tagged.indices
        column = np.repeat(np.arange(self.size), np.diff(indptr))
        new = np.ones(len(indices), dtype=bool)
        new[1:] = (indices[1:] != indices[:-1]) | (column[1:] != column[:-1])
        slot = np.cumsum(new) - 1
        indices, column = indices[new], column[new]
        # The diagonal, stored in every column (a zero where no edge puts a value).
        has_diagonal = np.zeros(self.size, dtype=bool)
        has_diagonal[column[indices == column]] = True
        missing = np.flatnonzero(~has_diagonal)
        if len(missing):
            rows_all = np.concatenate([indices, missing])
            cols_all = np.concatenate([column, missing])
            order = np.lexsort((rows_all, cols_all))
            position = np.empty(len(order), dtype=np.int64)
            position[order] = np.arange(len(order))
            slot = position[slot]
            indices, column = rows_all[order], cols_all[order]
        self.slot = slot
        self.indices = indices.astype(np.int32)
        self.column = column
        self.indptr = np.zeros(self.size + 1, dtype=np.int32)
        np.cumsum(np.bincount(column, minlength=self.size), out=self.indptr[1:])
        self.diagonal = np.flatnonzero(self.indices == column)

    def matrix(self, data: np.ndarray) -> sp.csc_matrix:
        """The CSC matrix of ``data`` laid out on this pattern (H, or H + λ I)."""
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))

    def damped(self, data: np.ndarray, lam: float) -> sp.csc_matrix:
        """H + λ I as SciPy's sparse sum makes it: λ added on the diagonal, exact zeros dropped
        from the structure (which SuperLU's ordering sees)."""
        damped = data.copy()
        damped[self.diagonal] += lam
        nonzero = damped != 0.0
        if nonzero.all():
            return self.matrix(damped)
        indptr = np.zeros(self.size + 1, dtype=np.int32)
        np.cumsum(np.bincount(self.column[nonzero], minlength=self.size), out=indptr[1:])
        return sp.csc_matrix(
            (damped[nonzero], self.indices[nonzero], indptr), shape=(self.size, self.size)
        )

    def system(
        self, poses: np.ndarray, ei: np.ndarray, ej: np.ndarray, ez: np.ndarray, info: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """H's data (on this pattern) and b at ``poses`` (``linear_system``)."""
        return _system_kernel(
            poses, ei, ej, ez, info, self.source, self.slot, len(self.indices), self.size
        )


def linear_system(
    poses: np.ndarray,
    ei: np.ndarray,
    ej: np.ndarray,
    ez: np.ndarray,
    info: np.ndarray,
    pattern: SystemPattern | None = None,
) -> tuple[sp.csc_matrix, np.ndarray]:
    """H and b of the linearised problem over nodes 1..N-1 (node 0, the gauge, removed).

    Per edge (Grisetti et al., Eq. 34-35): H_ii += A_ijᵀ Ω A_ij, H_ij += A_ijᵀ Ω B_ij,
    H_ji += B_ijᵀ Ω A_ij, H_jj += B_ijᵀ Ω B_ij, b_i += A_ijᵀ Ω e_ij, b_j += B_ijᵀ Ω e_ij.
    The "+=" of the H blocks is ``pattern``'s (``SystemPattern``: made here when not given).
    """
    if pattern is None:
        pattern = SystemPattern(ei, ej, len(poses))
    data, b = pattern.system(poses, ei, ej, ez, info)
    return pattern.matrix(data), b
