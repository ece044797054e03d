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

from acslam_env.errors import ConfigError
from acslam_env.geometry import wrap_angle
from acslam_env.slam.linear_solvers import LINEAR_SOLVERS
from acslam_env.slam.normal_equations import SystemPattern, chi2_of, edge_errors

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
        return edge_errors(self.poses, self.edge_i, self.edge_j, self.edge_z)

    def chi2(self) -> float:
        """χ² = Σ e_ijᵀ Ω_ij e_ij at the current poses (dimensionless)."""
        return chi2_of(self.errors(), self.edge_info)

    def optimize(
        self, max_iterations: int = 20, tolerance: float = 1e-6, solver: str = "superlu"
    ) -> OptimizationResult:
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
                per call (``LDLT``; the same χ² to 1e-9 relative, not the same bits).

        Returns:
            An ``OptimizationResult``.
        """
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)):
            raise ConfigError(f"max_iterations must be an int, got {max_iterations!r}")
        if max_iterations < 1:
            raise ConfigError(f"max_iterations must be >= 1, got {max_iterations}")
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise ConfigError(f"tolerance must be a positive number, got {tolerance!r}")
        if solver not in LINEAR_SOLVERS:
            raise ConfigError(f"solver must be one of {tuple(LINEAR_SOLVERS)}, got {solver!r}")

        poses = self.poses  # a view: the update below writes into the graph
        ei, ej, ez, info = self.edge_i, self.edge_j, self.edge_z, self.edge_info
        chi2 = chi2_of(edge_errors(poses, ei, ej, ez), info)
        initial = chi2
        if self._num_nodes < 2 or self._num_edges == 0 or chi2 == 0.0:
            return OptimizationResult(0, initial, chi2, True)

        # The sparsity of H is the graph's: worked out once, not at every relinearisation.
        pattern = SystemPattern(ei, ej, self._num_nodes)
        linear = LINEAR_SOLVERS[solver](pattern)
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
            assert lam is not None  # set by the first relinearisation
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
            new_chi2 = chi2_of(edge_errors(candidate, ei, ej, ez), info)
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
