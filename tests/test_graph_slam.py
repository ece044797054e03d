"""The SLAM front end: odometry covariance, keyframes, loop closures, map rebuild, and its
effect in the env (ATE, closures)."""

import numpy as np
import pytest

import acslam_env
from acslam_env.config import EnvConfig
from acslam_env.geometry import compose, wrap_angle
from acslam_env.simulation import MAP_CORRECTION_TOLERANCE_CELLS
from acslam_env.slam import LogOddsMap
from acslam_env.slam.graph_slam import GraphSLAM, SlamSpec, odometry_covariance
from acslam_env.slam.linear_solvers import POSE_GRAPH_SOLVERS

ALPHAS = (0.01, 0.002, 0.03, 0.004)


def test_odometry_covariance_of_a_straight_move_by_hand():
    d = 0.2
    cov = odometry_covariance(np.array([d, 0.0, 0.0]), ALPHAS)
    # δrot1 = δrot2 = 0, δtrans = d: var(trans) = α3 d², var(rot1) = var(rot2) = α2 d².
    # x = t cos(rot1): dx/dt = 1; y = t sin(rot1): dy/drot1 = d; yaw = rot1 + rot2.
    np.testing.assert_allclose(
        np.diag(cov), [0.03 * d**2, d**2 * 0.002 * d**2, 2 * 0.002 * d**2], rtol=1e-12
    )
    assert cov[1, 2] == pytest.approx(d * 0.002 * d**2)
    assert np.allclose(odometry_covariance(np.zeros(3), ALPHAS), 0.0)


def _drive(slam: GraphSLAM, start: np.ndarray, motions, rng, overlap=lambda a, b: True):
    true = start.copy()
    optimised = 0
    if not slam.keyframe_scans:  # the scan at the start, as the env takes it at reset
        slam.add_scan(np.ones(4), np.ones(4, bool), rng, overlap)
    for m in motions:
        true = compose(true, m)
        slam.update(m + rng.normal(0.0, [0.004, 0.004, 0.004]), true)
        optimised += slam.add_scan(np.ones(4), np.ones(4, bool), rng, overlap)
    return true, optimised


def _square_loop(side_m=4.0, step_m=0.1, laps=2):
    per_side = int(side_m / step_m)
    motions = []
    for _ in range(4 * laps):
        motions += [np.array([step_m, 0.0, 0.0])] * per_side + [np.array([0.0, 0.0, np.pi / 2])]
    return motions


def test_keyframes_follow_travel_and_rotation():
    spec = SlamSpec.from_config(
        EnvConfig(), mode="odometry", keyframe_distance_m=0.45, keyframe_rotation_rad=1.0
    )
    slam = GraphSLAM(spec, np.array([1.0, 2.0, 0.3]))
    rng = np.random.default_rng(0)
    _drive(slam, np.zeros(3), [], rng)
    assert slam.graph.num_nodes == 1 and len(slam.keyframe_scans) == 1
    _drive(slam, np.array([1.0, 2.0, 0.3]), [np.array([0.1, 0.0, 0.0])] * 20, rng)
    # 2 m in 0.1 m steps: a keyframe every 5 steps (0.5 m >= 0.45 m) after the start node.
    assert slam.graph.num_nodes == 1 + 4
    assert len(slam.keyframe_scans) == slam.graph.num_nodes
    _drive(slam, np.zeros(3), [np.array([0.0, 0.0, 0.6])] * 2, rng)
    assert slam.graph.num_nodes == 6  # 1.2 rad of turning: one more


def test_odometry_mode_never_closes_loops():
    slam = GraphSLAM(SlamSpec.from_config(EnvConfig(), mode="odometry"), np.zeros(3))
    _, optimised = _drive(slam, np.zeros(3), _square_loop(), np.random.default_rng(1))
    assert slam.graph.num_loop_closures == 0 and optimised == 0


def test_loop_closures_cut_the_trajectory_error():
    errors = {}
    for mode in ("odometry", "pose_graph"):
        slam = GraphSLAM(SlamSpec.from_config(EnvConfig(), mode=mode), np.zeros(3))
        _drive(slam, np.zeros(3), _square_loop(laps=3), np.random.default_rng(2))
        errors[mode] = np.sqrt(np.mean(slam.trajectory_error_m() ** 2))
        if mode == "pose_graph":
            assert slam.graph.num_loop_closures > 0
            assert slam.optimizations == slam.graph.num_loop_closures
            # Closures join nodes more than 20 keyframes apart.
            g = slam.graph
            assert (g.edge_j[g.edge_is_loop] - g.edge_i[g.edge_is_loop] > 20).all()
    assert errors["pose_graph"] < 0.7 * errors["odometry"]


