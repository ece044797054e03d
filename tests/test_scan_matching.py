"""Open Karto's sequential scan matcher as a measurement model (``keyframe_edges="scan_match"``):
the information of a scan's geometry, its fusion with odometry, the drawn measurement, and the
keyframe edges it gives in ``GraphSLAM`` and in the env."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import acslam_env
from acslam_env.config import EnvConfig
from acslam_env.errors import ConfigError
from acslam_env.geometry import compose, relative, wrap_angle
from acslam_env.sensors import Lidar, LidarSpec
from acslam_env.slam.graph_slam import COVARIANCE_FLOOR, GraphSLAM, SlamSpec
from acslam_env.slam.scan_matching import (
    SEARCH_QUANTISATION_COV,
    draw_scan_match,
    scan_information,
    scan_match_covariance,
    scan_normals,
)
from acslam_env.world.grid import FREE, OCCUPIED, OccupancyGrid

ROOT = Path(__file__).resolve().parents[1]
ANGLES = LidarSpec().beam_angles_rad()  # 360 beams, one a degree from -180°
DEGREES = np.round(np.rad2deg(ANGLES)).astype(int)
SIGMA_R = 0.01  # [m], the default lidar noise


def corridor_scan(half_width_m=1.0, range_m=3.0):
    """A scan from the middle of a corridor along x (walls y = ±half_width): a beam at angle a
    meets a wall at r = w / |sin a|, a hit when that is within range."""
    with np.errstate(divide="ignore"):
        r = half_width_m / np.abs(np.sin(ANGLES))
    hits = r <= range_m
    return np.where(hits, r, range_m), hits


def room_scan(half_side_m=2.0):
    """A scan from the centre of a square room (walls x = ±s, y = ±s): every beam hits."""
    with np.errstate(divide="ignore"):
        r = np.minimum(half_side_m / np.abs(np.cos(ANGLES)), half_side_m / np.abs(np.sin(ANGLES)))
    return r, np.ones(len(ANGLES), bool)


def test_a_corridor_scan_constrains_nothing_along_its_axis():
    ranges, hits = corridor_scan()
    # |sin a| >= 1/3 (r <= 3 m): a in [19.47°, 160.53°] on either side, 20°..160°: 141 beams
    # a wall, 282 in all; each has a neighbour on its wall within 0.25 m, normal (0, ±1).
    on_wall = (np.abs(DEGREES) >= 20) & (np.abs(DEGREES) <= 160)
    assert np.array_equal(hits, on_wall) and hits.sum() == 282
    _, normals, valid = scan_normals(ANGLES, ranges, hits)
    assert np.array_equal(valid, hits)
    np.testing.assert_allclose(np.abs(normals[valid]), [[0.0, 1.0]] * 282, atol=1e-9)
    info = scan_information(ANGLES, ranges, hits, SIGMA_R)
    # g = (n, p × n) = (0, ±1, ±p_x), p_x = cot a: H = diag(0, N, Σ cot² a) / σ²; the cross
    # terms cancel (the walls are symmetric about a = 90°).
    cot2 = (1.0 / np.tan(np.deg2rad(np.arange(20, 161))) ** 2).sum() * 2
    expected = np.diag([0.0, 282.0, cot2]) / SIGMA_R**2
    np.testing.assert_allclose(info, expected, atol=1e-6 * expected.max())
    # Fused with odometry: along x the odometry's variance (plus the search grid's rounding),
    # along y 1 / (1/σ_y² + N/σ_r²).
    odo = np.diag([0.02**2, 0.01**2, 0.01**2])
    cov = scan_match_covariance(info, odo)
    q = np.diag(SEARCH_QUANTISATION_COV)
    assert cov[0, 0] == pytest.approx(0.02**2 + q[0], rel=1e-6)
    assert cov[1, 1] == pytest.approx(1.0 / (1 / 0.01**2 + 282 / SIGMA_R**2) + q[1], rel=1e-6)
    assert cov[2, 2] == pytest.approx(1.0 / (1 / 0.01**2 + cot2 / SIGMA_R**2) + q[2], rel=1e-6)
    # 1 cm of range noise over 282 beams: σ_y ≈ 0.6 mm, then the 0.01 m grid's 2.9 mm.
    assert np.sqrt(cov[1, 1]) == pytest.approx(np.sqrt(1e-4 / 283 + 1e-4 / 12), rel=1e-6)


def test_a_corridor_turned_by_the_relative_yaw_constrains_the_turned_axis():
    ranges, hits = corridor_scan()
    info = scan_information(ANGLES, ranges, hits, SIGMA_R)
    odo = np.diag([0.02**2, 0.02**2, 0.01**2])
    # The new scan is turned by 90° in the reference frame: its corridor runs along y there.
    cov = scan_match_covariance(info, odo, np.pi / 2)
    q = np.diag(SEARCH_QUANTISATION_COV)
    assert cov[1, 1] == pytest.approx(0.02**2 + q[1], rel=1e-6)
    assert cov[0, 0] < 1e-4 / 280 + q[0]


def test_a_square_room_scan_gives_full_rank_information():
    ranges, hits = room_scan()
    _, _, valid = scan_normals(ANGLES, ranges, hits)
    # The beams within 2° of a corner (0.1 m from it at 2.8 m) see both walls in their
    # neighbourhood and give no normal; all others do.
    assert np.array_equal(~valid, np.abs(np.abs(DEGREES) % 90 - 45) <= 2)
    info = scan_information(ANGLES, ranges, hits, SIGMA_R)
    assert np.linalg.matrix_rank(info) == 3 and np.linalg.eigvalsh(info).min() > 0
    # Symmetric room: x and y alike, no cross terms. On the wall x = 2 a beam at a has
    # p = (2, 2 tan a), n = (1, 0): it adds 1 to H_xx and (p × n)² = 4 tan² a to H_θθ.
    x_wall = valid & (np.abs(np.cos(ANGLES)) > np.abs(np.sin(ANGLES)))
    assert info[0, 0] == pytest.approx(x_wall.sum() / SIGMA_R**2, rel=1e-9)
    assert info[0, 0] == pytest.approx(info[1, 1], rel=1e-9)
    np.testing.assert_allclose([info[0, 1], info[0, 2], info[1, 2]], 0.0, atol=1e-9 * info[0, 0])
    # (H_xx counts the beams exactly: a normal tilted near a corner loses on one wall what its
    # mirror image gains on the other.) The lever arms add up to Σ 4 tan² a over both x walls,
    # the y walls alike, less a few per cent where a corner's normals blend its two walls.
    lever = (4 * np.tan(ANGLES[x_wall]) ** 2).sum() * 2
    assert info[2, 2] == pytest.approx(lever / SIGMA_R**2, rel=0.05)
    assert info[2, 2] < lever / SIGMA_R**2


def test_a_corridor_cast_in_a_grid_leaves_its_axis_unconstrained():
    cells = np.full((40, 400), FREE, dtype=np.int8)  # 2 m x 20 m at 0.05 m
    cells[0, :] = OCCUPIED
    cells[-1, :] = OCCUPIED
    lidar = Lidar(OccupancyGrid(cells, 0.05, (0.0, 0.0)), LidarSpec(noise_std_m=0.0))
    ranges, hits = lidar.scan(np.array([[10.0, 1.0, 0.3]]), np.random.default_rng(0))
    info = scan_information(ANGLES, ranges[0], hits[0], SIGMA_R)
    # In the scan's frame (yaw 0.3) the corridor's axis is (cos 0.3, -sin 0.3).
    axis = np.array([np.cos(0.3), -np.sin(0.3)])
    across = np.array([np.sin(0.3), np.cos(0.3)])
    assert axis @ info[:2, :2] @ axis < 1e-9 * (across @ info[:2, :2] @ across)


def test_no_wall_in_range_leaves_the_odometry():
    info = scan_information(ANGLES, np.full(360, 8.0), np.zeros(360, bool), SIGMA_R)
    assert np.array_equal(info, np.zeros((3, 3)))
    odo = np.diag([4e-4, 1e-4, 1e-4])
    np.testing.assert_allclose(scan_match_covariance(info, odo), odo + SEARCH_QUANTISATION_COV)


def test_the_drawn_measurement_has_the_covariance():
    ranges, hits = room_scan()
    cov = scan_match_covariance(
        scan_information(ANGLES, ranges, hits, SIGMA_R), np.diag([4e-4, 1e-4, 1e-4]), 0.4
    )
    rng = np.random.default_rng(0)
    true = np.array([0.5, -0.1, 0.4])
    z = np.array([draw_scan_match(true, cov, rng) for _ in range(20000)])
    error = z - true
    # Whitened by the covariance, the errors are standard normal: mean 0, covariance I
    # (within a few standard errors of 20000 draws).
    white = np.linalg.solve(np.linalg.cholesky(cov), error.T).T
    np.testing.assert_allclose(white.mean(axis=0), 0.0, atol=0.03)
    np.testing.assert_allclose(np.cov(white.T), np.eye(3), atol=0.04)
    # The same generator state gives the same draw.
    a = draw_scan_match(true, cov, np.random.default_rng(5))
    assert np.array_equal(a, draw_scan_match(true, cov, np.random.default_rng(5)))


def _room_drive(edges: str, mode: str = "odometry", seed: int = 0) -> GraphSLAM:
    """Three laps of a 4 m square in 0.1 m steps with noisy odometry, every scan the room's."""
    spec = SlamSpec.from_config(EnvConfig(), mode=mode, keyframe_edges=edges)
    slam = GraphSLAM(spec, np.zeros(3))
    rng = np.random.default_rng(seed)
    ranges, hits = room_scan()
    slam.add_scan(ranges, hits, rng, lambda a, b: True)
    true = np.zeros(3)
    for _ in range(12):
        for m in [np.array([0.1, 0.0, 0.0])] * 40 + [np.array([0.0, 0.0, np.pi / 2])]:
            true = compose(true, m)
            slam.update(m + rng.normal(0.0, [0.004, 0.004, 0.004]), true)
            if slam.keyframe_due:
                prev_estimate = slam.graph.poses[-1].copy()
                slam.add_scan(ranges, hits, rng, lambda a, b: True)
                # The new keyframe's estimate: the previous one's composed with the edge.
                z = slam.graph.edge_z[-1]
                if mode == "odometry":
                    np.testing.assert_allclose(
                        slam.graph.poses[-1], compose(prev_estimate, z), atol=1e-12
                    )
                    np.testing.assert_array_equal(slam.pose, slam.graph.poses[-1])
                    np.testing.assert_array_equal(slam.keyframe_pose, slam.graph.poses[-1])
    return slam


