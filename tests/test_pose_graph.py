"""Pose-graph SLAM back end: accuracy against known truth, error spreading, fixed points, gauge,
and input checks."""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from acslam_env.geometry import compose, relative, wrap_angle
from acslam_env.slam.pose_graph import OptimizationResult, PoseGraph, _jacobians, _linear_system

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
        H, _ = _linear_system(g.poses, g.edge_i, g.edge_j, g.edge_z, g.edge_info)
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


def _coo_reference_system(g: PoseGraph) -> sp.csc_matrix:
    """H as the triplet list and SciPy's COO -> CSC conversion make it: the plain assembly,
    which ``_SystemPattern``'s precomputed sparsity must reproduce."""
    poses, ei, ej, ez, info = g.poses, g.edge_i, g.edge_j, g.edge_z, g.edge_info
    n = len(poses) - 1
    A, B = _jacobians(poses, ei, ej, ez)
    oa, ob = info @ A, info @ B
    At, Bt = A.transpose(0, 2, 1), B.transpose(0, 2, 1)
    blocks = np.stack([At @ oa, At @ ob, Bt @ oa, Bt @ ob], axis=1)
    bi, bj = ei - 1, ej - 1
    brow, bcol = np.stack([bi, bi, bj, bj], axis=1), np.stack([bi, bj, bi, bj], axis=1)
    r3 = np.arange(3)
    rows, cols = np.broadcast_arrays(3 * brow[:, :, None, None] + r3[None, None, :, None],
                                     3 * bcol[:, :, None, None] + r3[None, None, None, :])
    keep = np.broadcast_to(((brow >= 0) & (bcol >= 0))[:, :, None, None], rows.shape)
    return sp.coo_matrix((blocks[keep], (rows[keep], cols[keep])), shape=(3 * n, 3 * n)).tocsc()


@pytest.mark.parametrize("loops", [0, 5, 60])
def test_system_pattern_assembles_h_bit_for_bit(loops):
    """The cached pattern gives the same H, entry for entry and bit for bit, as the COO -> CSC
    conversion, also with many closures on a few nodes (columns long enough that SciPy sorts
    them with introsort, not insertion sort) and repeated edges."""
    rng = np.random.default_rng(loops)
    g = PoseGraph()
    for k in range(40):
        g.add_node(rng.normal(size=3))
        if k:
            g.add_edge(k - 1, k, rng.normal(size=3), np.diag(rng.uniform(1, 1e4, 3)))
    for _ in range(loops):
        i, j = (int(v) for v in rng.choice(8 if loops > 10 else 40, size=2, replace=False))
        m = rng.normal(size=(3, 3))
        g.add_edge(i, j, rng.normal(size=3), m @ m.T + np.eye(3), "loop")
    H, _ = _linear_system(g.poses, g.edge_i, g.edge_j, g.edge_z, g.edge_info)
    ref = _coo_reference_system(g)
    np.testing.assert_array_equal(H.indptr, ref.indptr)
    np.testing.assert_array_equal(H.indices, ref.indices)
    assert H.data.tobytes() == ref.data.tobytes()