def test_no_closure_without_footprint_overlap_or_with_zero_probability():
    slam = GraphSLAM(SlamSpec.from_config(EnvConfig()), np.zeros(3))
    _drive(slam, np.zeros(3), _square_loop(), np.random.default_rng(3), overlap=lambda a, b: False)
    assert slam.graph.num_loop_closures == 0
    slam = GraphSLAM(SlamSpec.from_config(EnvConfig(), loop_closure_probability=0.0), np.zeros(3))
    _drive(slam, np.zeros(3), _square_loop(), np.random.default_rng(3))
    assert slam.graph.num_loop_closures == 0


def test_perfect_mode_estimate_is_the_truth_in_the_robot_frame():
    start = np.array([3.0, -1.0, 1.2])
    slam = GraphSLAM(SlamSpec.from_config(EnvConfig(), mode="perfect"), start)
    true, _ = _drive(slam, start, _square_loop(laps=1), np.random.default_rng(4))
    np.testing.assert_allclose(compose(start, slam.pose), true, atol=1e-9)
    assert slam.trajectory_error_m().max() < 1e-9


def test_env_map_is_its_keyframe_scans_at_their_corrected_poses():
    env = acslam_env.parallel_env(map="small", num_robots=1, max_time_s=400.0, slam="pose_graph")
    obs, _ = env.reset(seed=0)
    checks = []
    original = env.sim.correct_map
    tolerance_m = MAP_CORRECTION_TOLERANCE_CELLS * env.sim.world.resolution_m

    def correct_and_check(robot):
        original(robot)
        slam, lmap = robot.slam, robot.map
        placed = np.array(robot.scan_poses)
        # Each scan sits within the tolerance of its optimised keyframe ...
        delta = placed - slam.graph.poses
        shift_m = np.hypot(delta[:, 0], delta[:, 1]) + env.config.lidar_range_m * np.abs(
            wrap_angle(delta[:, 2])
        )
        # ... and the map is exactly the sum of the scans where they sit.
        expected = LogOddsMap(lmap.evidence.shape, lmap.resolution_m, lmap.origin_xy_m)
        for pose, (ranges, hits) in zip(placed, slam.keyframe_scans, strict=True):
            expected.integrate(pose, env.sim.lidar.angles_rad, ranges, hits)
        checks.append(
            np.array_equal(lmap.evidence, expected.evidence)
            and bool((shift_m <= tolerance_m + 1e-9).all())
        )

    env.sim.correct_map = correct_and_check
    while env.agents and not checks:
        allowed = np.flatnonzero(obs["robot_0"]["action_mask"][:-1])
        obs, *_ = env.step({"robot_0": int(allowed[0]) if len(allowed) else env.wait_action})
    assert checks, "no loop closure in 400 s"
    assert all(checks)
    # After the optimisation the estimate is the corrected last keyframe.
    np.testing.assert_allclose(
        env.sim.robots[0].slam.pose[:2], env.sim.robots[0].est_pose[:2], atol=0.5
    )


def test_infos_report_ate_and_closures():
    env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=200.0)
    obs, infos = env.reset(seed=0)
    assert env.config.slam == "pose_graph"
    assert infos["robot_0"]["ate_m"] == 0.0 and infos["robot_0"]["loop_closures"] == 0
    while env.agents:
        obs, _, _, _, infos = env.step(
            {a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()}
        )
    errors = np.concatenate([r.slam.trajectory_error_m() for r in env.sim.robots])
    assert infos["robot_0"]["team_ate_m"] == pytest.approx(np.sqrt(np.mean(errors**2)))
    assert infos["robot_1"]["ate_m"] > 0.0


def test_the_pose_graph_solver_setting_reaches_the_optimiser():
    """``pose_graph_solver`` (EnvConfig) is the solver of every optimisation: ldlt drives the
    loop to the SuperLU run's poses within the solvers' rounding; a name it lacks is an error."""
    assert (
        EnvConfig.__dataclass_fields__["pose_graph_solver"].metadata["choices"]
        == POSE_GRAPH_SOLVERS
    )
    assert EnvConfig().pose_graph_solver == "ldlt"
    poses = {}
    for solver in POSE_GRAPH_SOLVERS:
        spec = SlamSpec.from_config(EnvConfig(pose_graph_solver=solver))
        assert spec.pose_graph_solver == solver
        slam = GraphSLAM(spec, np.zeros(3))
        _drive(slam, np.zeros(3), _square_loop(), np.random.default_rng(3))
        assert slam.optimizations > 0
        poses[solver] = slam.graph.poses.copy()
    np.testing.assert_allclose(poses["ldlt"], poses["superlu"], atol=1e-6)
    with pytest.raises(ValueError, match="pose_graph_solver"):
        EnvConfig.from_kwargs(pose_graph_solver="cholmod")
