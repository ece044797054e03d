"""2-D pose-graph SLAM back end: SE(2) nodes, relative-pose edges, sparse Levenberg–Marquardt.

Reference: G. Grisetti, R. Kümmerle, C. Stachniss, W. Burgard, "A Tutorial on Graph-Based SLAM",
IEEE Intelligent Transportation Systems Magazine, 2010 (Sec. IV: least squares on a manifold,
Sec. V: the 2-D case). PythonRobotics' ``SLAM/GraphBasedSLAM/graph_based_slam.py`` is a readable
loop-based version of the same maths; this one is vectorised over the edges.

Nodes are poses x_i = (x [m], y [m], θ [rad]) of keyframes in the robot's frame (its start pose).
An edge <i, j> carries the measurement z_ij = pose of j seen from i (``geometry.relative``) and its
information matrix Ω_ij (the inverse of the measurement covariance, units 1/m² and 1/rad²). The
back end finds

    x* = argmin_x  χ²(x) = Σ_<i,j>  e_ijᵀ Ω_ij e_ij,    e_ij = t2v(Z_ij⁻¹ (X_i⁻¹ X_j)),

with node 0 held fixed (the gauge: without it χ² is invariant to moving the whole graph).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from acslam_env.errors import ConfigError
from acslam_env.geometry import relative, wrap_angle

EDGE_KINDS = ("odometry", "loop")

_INITIAL_CAPACITY = 64
# Symmetry is checked relative to the matrix's scale: informations range from ~1 to ~1e6.
_SYMMETRY_RTOL = 1e-9
# LM: λ starts at this fraction of H's largest diagonal entry (as g2o does), and never goes below
# _LAMBDA_MIN_FRACTION of it, so that a node no edge constrains still gives a solvable system.
_LAMBDA_INIT_FRACTION = 1e-5
_LAMBDA_MIN_FRACTION = 1e-12
# A linear solve that yields an invalid step this many times in a row ends the optimisation.
_MAX_REJECTIONS = 10


@dataclass(frozen=True)
class OptimizationResult:
    """What ``PoseGraph.optimize`` did.

    Attributes:
        iterations: linear solves performed (accepted and rejected LM steps alike).
        initial_chi2: χ² before the first step (dimensionless: errors weighted by Ω).
        final_chi2: χ² at the returned poses.
        converged: True when a stopping test was met before ``max_iterations``.
    """

    iterations: int
    initial_chi2: float
    final_chi2: float
    converged: bool


class PoseGraph:
    """A growing 2-D pose graph and its least-squares optimiser.

    Storage is a set of numpy arrays with amortised doubling, so adding a node or an edge is O(1)
    and the optimiser reads contiguous arrays without any python-level conversion.

    Example:
        >>> g = PoseGraph()
        >>> a = g.add_node([0.0, 0.0, 0.0]); b = g.add_node([1.0, 0.1, 0.0])
        >>> g.add_edge(a, b, [1.0, 0.0, 0.0], np.eye(3), "odometry")
        >>> g.optimize().final_chi2 < 1e-12
        True
    """

    def __init__(self) -> None:
        self._poses = np.zeros((_INITIAL_CAPACITY, 3), dtype=np.float64)
        self._num_nodes = 0
        self._edge_i = np.zeros(_INITIAL_CAPACITY, dtype=np.int64)
        self._edge_j = np.zeros(_INITIAL_CAPACITY, dtype=np.int64)
        self._edge_z = np.zeros((_INITIAL_CAPACITY, 3), dtype=np.float64)
        self._edge_info = np.zeros((_INITIAL_CAPACITY, 3, 3), dtype=np.float64)
        self._edge_is_loop = np.zeros(_INITIAL_CAPACITY, dtype=bool)
        self._num_edges = 0

    # ---------------------------------------------------------------- building the graph

    def add_node(self, pose: np.ndarray) -> int:
        """Append a node at ``pose`` (x [m], y [m], yaw [rad]); returns its index (0, 1, ...).

        Node 0 is the gauge: ``optimize`` never moves it.
        """
        p = np.asarray(pose, dtype=np.float64)
        if p.shape != (3,):
            raise ValueError(f"pose must have shape (3,) (x [m], y [m], yaw [rad]), got {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError(f"pose must be finite, got {p.tolist()}")
        if self._num_nodes == len(self._poses):
            self._poses = _grown(self._poses, self._num_nodes)
        self._poses[self._num_nodes] = (p[0], p[1], wrap_angle(p[2]))
        self._num_nodes += 1
        return self._num_nodes - 1

    def add_edge(
        self,
        i: int,
        j: int,
        z: np.ndarray,
        information: np.ndarray,
        kind: str = "odometry",
    ) -> None:
        """Add the constraint <i, j>: node j measured at pose ``z`` in node i's frame.

        Args:
            i, j: indices of existing, distinct nodes.
            z: z_ij, shape (3,): (x [m], y [m], yaw [rad]) of j in i's frame.
            information: Ω_ij, shape (3, 3), symmetric positive definite, in the units of z⁻²
                (1/m², 1/(m·rad), 1/rad²); the inverse of the measurement covariance.
            kind: ``"odometry"`` (consecutive keyframes) or ``"loop"`` (a loop closure).

        Raises:
            ValueError: a missing node, i == j, a wrong shape, a non-finite value, an unknown kind,
                or an information matrix that is not symmetric positive definite.
        """
        for name, index in (("i", i), ("j", j)):
            if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
                raise ValueError(f"edge node {name} must be an int, got {type(index).__name__}")
            if not 0 <= index < self._num_nodes:
                raise ValueError(
                    f"edge node {name}={index} does not exist (the graph has {self._num_nodes} "
                    f"nodes: 0..{self._num_nodes - 1})"
                )
        if i == j:
            raise ValueError(f"an edge needs two distinct nodes, got i = j = {i}")
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (3,):
            raise ValueError(f"z must have shape (3,) (x [m], y [m], yaw [rad]), got {z.shape}")
        if not np.isfinite(z).all():
            raise ValueError(f"z must be finite, got {z.tolist()}")
        omega = np.asarray(information, dtype=np.float64)
        if omega.shape != (3, 3):
            raise ValueError(f"information must have shape (3, 3), got {omega.shape}")
        _check_spd(omega)
        if kind not in EDGE_KINDS:
            raise ValueError(f"edge kind must be one of {EDGE_KINDS}, got {kind!r}")

        if self._num_edges == len(self._edge_i):
            n = self._num_edges
            self._edge_i = _grown(self._edge_i, n)
            self._edge_j = _grown(self._edge_j, n)
            self._edge_z = _grown(self._edge_z, n)
            self._edge_info = _grown(self._edge_info, n)
            self._edge_is_loop = _grown(self._edge_is_loop, n)
        k = self._num_edges
        self._edge_i[k] = i
        self._edge_j[k] = j
        self._edge_z[k] = (z[0], z[1], wrap_angle(z[2]))
        # Store the exactly symmetric part: tiny asymmetries would make H non-symmetric.
        self._edge_info[k] = 0.5 * (omega + omega.T)
        self._edge_is_loop[k] = kind == "loop"
        self._num_edges += 1

    # ---------------------------------------------------------------- views

    @property
    def poses(self) -> np.ndarray:
        """Node poses, shape (N, 3): x [m], y [m], yaw [rad]; a view, updated by ``optimize``."""
        return self._poses[: self._num_nodes]

    @property
    def num_nodes(self) -> int:
        """N, the number of nodes."""
        return self._num_nodes

    @property
    def num_edges(self) -> int:
        """E, the number of edges (odometry and loop closures)."""
        return self._num_edges

    @property
    def edge_i(self) -> np.ndarray:
        """First node of each edge, shape (E,) int64 (read-only view)."""
        return _read_only(self._edge_i[: self._num_edges])

    @property
    def edge_j(self) -> np.ndarray:
        """Second node of each edge, shape (E,) int64 (read-only view)."""
        return _read_only(self._edge_j[: self._num_edges])

    @property
    def edge_z(self) -> np.ndarray:
        """Measurements z_ij, shape (E, 3): pose of j in i's frame [m, m, rad] (read-only)."""
        return _read_only(self._edge_z[: self._num_edges])

    @property
    def edge_info(self) -> np.ndarray:
        """Information matrices Ω_ij, shape (E, 3, 3) (read-only view)."""
        return _read_only(self._edge_info[: self._num_edges])

    @property
    def edge_is_loop(self) -> np.ndarray:
        """True for loop-closure edges, False for odometry, shape (E,) bool (read-only view)."""
        return _read_only(self._edge_is_loop[: self._num_edges])

    @property
    def num_loop_closures(self) -> int:
        """Number of loop-closure edges."""
        return int(np.count_nonzero(self.edge_is_loop))

    # ---------------------------------------------------------------- optimisation

    def errors(self) -> np.ndarray:
        """Edge errors e_ij = t2v(Z_ij⁻¹ (X_i⁻¹ X_j)) at the current poses, shape (E, 3)."""
        return _edge_errors(self.poses, self.edge_i, self.edge_j, self.edge_z)

    def chi2(self) -> float:
        """χ² = Σ e_ijᵀ Ω_ij e_ij at the current poses (dimensionless)."""
        return _chi2(self.errors(), self.edge_info)

    def optimize(self, max_iterations: int = 20, tolerance: float = 1e-6) -> OptimizationResult:
        """Minimise χ² by sparse Levenberg–Marquardt; updates ``poses`` in place.

        Each iteration linearises every edge at the current poses (Grisetti et al., Eqs. 28-31),
        assembles the sparse system H Δx = -b without node 0 (the gauge), damps it as
        (H + λ I) Δx = -b, solves it with SuperLU, and accepts the step when χ² decreases
        (λ then shrinks, Nielsen's rule), otherwise rejects it and raises λ.

        Args:
            max_iterations: most linear solves (accepted or rejected steps), >= 1.
            tolerance: stop when an accepted step lowers χ² by less than ``tolerance`` · χ², or
                when the largest step component is below ``tolerance`` (m or rad), > 0.

        Returns:
            An ``OptimizationResult``.
        """
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)):
            raise ConfigError(f"max_iterations must be an int, got {max_iterations!r}")
        if max_iterations < 1:
            raise ConfigError(f"max_iterations must be >= 1, got {max_iterations}")
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise ConfigError(f"tolerance must be a positive number, got {tolerance!r}")

        poses = self.poses  # a view: the update below writes into the graph
        ei, ej, ez, info = self.edge_i, self.edge_j, self.edge_z, self.edge_info
        chi2 = _chi2(_edge_errors(poses, ei, ej, ez), info)
        initial = chi2
        if self._num_nodes < 2 or self._num_edges == 0 or chi2 == 0.0:
            return OptimizationResult(0, initial, chi2, True)

        # The sparsity of H is the graph's: worked out once, not at every relinearisation.
        pattern = _SystemPattern(ei, ej, self._num_nodes)
        lam = None
        nu = 2.0
        iterations = 0
        rejections = 0
        converged = False
        relinearise = True
        while iterations < max_iterations:
            if relinearise:
                H, b = _linear_system(poses, ei, ej, ez, info, pattern)
                diag_max = float(H.diagonal().max()) if H.shape[0] else 0.0
                scale = diag_max if diag_max > 0 else 1.0
                if lam is None:
                    lam = _LAMBDA_INIT_FRACTION * scale
                lam_min = _LAMBDA_MIN_FRACTION * scale
                eye = sp.identity(H.shape[0], format="csc")
                relinearise = False
            assert lam is not None  # set by the first relinearisation
            lam = max(lam, lam_min)
            iterations += 1
            dx = _solve_spd(H + lam * eye, -b)
            if dx is None:
                lam *= nu
                nu *= 2.0
                rejections += 1
                if rejections >= _MAX_REJECTIONS:
                    break
                continue
            step = dx.reshape(-1, 3)
            candidate = poses.copy()
            candidate[1:] += step  # node 0 is the gauge: it has no unknowns
            candidate[1:, 2] = wrap_angle(candidate[1:, 2])
            new_chi2 = _chi2(_edge_errors(candidate, ei, ej, ez), info)
            # Gain ratio ρ: actual over predicted decrease; the prediction of the damped model is
            # L(0) - L(Δx) = Δxᵀ (λ Δx - b).
            predicted = float(dx @ (lam * dx - b))
            actual = chi2 - new_chi2
            small_step = float(np.abs(dx).max()) < tolerance
            if actual > 0.0 and predicted > 0.0:
                rho = actual / predicted
                poses[:] = candidate
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                rejections = 0
                old_chi2, chi2 = chi2, new_chi2
                relinearise = True
                if actual <= tolerance * old_chi2 or small_step or chi2 == 0.0:
                    converged = True
                    break
            else:
                if small_step:
                    # No decrease, but the step is already below tolerance: at a minimum.
                    converged = True
                    break
                lam *= nu
                nu *= 2.0
                rejections += 1
                if rejections >= _MAX_REJECTIONS:
                    break
        return OptimizationResult(iterations, initial, chi2, converged)


