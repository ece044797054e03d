"""Pose-graph SLAM back end: accuracy against known truth, error spreading, fixed points, gauge,
and input checks."""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from acslam_env.geometry import compose, relative, wrap_angle
from acslam_env.slam.linear_solvers import LDLT
from acslam_env.slam.normal_equations import SystemPattern, jacobians, linear_system
from acslam_env.slam.pose_graph import OptimizationResult, PoseGraph

# Wheel odometry per 0.5 m step, and a scan matcher's loop closures, as standard deviations
# [m, m, rad]; the informations are Ω = Σ⁻¹ of exactly that noise.
SIGMA_ODO = np.array([0.02, 0.02, 0.02])
SIGMA_LOOP = np.array([0.01, 0.01, 0.005])
INFO_ODO = np.diag(1.0 / SIGMA_ODO**2)
INFO_LOOP = np.diag(1.0 / SIGMA_LOOP**2)
# The lap closes (39 -> 0), and the lidar (8 m) sees across the 5 m square.
CLOSURES = [(39, 0), (0, 20), (5, 35), (10, 30), (15, 25)]


def square_loop(side_m: float = 5.0, step_m: float = 0.5) -> np.ndarray:
    """True poses (40, 3) of one counter-clockwise lap of a side_m square, from the origin."""
    poses = []
    x = y = yaw = 0.0
    for _ in range(4):
        for _ in range(round(side_m / step_m)):
            poses.append((x, y, yaw))
            x, y = x + step_m * np.cos(yaw), y + step_m * np.sin(yaw)
        yaw += np.pi / 2
    poses = np.array(poses)
    poses[:, 2] = wrap_angle(poses[:, 2])
    return poses


def graph_from(truth, odometry, closures=(), closure_noise=None, closure_info=INFO_LOOP):
    """Nodes dead-reckoned from ``odometry`` (N-1, 3); closures measured from the truth."""
    g = PoseGraph()
    pose = truth[0]
    g.add_node(pose)
    for k, z in enumerate(odometry, start=1):
        pose = compose(pose, z)
        g.add_node(pose)
        g.add_edge(k - 1, k, z, INFO_ODO, "odometry")
    for n, (i, j) in enumerate(closures):
        z = relative(truth[i], truth[j])
        if closure_noise is not None:
            z = z + closure_noise[n]
        g.add_edge(i, j, z, closure_info, "loop")
    return g


def position_error(g, truth):
    return np.hypot(*(g.poses[:, :2] - truth[:, :2]).T)


def test_noisy_square_is_recovered_to_the_noise_level():
    """Mean over seeds of the squared position error matches the linearised posterior covariance.

    For a least-squares estimate with Ω = Σ⁻¹ of the true noise, the estimation error's covariance
    is H⁻¹ (H the Gauss-Newton Hessian at the solution, node 0 fixed), so the expected mean squared
    position error is tr_xy(H⁻¹) / N. Averaged over 10 independent noise draws (~780 squared
    residuals, strongly correlated along the loop) the RMS ratio should lie within [2/3, 1.5]
    (it is 1.01 here); a wrong Jacobian, sign or weighting leaves it near the drift level.
    Dead reckoning from the same noisy odometry must be at least 4x worse (it is 7x).
    """
    truth = square_loop()
    n = len(truth)
    mse_opt, mse_odo, predicted = [], [], []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        odometry = relative(truth[:-1], truth[1:]) + rng.normal(0.0, SIGMA_ODO, (n - 1, 3))
        closure_noise = rng.normal(0.0, SIGMA_LOOP, (len(CLOSURES), 3))
        g = graph_from(truth, odometry, CLOSURES, closure_noise)
        mse_odo.append(np.mean(position_error(g, truth) ** 2))
        result = g.optimize()
        assert result.converged
        assert result.final_chi2 < result.initial_chi2
        mse_opt.append(np.mean(position_error(g, truth) ** 2))
        H, _ = linear_system(g.poses, g.edge_i, g.edge_j, g.edge_z, g.edge_info)
        # Diagonal of H⁻¹ by Cholesky solves (covariance recovery in a test of 117 unknowns).
        cov_diag = np.diag(
            scipy.linalg.cho_solve(scipy.linalg.cho_factor(H.toarray()), np.eye(H.shape[0]))
        )
        predicted.append(cov_diag.reshape(-1, 3)[:, :2].sum() / n)
    rms_opt, rms_odo, rms_pred = (np.sqrt(np.mean(v)) for v in (mse_opt, mse_odo, predicted))
    assert rms_pred / 1.5 < rms_opt < 1.5 * rms_pred, (rms_opt, rms_pred)
    assert rms_opt < 0.25 * rms_odo, (rms_opt, rms_odo)
    # The posterior itself is at the noise level: a few σ_xy, not decimetres of drift.
    assert rms_pred < 4 * SIGMA_ODO[0]