def _edge_errors(slam: GraphSLAM) -> np.ndarray:
    g, true = slam.graph, slam.keyframe_true_poses
    keep = ~g.edge_is_loop
    error = g.edge_z[keep] - relative(true[g.edge_i[keep]], true[g.edge_j[keep]])
    error[:, 2] = wrap_angle(error[:, 2])
    return error


def test_scan_matched_edges_are_far_better_than_dead_reckoning_in_a_room():
    odometry, matched = _room_drive("odometry"), _room_drive("scan_match")
    e_odo, e_match = _edge_errors(odometry), _edge_errors(matched)
    rms = lambda e: np.sqrt(np.mean(e**2, axis=0))  # noqa: E731
    # Dead reckoning: about 9 mm and 9 mrad an edge here. The match: the 0.01 m search grid's
    # 2.9 mm in x and y, and about 1 mrad in yaw (0.2° / √12 = 1.0 mrad of rounding).
    assert (rms(e_match)[:2] < 0.4 * rms(e_odo)[:2]).all()
    assert rms(e_match)[2] < 0.2 * rms(e_odo)[2]
    # The edge's information is what its error follows: χ² of the errors about 3 per edge.
    info = matched.graph.edge_info[~matched.graph.edge_is_loop]
    chi2 = np.einsum("ei,eij,ej->e", e_match, info, e_match)
    assert chi2.mean() == pytest.approx(3.0, rel=0.25)
    assert np.sqrt(np.mean(matched.trajectory_error_m() ** 2)) < 0.5 * np.sqrt(
        np.mean(odometry.trajectory_error_m() ** 2)
    )