# -------------------------------------------------------------------- the maths, vectorised


def _edge_errors(poses: np.ndarray, ei: np.ndarray, ej: np.ndarray, ez: np.ndarray) -> np.ndarray:
    """e_ij = t2v(Z_ij⁻¹ (X_i⁻¹ X_j)), shape (E, 3); the angle wrapped to [-π, π)."""
    return relative(ez, relative(poses[ei], poses[ej]))


def _chi2(errors: np.ndarray, info: np.ndarray) -> float:
    """Σ e_ijᵀ Ω_ij e_ij."""
    return float(np.einsum("ek,ekl,el->", errors, info, errors))


def _jacobians(
    poses: np.ndarray, ei: np.ndarray, ej: np.ndarray, ez: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A_ij = ∂e_ij/∂x_i and B_ij = ∂e_ij/∂x_j, each (E, 3, 3) (Grisetti et al., Eq. 32-33).

    With e_ij = [R_ijᵀ (R_iᵀ (t_j - t_i) - t_ij);  θ_j - θ_i - θ_ij]:

        A_ij = [[-R_ijᵀ R_iᵀ,  R_ijᵀ (∂R_iᵀ/∂θ_i) (t_j - t_i)],     B_ij = [[R_ijᵀ R_iᵀ, 0],
                [ 0,            -1                          ]]              [0,           1]]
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


class _SystemPattern:
    """Where the Jacobian blocks of a graph's edges go in H (node 0, the gauge, removed).

    ``_linear_system`` puts the four 3x3 blocks of every edge into one COO triplet list, and
    SciPy's COO -> CSC conversion sums the duplicates: a stable counting sort by column, a
    sort of each column's rows (``csr_sort_indices``), then a left-to-right sum of each run
    of equal rows. That work depends on the graph's structure only, so it is done here once,
    on tags (the triplets' positions as values): ``order`` is the triplet at each position of
    the sorted, unsummed CSC data, ``slot`` the entry of H's data it is added to. Adding the
    values in that order (``np.bincount``: one pass, left to right) gives H bit for bit as
    the conversion would, without sorting at every Levenberg-Marquardt iteration.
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
        self.keep = np.broadcast_to(((block_row >= 0) & (block_col >= 0))[:, :, None, None],
                                    rows.shape)
        rows, cols = rows[self.keep], cols[self.keep]
        # SciPy's conversion, on tags.
        by_col = np.argsort(cols, kind="stable")
        indptr = np.zeros(self.size + 1, dtype=np.int32)
        np.cumsum(np.bincount(cols, minlength=self.size), out=indptr[1:])
        tagged = sp.csc_matrix(
            (by_col.astype(np.float64), rows[by_col].astype(np.int32), indptr),
            shape=(self.size, self.size))
        tagged.sort_indices()
        self.order = tagged.data.astype(np.int64)
        indices = tagged.indices
        column = np.repeat(np.arange(self.size), np.diff(indptr))
        new = np.ones(len(indices), dtype=bool)
        new[1:] = (indices[1:] != indices[:-1]) | (column[1:] != column[:-1])
        self.slot = np.cumsum(new) - 1
        self.indices = indices[new]
        self.indptr = np.zeros(self.size + 1, dtype=np.int32)
        np.cumsum(np.bincount(column[new], minlength=self.size), out=self.indptr[1:])

    def assemble(self, blocks: np.ndarray) -> sp.csc_matrix:
        """H from the (E, 4, 3, 3) blocks ii, ij, ji, jj of every edge."""
        values = blocks[self.keep][self.order]
        data = np.bincount(self.slot, weights=values, minlength=len(self.indices))
        return sp.csc_matrix((data, self.indices.copy(), self.indptr.copy()),
                             shape=(self.size, self.size))


def _linear_system(
    poses: np.ndarray,
    ei: np.ndarray,
    ej: np.ndarray,
    ez: np.ndarray,
    info: np.ndarray,
    pattern: _SystemPattern | None = None,
) -> tuple[sp.csc_matrix, np.ndarray]:
    """H and b of the linearised problem over nodes 1..N-1 (node 0, the gauge, removed).

    Per edge (Grisetti et al., Eq. 34-35): H_ii += A_ijᵀ Ω A_ij, H_ij += A_ijᵀ Ω B_ij,
    H_ji += B_ijᵀ Ω A_ij, H_jj += B_ijᵀ Ω B_ij, b_i += A_ijᵀ Ω e_ij, b_j += B_ijᵀ Ω e_ij.
    The "+=" of the H blocks is ``pattern``'s (``_SystemPattern``: made here when not given).
    """
    if pattern is None:
        pattern = _SystemPattern(ei, ej, len(poses))
    e = _edge_errors(poses, ei, ej, ez)
    A, B = _jacobians(poses, ei, ej, ez)
    omega_a = info @ A
    omega_b = info @ B
    At, Bt = A.transpose(0, 2, 1), B.transpose(0, 2, 1)
    # (E, 4, 3, 3): blocks ii, ij, ji, jj.
    blocks = np.stack([At @ omega_a, At @ omega_b, Bt @ omega_a, Bt @ omega_b], axis=1)
    H = pattern.assemble(blocks)

    bi, bj = ei - 1, ej - 1
    r3 = np.arange(3)
    g_i = np.einsum("eji,ej->ei", omega_a, e)  # A_ijᵀ Ω e_ij
    g_j = np.einsum("eji,ej->ei", omega_b, e)  # B_ijᵀ Ω e_ij
    idx = np.concatenate([3 * bi[:, None] + r3, 3 * bj[:, None] + r3])
    val = np.concatenate([g_i, g_j])
    ok = idx >= 0
    b = np.bincount(idx[ok], weights=val[ok], minlength=pattern.size)
    return H, b


def _solve_spd(M: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray | None:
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


# -------------------------------------------------------------------- helpers


def _check_spd(omega: np.ndarray) -> None:
    """Raise ValueError unless Ω is finite, symmetric and positive definite."""
    if not np.isfinite(omega).all():
        raise ValueError("information must be finite")
    scale = float(np.abs(omega).max())
    if np.abs(omega - omega.T).max() > _SYMMETRY_RTOL * max(scale, 1.0):
        raise ValueError(f"information must be symmetric, got {omega.tolist()}")
    try:
        np.linalg.cholesky(0.5 * (omega + omega.T))
    except np.linalg.LinAlgError:
        eig = np.linalg.eigvalsh(0.5 * (omega + omega.T))
        raise ValueError(
            f"information must be positive definite, its eigenvalues are {eig.tolist()}"
        ) from None


def _grown(array: np.ndarray, used: int) -> np.ndarray:
    """A copy of ``array`` with twice the rows (amortised O(1) appends)."""
    out = np.zeros((2 * max(len(array), 1), *array.shape[1:]), dtype=array.dtype)
    out[:used] = array[:used]
    return out


def _read_only(view: np.ndarray) -> np.ndarray:
    """A non-writeable view: edges are validated on insertion, so no write may bypass that."""
    v = view.view()
    v.flags.writeable = False
    return v
