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

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from scipy.sparse.csgraph import reverse_cuthill_mckee

from acslam_env.errors import ConfigError
from acslam_env.geometry import wrap_angle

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

    def optimize(self, max_iterations: int = 20, tolerance: float = 1e-6,
                 solver: str = "superlu") -> OptimizationResult:
        """Minimise χ² by sparse Levenberg–Marquardt; updates ``poses`` in place.

        Each iteration linearises every edge at the current poses (Grisetti et al., Eqs. 28-31),
        assembles the sparse system H Δx = -b without node 0 (the gauge), damps it as
        (H + λ I) Δx = -b, solves it with ``solver``, and accepts the step when χ² decreases
        (λ then shrinks, Nielsen's rule), otherwise rejects it and raises λ.

        Args:
            max_iterations: most linear solves (accepted or rejected steps), >= 1.
            tolerance: stop when an accepted step lowers χ² by less than ``tolerance`` · χ², or
                when the largest step component is below ``tolerance`` (m or rad), > 0.
            solver: the linear solver (``POSE_GRAPH_SOLVERS``): ``"superlu"``, SciPy's SuperLU,
                ordered and factorised afresh at every iteration; ``"ldlt"``, a compiled sparse
                LDLᵀ whose ordering (reverse Cuthill-McKee) and symbolic analysis are done once
                per call (``_LDLT``; the same χ² to 1e-9 relative, not the same bits).

        Returns:
            An ``OptimizationResult``.
        """
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)):
            raise ConfigError(f"max_iterations must be an int, got {max_iterations!r}")
        if max_iterations < 1:
            raise ConfigError(f"max_iterations must be >= 1, got {max_iterations}")
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise ConfigError(f"tolerance must be a positive number, got {tolerance!r}")
        if solver not in _LINEAR_SOLVERS:
            raise ConfigError(f"solver must be one of {tuple(_LINEAR_SOLVERS)}, got {solver!r}")

        poses = self.poses  # a view: the update below writes into the graph
        ei, ej, ez, info = self.edge_i, self.edge_j, self.edge_z, self.edge_info
        chi2 = _chi2(_edge_errors(poses, ei, ej, ez), info)
        initial = chi2
        if self._num_nodes < 2 or self._num_edges == 0 or chi2 == 0.0:
            return OptimizationResult(0, initial, chi2, True)

        # The sparsity of H is the graph's: worked out once, not at every relinearisation.
        pattern = _SystemPattern(ei, ej, self._num_nodes)
        linear = _LINEAR_SOLVERS[solver](pattern)
        lam = None
        nu = 2.0
        iterations = 0
        rejections = 0
        converged = False
        relinearise = True
        while iterations < max_iterations:
            if relinearise:
                h_data, b = pattern.system(poses, ei, ej, ez, info)
                diag_max = float(h_data[pattern.diagonal].max())
                scale = diag_max if diag_max > 0 else 1.0
                if lam is None:
                    lam = _LAMBDA_INIT_FRACTION * scale
                lam_min = _LAMBDA_MIN_FRACTION * scale
                relinearise = False
            lam = max(lam, lam_min)
            iterations += 1
            dx = linear.solve(h_data, lam, -b)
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


# -------------------------------------------------------------------- the maths, compiled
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
            "llvm.fma", [double], ir.FunctionType(double, [double, double, double]))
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
    """H's data (in ``_SystemPattern``'s layout) and b, as ``_linear_system`` defines them."""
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
        # B and A = -B with its last column replaced, signed zeros included (_jacobians).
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


def _edge_errors(poses: np.ndarray, ei: np.ndarray, ej: np.ndarray, ez: np.ndarray) -> np.ndarray:
    """e_ij = t2v(Z_ij⁻¹ (X_i⁻¹ X_j)), shape (E, 3); the angle wrapped to [-π, π)."""
    return _errors_kernel(poses, ei, ej, ez)


def _chi2(errors: np.ndarray, info: np.ndarray) -> float:
    """Σ e_ijᵀ Ω_ij e_ij."""
    return float(_chi2_kernel(errors, info))


def _jacobians(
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


class _SystemPattern:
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
        keep = np.broadcast_to(((block_row >= 0) & (block_col >= 0))[:, :, None, None],
                               rows.shape)
        kept = np.flatnonzero(keep.ravel())
        rows, cols = rows[keep], cols[keep]
        # SciPy's conversion, on tags.
        by_col = np.argsort(cols, kind="stable")
        indptr = np.zeros(self.size + 1, dtype=np.int32)
        np.cumsum(np.bincount(cols, minlength=self.size), out=indptr[1:])
        tagged = sp.csc_matrix(
            (by_col.astype(np.float64), rows[by_col].astype(np.int32), indptr),
            shape=(self.size, self.size))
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
        return sp.csc_matrix((damped[nonzero], self.indices[nonzero], indptr),
                             shape=(self.size, self.size))

    def system(self, poses: np.ndarray, ei: np.ndarray, ej: np.ndarray, ez: np.ndarray,
               info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """H's data (on this pattern) and b at ``poses`` (``_linear_system``)."""
        return _system_kernel(poses, ei, ej, ez, info, self.source, self.slot,
                              len(self.indices), self.size)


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
    data, b = pattern.system(poses, ei, ej, ez, info)
    return pattern.matrix(data), b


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


# -------------------------------------------------------------------- the linear solvers
#
# Each is made once per ``optimize`` call from the pattern of H (its structure is the graph's)
# and then solves (H + λ I) Δx = rhs at every Levenberg-Marquardt iteration: ``solve`` returns
# None where the damped matrix is not numerically positive definite (λ is then raised).


class _SuperLU:
    """SciPy's SuperLU on H + λ I as SciPy's sparse sum makes it (``_solve_spd``): a fresh
    ordering and factorisation at every iteration."""

    def __init__(self, pattern: _SystemPattern) -> None:
        self.pattern = pattern

    def solve(self, h_data: np.ndarray, lam: float, rhs: np.ndarray) -> np.ndarray | None:
        return _solve_spd(self.pattern.damped(h_data, lam), rhs)


class _LDLT:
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

    def __init__(self, pattern: _SystemPattern) -> None:
        n = pattern.size // 3
        node_graph = sp.csr_matrix((np.ones(len(pattern.indices)),
                                    (pattern.indices // 3, pattern.column // 3)), shape=(n, n))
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
        permuted, ok = _ldl_solve(self.size, self.ap, self.ai, ax, self.parent, self.lp,
                                  rhs[self.perm])
        if not ok:
            return None
        x = np.empty_like(rhs)
        x[self.perm] = permuted
        return x if np.isfinite(x).all() else None


_LINEAR_SOLVERS = {"superlu": _SuperLU, "ldlt": _LDLT}
POSE_GRAPH_SOLVERS = tuple(_LINEAR_SOLVERS)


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