def test_perfect_mode_keeps_the_true_pose_and_the_matched_edges():
    slam = _room_drive("scan_match", mode="perfect")
    assert slam.trajectory_error_m().max() < 1e-9
    assert np.abs(_edge_errors(slam)).max() > 0  # the edges still carry the matcher's noise


def test_the_setting_defaults_to_dead_reckoning_and_is_checked():
    assert EnvConfig().keyframe_edges == "odometry"
    assert EnvConfig.from_kwargs(profile="ahmed2024").keyframe_edges == "scan_match"
    with pytest.raises(ConfigError, match="keyframe_edges"):
        EnvConfig.from_kwargs(keyframe_edges="icp")


def _env_edges(edges: str, seed: int = 0):
    env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=120.0, keyframe_edges=edges)
    obs, _ = env.reset(seed=seed)
    while env.agents:
        obs, *_ = env.step({a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()})
    return env


def test_the_env_runs_scan_matched_edges_deterministically():
    odometry, matched = _env_edges("odometry"), _env_edges("scan_match")
    e_odo = np.concatenate([_edge_errors(r.slam) for r in odometry.sim.robots])
    e_match = np.concatenate([_edge_errors(r.slam) for r in matched.sim.robots])
    assert np.sqrt(np.mean(e_match[:, 2] ** 2)) < 0.3 * np.sqrt(np.mean(e_odo[:, 2] ** 2))
    assert matched.sim.ate_m()[1] < odometry.sim.ate_m()[1]
    for robot in matched.sim.robots:  # the map holds each scan where its keyframe was put
        assert len(robot.scan_poses) == robot.slam.graph.num_nodes
    again = _env_edges("scan_match")
    for a, b in zip(matched.sim.robots, again.sim.robots, strict=True):
        assert np.array_equal(a.slam.graph.edge_z, b.slam.graph.edge_z)
        assert np.array_equal(a.map.evidence, b.map.evidence)