def test_heading_bias_is_spread_around_the_loop_by_one_closure():
    """Constant heading bias δ: dead reckoning piles the error up at the end of the loop; one
    closure (last -> first) spreads it: both ends anchored, the largest error moves to the middle
    and drops. The closure has the odometry's information, so least squares shares the angular
    inconsistency (n-1) δ of the loop equally among its n equal edges."""
    truth = square_loop()
    n = len(truth)
    delta = 0.02  # [rad] per step
    odometry = relative(truth[:-1], truth[1:])
    odometry[:, 2] += delta
    g = graph_from(truth, odometry, [(n - 1, 0)], closure_info=INFO_ODO)

    before = position_error(g, truth)
    # Drift grows along the loop (not strictly: the square's turns swing it) and ends large.
    assert before[-1] > 2.0 and before[-1] > 0.9 * before.max()
    assert before[3 * n // 4 :].mean() > 10 * before[: n // 4].mean()
    chi2_before = g.chi2()

    result = g.optimize()
    after = position_error(g, truth)
    assert result.converged and result.final_chi2 < 0.01 * chi2_before
    assert after.max() < 0.05 * before.max()
    assert after[-1] < 0.01 * before[-1]
    # Not concentrated at the end: the peak lies in the middle half of the loop, errors rise
    # (roughly) from the start to it and fall from it to the end.
    peak = int(np.argmax(after))
    assert n // 4 <= peak <= 3 * n // 4
    assert np.all(np.diff(after[: n // 2 - 1]) > -0.01)
    assert np.all(np.diff(after[3 * n // 4 :]) < 0.01)
    # The heading residuals around the cycle add up to the inconsistency (n-1) δ exactly, and
    # each edge carries about its equal share (within 10%: heading and position are coupled).
    residual_yaw = g.errors()[:, 2]
    assert abs(wrap_angle(residual_yaw.sum()) + (n - 1) * delta) < 1e-9
    np.testing.assert_allclose(np.abs(residual_yaw), (n - 1) * delta / n, rtol=0.1)


def test_exact_measurements_are_a_fixed_point():
    truth = square_loop()
    g = graph_from(truth, relative(truth[:-1], truth[1:]), CLOSURES)
    start = g.poses.copy()
    assert g.chi2() < 1e-18
    result = g.optimize()
    assert isinstance(result, OptimizationResult) and result.converged
    assert result.final_chi2 < 1e-18
    np.testing.assert_allclose(g.poses[:, :2], start[:, :2], rtol=0, atol=1e-9)
    # Yaw compared on the circle: the square's far side sits at ±π, where either sign is right.
    np.testing.assert_allclose(wrap_angle(g.poses[:, 2] - start[:, 2]), 0.0, rtol=0, atol=1e-9)


def test_node_zero_is_the_gauge_and_stays_fixed():
    truth = square_loop()
    rng = np.random.default_rng(1)
    odometry = relative(truth[:-1], truth[1:]) + rng.normal(0.0, SIGMA_ODO, (len(truth) - 1, 3))
    g = graph_from(truth, odometry, CLOSURES)
    # Put node 0 somewhere arbitrary: it must stay exactly there, the rest follows it.
    g.poses[0] = (1.5, -2.0, 0.7)
    anchor = g.poses[0].copy()
    result = g.optimize()
    assert result.final_chi2 < result.initial_chi2
    np.testing.assert_array_equal(g.poses[0], anchor)


def test_graph_bookkeeping_grows_past_its_initial_capacity():
    g = PoseGraph()
    assert g.num_nodes == 0 and g.poses.shape == (0, 3)
    for k in range(200):
        assert g.add_node([0.1 * k, 0.0, 0.0]) == k
    for k in range(1, 200):
        g.add_edge(k - 1, k, [0.1, 0.0, 0.0], np.eye(3), "odometry")
    g.add_edge(0, 199, [19.9, 0.0, 0.0], 2 * np.eye(3), "loop")
    assert g.num_nodes == 200 and g.num_edges == 200 and g.num_loop_closures == 1
    assert g.poses.shape == (200, 3) and g.edge_z.shape == (200, 3)
    assert g.edge_info.shape == (200, 3, 3) and g.edge_is_loop.sum() == 1
    assert g.edge_i[-1] == 0 and g.edge_j[-1] == 199
    assert g.edge_info[-1][0, 0] == 2.0
    with pytest.raises(ValueError):
        g.edge_i[0] = 5  # edges are read-only views: writes would bypass validation


@pytest.mark.parametrize(
    ("i", "j", "z", "info", "kind", "message"),
    [
        (0, 2, np.zeros(3), np.eye(3), "odometry", "does not exist"),
        (-1, 1, np.zeros(3), np.eye(3), "odometry", "does not exist"),
        (1, 1, np.zeros(3), np.eye(3), "odometry", "distinct"),
        (0, 1, np.zeros(2), np.eye(3), "odometry", "shape"),
        (0, 1, np.zeros(3), np.eye(2), "odometry", "shape"),
        (0, 1, np.zeros(3), np.diag([1.0, 1.0, 0.0]), "odometry", "positive definite"),
        (0, 1, np.zeros(3), np.diag([1.0, -1.0, 1.0]), "odometry", "positive definite"),
        (0, 1, np.zeros(3), np.triu(np.ones((3, 3))), "odometry", "symmetric"),
        (0, 1, np.array([0.0, np.nan, 0.0]), np.eye(3), "odometry", "finite"),
        (0, 1, np.zeros(3), np.eye(3), "gps", "kind"),
        (0.0, 1, np.zeros(3), np.eye(3), "odometry", "int"),
    ],
)
def test_bad_edges_raise_value_error(i, j, z, info, kind, message):
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    g.add_node([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=message):
        g.add_edge(i, j, z, info, kind)
    assert g.num_edges == 0


def test_bad_nodes_and_settings_raise_value_error():
    g = PoseGraph()
    with pytest.raises(ValueError, match="shape"):
        g.add_node([0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        g.add_node([0.0, np.inf, 0.0])
    g.add_node([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="max_iterations"):
        g.optimize(max_iterations=0)
    with pytest.raises(ValueError, match="tolerance"):
        g.optimize(tolerance=-1.0)


def _reference_system(g: PoseGraph) -> tuple[sp.csc_matrix, np.ndarray]:
    """H and b by the NumPy formulas the compiled kernels reproduce: stacked ``@`` of the blocks,
    the triplet list through SciPy's COO -> CSC conversion, ``einsum`` and ``bincount`` for b."""
    poses, ei, ej, ez, info = g.poses, g.edge_i, g.edge_j, g.edge_z, g.edge_info
    n = len(poses) - 1
    A, B = jacobians(poses, ei, ej, ez)
    oa, ob = info @ A, info @ B
    At, Bt = A.transpose(0, 2, 1), B.transpose(0, 2, 1)
    blocks = np.stack([At @ oa, At @ ob, Bt @ oa, Bt @ ob], axis=1)
    bi, bj = ei - 1, ej - 1
    brow, bcol = np.stack([bi, bi, bj, bj], axis=1), np.stack([bi, bj, bi, bj], axis=1)
    r3 = np.arange(3)
    rows, cols = np.broadcast_arrays(
        3 * brow[:, :, None, None] + r3[None, None, :, None],
        3 * bcol[:, :, None, None] + r3[None, None, None, :],
    )
    keep = np.broadcast_to(((brow >= 0) & (bcol >= 0))[:, :, None, None], rows.shape)
    H = sp.coo_matrix((blocks[keep], (rows[keep], cols[keep])), shape=(3 * n, 3 * n)).tocsc()
    e = relative(ez, relative(poses[ei], poses[ej]))
    idx = np.concatenate([3 * bi[:, None] + r3, 3 * bj[:, None] + r3])
    val = np.concatenate([np.einsum("eji,ej->ei", oa, e), np.einsum("eji,ej->ei", ob, e)])
    b = np.bincount(idx[idx >= 0], weights=val[idx >= 0], minlength=3 * n)
    return H, b


def _random_graph(
    nodes: int,
    loops: int,
    seed: int,
    loop_nodes: int | None = None,
    unconstrained: int | None = None,
) -> PoseGraph:
    """A chain of ``nodes`` with ``loops`` random closures among the first ``loop_nodes``;
    ``unconstrained``: a node no edge touches."""
    rng = np.random.default_rng(seed)
    g = PoseGraph()
    for k in range(nodes):
        g.add_node(rng.normal(size=3))
        if k and unconstrained not in (k - 1, k):
            g.add_edge(k - 1, k, rng.normal(size=3), np.diag(rng.uniform(1, 1e4, 3)))
    candidates = [k for k in range(loop_nodes or nodes) if k != unconstrained]
    for _ in range(loops):
        i, j = (int(v) for v in rng.choice(candidates, size=2, replace=False))
        m = rng.normal(size=(3, 3))
        g.add_edge(i, j, rng.normal(size=3), m @ m.T + np.eye(3), "loop")
    return g


@pytest.mark.parametrize(
    ("nodes", "loops", "loop_nodes"), [(40, 0, None), (40, 5, None), (40, 60, 8), (1000, 30, None)]
)
def test_compiled_system_is_numpys_bit_for_bit(nodes, loops, loop_nodes):
    """The compiled H, b, errors and χ² are NumPy's, entry for entry and bit for bit: also with
    many closures on a few nodes (columns long enough that SciPy sorts them with introsort, not
    insertion sort), repeated edges, and over 910 edges (einsum's χ² partial sums)."""
    g = _random_graph(nodes, loops, seed=nodes + loops, loop_nodes=loop_nodes)
    H, b = linear_system(g.poses, g.edge_i, g.edge_j, g.edge_z, g.edge_info)
    ref_h, ref_b = _reference_system(g)
    np.testing.assert_array_equal(H.indptr, ref_h.indptr)
    np.testing.assert_array_equal(H.indices, ref_h.indices)
    assert H.data.tobytes() == ref_h.data.tobytes()
    assert b.tobytes() == ref_b.tobytes()
    errors = relative(g.edge_z, relative(g.poses[g.edge_i], g.poses[g.edge_j]))
    assert g.errors().tobytes() == errors.tobytes()
    assert g.chi2() == float(np.einsum("ek,ekl,el->", errors, g.edge_info, errors))


@pytest.mark.parametrize("unconstrained", [None, 7, 39])
def test_damped_system_is_scipys_sum(unconstrained):
    """H + λ I on the pattern is SciPy's sparse sum: λ on the diagonal (stored also where no
    edge touches a node), exact zeros dropped (the last node's H_jj has some)."""
    g = _random_graph(40, 5, seed=1, unconstrained=unconstrained)
    pattern = SystemPattern(g.edge_i, g.edge_j, g.num_nodes)
    H, _ = linear_system(g.poses, g.edge_i, g.edge_j, g.edge_z, g.edge_info, pattern)
    lam = 1e-3
    ref_h, _ = _reference_system(g)
    ref = ref_h + lam * sp.identity(ref_h.shape[0], format="csc")
    M = pattern.damped(H.data, lam)
    np.testing.assert_array_equal(M.indptr, ref.indptr)
    np.testing.assert_array_equal(M.indices, ref.indices)
    assert M.data.tobytes() == ref.data.tobytes()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ldlt_reaches_superlus_chi2_deterministically(seed):
    """The compiled LDLᵀ reaches the SuperLU solution's χ² within 1e-6 relative on noisy laps
    with loop closures (across the lap and back to the start), and two solves give the same
    bits."""
    truth = np.concatenate([square_loop(), square_loop()[1:]])  # two laps
    rng = np.random.default_rng(seed)
    odometry = relative(truth[:-1], truth[1:]) + rng.normal(0.0, SIGMA_ODO, (len(truth) - 1, 3))
    closures = [*CLOSURES, (78, 0), (60, 20), (45, 5)]
    noise = rng.normal(0.0, SIGMA_LOOP, (len(closures), 3))
    results, poses = [], []
    for solver in ("superlu", "ldlt", "ldlt"):
        g = graph_from(truth, odometry, closures, noise)
        results.append(g.optimize(solver=solver))
        poses.append(g.poses.copy())
    superlu, ldlt, again = results
    assert superlu.converged and superlu.final_chi2 < 0.01 * superlu.initial_chi2
    assert abs(ldlt.final_chi2 - superlu.final_chi2) <= 1e-6 * superlu.final_chi2
    assert ldlt == again and poses[1].tobytes() == poses[2].tobytes()


def test_ldlt_rejects_a_system_that_is_not_positive_definite():
    """A failed factorisation is a rejected step (λ raised), as SuperLU's singular one is."""
    pattern = SystemPattern(np.array([0]), np.array([1]), 2)
    solver = LDLT(pattern)
    assert len(pattern.indices) == 9  # node 1's dense 3x3 block
    data = -np.eye(3).ravel()  # -I, column by column
    assert solver.solve(data, 0.0, np.ones(3)) is None
    assert np.allclose(solver.solve(-data, 0.0, np.ones(3)), np.ones(3))


def test_an_unknown_solver_is_an_error():
    g = _random_graph(5, 0, seed=0)
    with pytest.raises(ValueError, match="solver"):
        g.optimize(solver="cholmod")