_RUNNER = """
import json, acslam_env, numpy as np
env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=120.0,
                              keyframe_edges="scan_match")
obs, _ = env.reset(seed=0)
while env.agents:
    obs, *_ = env.step({a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()})
print(json.dumps([r.slam.graph.edge_z.tolist() for r in env.sim.robots]))
"""


def test_the_same_seed_gives_the_same_edges_in_another_process():
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED="7", OPENBLAS_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-c", _RUNNER],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    here = [r.slam.graph.edge_z.tolist() for r in _env_edges("scan_match").sim.robots]
    assert json.loads(done.stdout.splitlines()[-1]) == here


def test_keyframe_edges_leave_the_covariance_floor_for_a_standing_robot():
    # A robot that stands still and is asked for a keyframe: odometry covariance 0, so the
    # odometry information is the floor's, and the match is at least as certain.
    ranges, hits = room_scan()
    cov = scan_match_covariance(scan_information(ANGLES, ranges, hits, SIGMA_R), COVARIANCE_FLOOR)
    assert (np.diag(cov) <= np.diag(COVARIANCE_FLOOR + SEARCH_QUANTISATION_COV)).all()


def test_the_slam_benchmark_sets_dead_reckoning_beside_the_scan_matcher(capsys):
    from evaluate import slam_benchmark

    slam_benchmark.main(
        [
            "--maps",
            "small",
            "--robots",
            "2",
            "--time",
            "30",
            "--seeds",
            "1",
            "--method",
            "frontier",
            "--slam",
            "odometry",
            "pose_graph",
            "--keyframe-edges",
            "odometry",
            "scan_match",
            "--no-timings",
        ]
    )
    rows = [
        line.split("|")[1:-1]
        for line in capsys.readouterr().out.splitlines()
        if line.startswith("| small |")
    ]
    runs = {(r[1].strip(), r[2].strip()) for r in rows if r[3].strip() == "0"}
    assert runs == {(s, e) for s in ("odometry", "pose_graph") for e in ("odometry", "scan_match")}
    assert sum("cut by the pose graph" in r[1] for r in rows) == 2
