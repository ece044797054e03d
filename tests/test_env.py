"""The env against PettingZoo's conformance tests, its decision-point semantics, and bad input."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test

import acslam_env
import policies
from acslam_env.env import CANDIDATE_FEATURES
from acslam_env.errors import ActionError
from acslam_env.frontiers import still_frontier
from acslam_env.frontiers.columns import CandidateColumn
from acslam_env.slam.d_optimality import edge_weight
from acslam_env.world import FREE, OCCUPIED
from policies.nearest import nearest_candidate

SHORT = {"map": "small", "num_robots": 2, "max_time_s": 60.0}


@pytest.mark.parametrize("coordination", ["async", "sync"])
def test_parallel_api(coordination):
    parallel_api_test(acslam_env.parallel_env(coordination=coordination, **SHORT), num_cycles=200)


def test_parallel_api_with_map_crop_and_odometry():
    env = acslam_env.parallel_env(slam="odometry", obs_map_crop_px=32, **SHORT)
    parallel_api_test(env, num_cycles=100)


def test_parallel_seed():
    parallel_seed_test(lambda: acslam_env.parallel_env(**SHORT), num_cycles=30)


def test_aec_api():
    api_test(acslam_env.env(**SHORT), num_cycles=30)


def test_render(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # render_test tries render_mode='human' too, which on Agg says it shows nothing.
    with pytest.warns(UserWarning, match="render_mode='human' shows nothing"):
        render_test(lambda render_mode=None: acslam_env.env(render_mode=render_mode, **SHORT))


@pytest.mark.parametrize("robots", [1, 2, 3])
def test_nearest_candidate_explores_the_small_preset(robots):
    env = acslam_env.parallel_env(map="small", num_robots=robots, max_time_s=600.0)
    info = next(iter(policies.run_episode(env, policies.make("nearest"), seed=0).infos.values()))
    assert info["coverage"] >= 0.90
    assert info["time_s"] < 600.0


def test_same_seed_same_episode_different_seed_different_starts():
    a = acslam_env.parallel_env(**SHORT)
    b = acslam_env.parallel_env(**SHORT)
    a.reset(seed=5)
    b.reset(seed=5)
    for _ in range(5):
        if not a.agents:
            break
        oa, ra, *_ = a.step({ag: nearest_candidate(o) for ag, o in a._observations().items()})
        ob, rb, *_ = b.step({ag: nearest_candidate(o) for ag, o in b._observations().items()})
        assert ra == rb
        for agent in oa:
            for key in oa[agent]:
                np.testing.assert_array_equal(oa[agent][key], ob[agent][key])
    a.reset(seed=6)
    b.reset(seed=5)
    starts_a = [r.world_from_local for r in a.sim.robots]
    starts_b = [r.world_from_local for r in b.sim.robots]
    assert not np.allclose(starts_a, starts_b)


def test_reset_without_seed_continues_the_generator():
    env = acslam_env.parallel_env(**SHORT)
    env.reset(seed=1)
    first = env.sim.robots[0].world_from_local.copy()
    env.reset()
    assert not np.allclose(env.sim.robots[0].world_from_local, first)
    env.reset(seed=1)
    np.testing.assert_array_equal(env.sim.robots[0].world_from_local, first)


def test_spaces_cached_and_observations_inside():
    env = acslam_env.parallel_env(obs_map_crop_px=24, **SHORT)
    obs, infos = env.reset(seed=0)
    for agent in env.agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.observation_space(agent).contains(obs[agent])
        assert env.action_space(agent).n == env.config.max_candidates + 1
        assert obs[agent]["action_mask"][-1] == 1  # WAIT is always allowed
        assert 0.0 < infos[agent]["coverage"] < 1.0
    assert env.metadata["name"] == "acslam_v0"


def test_async_serves_one_request_per_cycle_in_priority_order():
    env = acslam_env.parallel_env(map="small", num_robots=3, coordination="async", max_time_s=60.0)
    obs, _ = env.reset(seed=0)
    actions = {a: nearest_candidate(o) for a, o in obs.items()}
    assert all(a < env.wait_action for a in actions.values())
    _, _, _, _, infos = env.step(actions)
    kinds = {a: [e["kind"] for e in infos[a]["events"]] for a in infos}
    assert "goal_assigned" in kinds["robot_0"]
    assert kinds["robot_1"][:1] == ["deferred"] and kinds["robot_2"][:1] == ["deferred"]
    # One server cycle later (1 s): robot_0 is busy, so it may only WAIT.
    assert infos["robot_0"]["time_s"] == pytest.approx(1.0)
    assert env._observations()["robot_0"]["action_mask"][:-1].sum() == 0


def test_sync_waits_for_every_robot():
    env = acslam_env.parallel_env(map="small", num_robots=2, coordination="sync", max_time_s=300.0)
    obs, _ = env.reset(seed=0)
    while env.agents:
        obs, *_ = env.step({a: nearest_candidate(o) for a, o in obs.items()})
        if env.agents:
            assert all(r.idle for r in env.sim.robots)


def test_wait_keeps_the_robot_idle_and_time_advances_one_cycle():
    env = acslam_env.parallel_env(**SHORT)
    env.reset(seed=0)
    before = [r.true_pose.copy() for r in env.sim.robots]
    *_, infos = env.step({a: env.wait_action for a in env.agents})
    assert infos["robot_0"]["time_s"] == pytest.approx(env.config.server_period_s)
    assert all(r.idle for r in env.sim.robots)
    np.testing.assert_allclose([r.true_pose for r in env.sim.robots], before)


def test_tick_listeners_see_every_tick_between_decisions():
    env = acslam_env.parallel_env(**SHORT)
    env.reset(seed=0)
    seen: list[float] = []
    env.sim.tick_listeners.append(lambda sim: seen.append(sim.time_s))
    env.step({a: env.wait_action for a in env.agents})  # one server cycle of ticks
    dt_s, period_s = env.config.dt_s, env.config.server_period_s
    assert len(seen) == round(period_s / dt_s)
    np.testing.assert_allclose(seen, dt_s * np.arange(1, len(seen) + 1))


def _log_d_optimality_by_hand(graph) -> float:
    """log d_opt = (log n + log det L~) / n, L~ the weighted Laplacian without node 0's row
    and column (Kirchhoff), with a dense determinant."""
    n = graph.num_nodes
    laplacian = np.zeros((n, n))
    for i, j, w in zip(graph.edge_i, graph.edge_j, edge_weight(graph.edge_info), strict=True):
        laplacian[[i, j], [i, j]] += w
        laplacian[i, j] -= w
        laplacian[j, i] -= w
    sign, log_det = np.linalg.slogdet(laplacian[1:, 1:]) if n > 1 else (1.0, 0.0)
    assert sign > 0
    return (np.log(n) + log_det) / n


def test_uncertainty_reward_is_the_change_of_log_d_optimality():
    weight = 2.5
    plain = acslam_env.parallel_env(**SHORT)
    weighted = acslam_env.parallel_env(**SHORT, reward_uncertainty_weight=weight)
    obs, _ = plain.reset(seed=1)
    weighted.reset(seed=1)

    def team() -> float:
        return sum(_log_d_optimality_by_hand(r.slam.graph) for r in weighted.sim.robots)

    before, changes = team(), []
    while plain.agents:
        actions = {a: nearest_candidate(o) for a, o in obs.items()}
        obs, plain_rewards, *_ = plain.step(actions)
        _, rewards, *_ = weighted.step(actions)
        after = team()
        assert rewards["robot_0"] - plain_rewards["robot_0"] == pytest.approx(
            weight * (after - before), rel=1e-9, abs=1e-9
        )
        changes.append(after - before)
        before = after
    # Odometry alone lowers the information per node; a loop closure raises it.
    assert min(changes) < 0 < max(changes)


def test_an_env_pickled_mid_episode_continues_the_same_episode():
    import pickle

    env = acslam_env.parallel_env(**SHORT)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step({a: nearest_candidate(o) for a, o in obs.items()})
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.server.merged_map() is clone.unwrapped.decision.merged
    copy_obs = obs
    while env.agents:
        actions = {a: nearest_candidate(o) for a, o in obs.items()}
        obs, rewards, *_, infos = env.step(actions)
        copy_obs, copy_rewards, *_, copy_infos = clone.step(actions)
        assert copy_rewards == rewards
        for agent in obs:
            np.testing.assert_array_equal(copy_obs[agent]["candidates"], obs[agent]["candidates"])
    assert not clone.agents and copy_infos["robot_0"]["coverage"] == infos["robot_0"]["coverage"]


@pytest.mark.parametrize("wrapper", ["parallel", "central"])
def test_a_finished_env_is_freed_without_the_garbage_collector(wrapper):
    # A reference cycle through the env would keep every finished episode's maps until the
    # collector's rare full pass: a sweep's worker grew ~20 MB per Willow Garage episode.
    import gc
    import weakref

    from acslam_env.wrappers import CentralEnv
    from evaluate.episode import _CoverageProbe

    gc.collect()
    gc.disable()
    try:
        if wrapper == "parallel":
            env = acslam_env.parallel_env(**SHORT)
            obs, infos = env.reset(seed=0)
            coordinator = policies.make("acslam")
            coordinator.reset(env)
            _CoverageProbe(env.unwrapped.sim, 10.0)
            for _ in range(3):
                obs, _, _, _, infos = env.step(coordinator.act(obs, infos))
            base = env.unwrapped
        else:
            env = CentralEnv(**SHORT)
            env.reset(seed=0)
            for _ in range(3):
                env.step(int(env.action_masks().argmax()))
            base = env.env.unwrapped
        refs = [weakref.ref(base), weakref.ref(base.sim), weakref.ref(base.sim.robots[0].map)]
        del env, base
        if wrapper == "parallel":
            del coordinator, obs, infos
        assert [ref() is None for ref in refs] == [True, True, True]
    finally:
        gc.enable()


def test_true_and_estimated_pose_differ_with_odometry_only():
    env = acslam_env.parallel_env(slam="odometry", **SHORT)
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        if not env.agents:
            break
        obs, *_ = env.step({a: nearest_candidate(o) for a, o in obs.items()})
    robot = env.sim.robots[0]
    drift = np.hypot(*(env.sim.robots[0].est_world_pose[:2] - robot.true_pose[:2]))
    assert 0.0 < drift < 2.0
    perfect = acslam_env.parallel_env(slam="perfect", **SHORT)
    perfect.reset(seed=0)
    perfect.step({a: 0 for a in perfect.agents})
    robot = perfect.sim.robots[0]
    np.testing.assert_allclose(robot.est_world_pose, robot.true_pose, atol=1e-9)


def test_reward_is_the_new_explored_area():
    env = acslam_env.parallel_env(**SHORT)
    obs, infos = env.reset(seed=0)
    before = infos["robot_0"]["explored_m2"]
    obs, rewards, _, _, infos = env.step({a: nearest_candidate(o) for a, o in obs.items()})
    assert rewards["robot_0"] == pytest.approx(infos["robot_0"]["explored_m2"] - before)
    assert rewards["robot_0"] == rewards["robot_1"]


def test_true_poses_stay_in_free_space():
    env = acslam_env.parallel_env(map="small", num_robots=3, max_time_s=200.0)
    obs, _ = env.reset(seed=2)
    world = env.world
    while env.agents:
        obs, *_ = env.step({a: nearest_candidate(o) for a, o in obs.items()})
        for robot in env.sim.robots:
            r, c = world.world_to_cell(robot.true_pose[:2])
            assert world.cells[r, c] == FREE


def test_explicit_start_poses():
    env = acslam_env.parallel_env(map="small", num_robots=1, start_poses=((2.0, 2.0, 0.5),))
    env.reset(seed=0)
    np.testing.assert_allclose(env.sim.robots[0].true_pose, [2.0, 2.0, 0.5])


def test_shipped_map_episode():
    env = acslam_env.parallel_env(map="aws_bookstore", num_robots=2, max_time_s=60.0)
    obs, infos = env.reset(seed=0)
    assert infos["robot_0"]["coverage"] > 0.0
    obs, *_ = env.step({a: nearest_candidate(o) for a, o in obs.items()})


def test_map_setting_takes_a_pathlike_yaml():
    path = acslam_env.world.shipped_map_path("aws_small_house")
    env = acslam_env.parallel_env(map=path, num_robots=1)
    assert env.config.map == str(path)
    np.testing.assert_array_equal(env.world.cells, acslam_env.load_map(path).cells)


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("settings", "words"),
    [
        ({"num_robot": 2}, ["num_robot", "num_robots"]),
        ({"num_robots": 0}, ["num_robots", "[1, 32]"]),
        ({"coordination": "parallel"}, ["coordination", "async", "sync"]),
        ({"dt_s": -1.0}, ["dt_s", "allowed range"]),
        ({"lidar_range_m": float("nan")}, ["lidar_range_m"]),
        ({"max_candidates": 3.5}, ["max_candidates", "integer"]),
        ({"map": "castle"}, ["castle", "office", "hospital", "small"]),
        ({"start_poses": ((1.0, 1.0, 0.0),), "num_robots": 2}, ["start_poses", "num_robots"]),
        ({"render_mode": "ansi"}, ["render_mode", "rgb_array", "human"]),
    ],
)
def test_bad_settings_name_the_setting_and_what_is_allowed(settings, words):
    with pytest.raises(ValueError) as err:
        acslam_env.parallel_env(**settings)
    assert isinstance(err.value, acslam_env.ACSlamError)
    for word in words:
        assert word in str(err.value)


def test_missing_map_file_names_the_file(tmp_path):
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(OSError, match=r"nowhere\.yaml"):
        acslam_env.parallel_env(map=str(path))


def test_start_pose_in_a_wall_is_rejected():
    with pytest.raises(ValueError, match="robot"):
        acslam_env.parallel_env(map="small", num_robots=1, start_poses=((0.0, 0.0, 0.0),)).reset(
            seed=0
        )


@pytest.mark.parametrize(
    ("actions", "words"),
    [
        ({"robot_0": 99, "robot_1": 32}, ["99", "robot_0", "[0, 32]"]),
        ({"robot_0": -1, "robot_1": 32}, ["robot_0", "[0, 32]"]),
        ({"robot_0": 1.5, "robot_1": 32}, ["robot_0", "integer"]),
        ({"robot_0": 32, "robot_1": 32, "robot_7": 0}, ["robot_7", "robot_0, robot_1"]),
    ],
)
def test_bad_actions_name_the_agent_and_the_valid_range(actions, words):
    env = acslam_env.parallel_env(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(actions)
    for word in words:
        assert word in str(err.value)


def test_masked_action_is_a_recorded_wait():
    env = acslam_env.parallel_env(**SHORT)
    obs, _ = env.reset(seed=0)
    masked = np.flatnonzero(obs["robot_0"]["action_mask"] == 0)
    assert len(masked)
    _, _, _, _, infos = env.step({"robot_0": int(masked[0]), "robot_1": env.wait_action})
    assert [e["kind"] for e in infos["robot_0"]["events"]][:1] == ["invalid_action"]
    assert env.sim.robots[0].idle


def test_step_after_the_end_asks_for_reset():
    env = acslam_env.parallel_env(map="small", num_robots=1, max_time_s=2.0)
    env.reset(seed=0)
    while env.agents:
        env.step({a: env.wait_action for a in env.agents})
    with pytest.raises(ValueError, match="reset"):
        env.step({})


EPISODE_DIGEST = """
import hashlib, sys
import numpy as np
import acslam_env
env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=40.0, slam="odometry")
obs, _ = env.reset(seed=11)
digest = hashlib.sha256()
while env.agents:
    actions = {}
    for a, o in obs.items():
        allowed = np.flatnonzero(o["action_mask"])
        actions[a] = int(allowed[0])
    obs, rewards, *_ = env.step(actions)
    digest.update(np.array([r.true_pose for r in env.sim.robots]).tobytes())
    digest.update(np.array(list(rewards.values())).tobytes())
print(digest.hexdigest())
"""


def test_same_seed_same_episode_in_separate_processes():
    import subprocess
    import sys

    runs = [
        subprocess.run(
            [sys.executable, "-c", EPISODE_DIGEST], capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    ]
    assert runs[0] == runs[1] and len(runs[0].strip()) == 64


def test_import_stays_light():
    import subprocess
    import sys

    code = (
        "import sys, acslam_env; heavy = [m for m in ('torch', 'stable_baselines3', "
        "'matplotlib', 'ray') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_server_path_lengths_charge_simulated_time():
    env = acslam_env.parallel_env(
        map="small", num_robots=1, max_time_s=60.0, server_time_per_point_s=0.5
    )
    obs, _ = env.reset(seed=0)
    points = env.unwrapped.server.merged_points()
    n = len(points)
    assert n >= 2
    lengths = env.unwrapped.server.path_lengths_m("robot_0", points)
    np.testing.assert_allclose(
        lengths, obs["robot_0"]["candidates"][:n, CandidateColumn.PATH_M], rtol=1e-6
    )
    assert env.unwrapped.server.points_evaluated == n
    start = env.sim.robots[0].true_pose.copy()
    env.step({"robot_0": nearest_candidate(obs["robot_0"])})
    # n points x 0.5 s: the robot starts moving only after that much server time, and the
    # next decision is not due before the server is free.
    assert env.sim.robots[0].released_s == pytest.approx(0.5 * n)
    assert env.sim.time_s >= 0.5 * n
    assert not np.allclose(env.sim.robots[0].true_pose, start)


def test_rrt_detectors_join_the_candidate_table():
    env = acslam_env.parallel_env(
        map="small",
        num_robots=2,
        max_time_s=30.0,
        frontier_detectors=("opencv", "rrt_global", "rrt_local"),
    )
    obs, _ = env.reset(seed=0)
    env.step({a: nearest_candidate(o) for a, o in obs.items()})
    assert any(len(r.frontiers.rrt_points) for r in env.sim.robots)
    grid = env.sim.robots[0].map.to_grid()
    assert still_frontier(grid, env.sim.robots[0].frontiers.rrt_points).all()
    only_rrt = acslam_env.parallel_env(
        map="small", num_robots=1, max_time_s=30.0, frontier_detectors=("rrt_global",)
    )
    obs, _ = only_rrt.reset(seed=0)
    obs, *_ = only_rrt.step({"robot_0": only_rrt.wait_action})
    assert obs["robot_0"]["candidates"][:, CandidateColumn.VALID].sum() > 0
    with pytest.raises(ValueError, match="rrt_local"):
        acslam_env.parallel_env(frontier_detectors=("sobel",))


def test_estimated_map_merge_finds_the_frames_of_the_start_poses():
    env = acslam_env.parallel_env(
        map="hospital",
        num_robots=2,
        max_time_s=60.0,
        map_merge="estimated",
        slam="perfect",
        merge_period_s=5.0,
    )
    obs, infos = env.reset(seed=0)
    while env.agents and not infos["robot_1"]["map_merged"]:
        obs, _, _, _, infos = env.step({a: nearest_candidate(o) for a, o in obs.items()})
    assert infos["robot_1"]["map_merged"], "robot_1's map was never placed"
    estimated = env.sim.merger.merge_from_local[1]
    true = env.sim.robots[1].world_from_local
    assert np.hypot(*(estimated[:2] - true[:2])) < 0.1
    assert abs(np.degrees(np.angle(np.exp(1j * (estimated[2] - true[2]))))) < 1.0


def test_candidates_record_which_robots_maps_have_them():
    env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=120.0)
    obs, _ = env.reset(seed=0)
    for _ in range(6):
        if not env.agents:
            break
        obs, *_ = env.step({a: nearest_candidate(o) for a, o in obs.items()})
    seen_by = env.decision.candidates.seen_by
    assert seen_by.shape == (len(env.decision.candidates.xy_m), 2)
    assert seen_by.any(axis=1).all()  # every candidate comes from some robot's map
    for i, agent in enumerate(env.agents):
        own = env.unwrapped.server.own_candidates(agent)
        np.testing.assert_array_equal(own, np.flatnonzero(seen_by[:, i]))


def test_multi_map_envs_share_one_state_space():
    from acslam_env.wrappers import MultiMapEnv

    env = MultiMapEnv(maps=["small", "office"], num_robots=2, max_time_s=10.0, state_map_px=8)
    space = env.state_space
    maps = set()
    for seed in range(4):
        _, infos = env.reset(seed=seed)
        maps.add(infos["robot_0"]["map"])
        assert env.state() in space and env.unwrapped.state_space == space
    assert maps == {"small", "office"}


def test_candidate_columns_name_the_table_columns():
    C = CandidateColumn
    assert [int(c) for c in C] == list(range(CANDIDATE_FEATURES))
    env = acslam_env.parallel_env(**SHORT)
    obs, infos = env.reset(seed=0)
    o, xy = obs["robot_0"], infos["robot_0"]["candidates_xy_m"]
    table, n = o["candidates"], len(xy)
    assert n > 0 and (table[:n, C.VALID] == 1).all()
    assert (table[n:] == 0).all()
    # dx, dy: the candidate in the robot's heading frame, as far away as in the world frame.
    here = o["self"][1:3]
    np.testing.assert_allclose(
        np.hypot(table[:n, C.DX], table[:n, C.DY]), np.hypot(*(xy - here).T), rtol=1e-4, atol=1e-4
    )
    allowed = np.flatnonzero(o["action_mask"][:-1])
    assert len(allowed) and (table[allowed, C.PATH_M] >= 0).all()
    assert ((table[:n, C.UNKNOWN] >= 0) & (table[:n, C.UNKNOWN] <= 1)).all()
    assert (table[:n, C.ROBOT_M] > 0).all()  # the other robot is somewhere
    assert (table[:n, C.GOAL_M] == -1).all()  # no robot has a goal yet
    assert np.isin(table[:n, C.OWN], (0, 1)).all()


# --------------------------------------------------------------- strict and forgiving inputs
def _small_env(**settings):
    env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=30.0, **settings)
    env.reset(seed=0)
    return env


def test_actions_missing_for_live_agents_are_an_error_naming_them():
    env = _small_env()
    with pytest.raises(ActionError) as err:
        env.step({"robot_0": env.wait_action})
    assert str(err.value) == (
        "no action for live agent(s) robot_1: give every live agent an action (WAIT = 32)"
    )
    with pytest.raises(ActionError, match=r"live agent\(s\) robot_0, robot_1"):
        env.step({})


def test_step_none_and_non_integer_actions_are_clear_errors():
    env = _small_env()
    with pytest.raises(ActionError) as err:
        env.step(None)
    assert str(err.value) == (
        "step() takes a dict {agent: action} for every live agent (robot_0, robot_1), got NoneType"
    )
    with pytest.raises(ActionError) as err:
        env.step({"robot_0": 1.5, "robot_1": 0})
    assert str(err.value) == "action for 'robot_0' must be an integer in [0, 32], got 1.5"
    with pytest.raises(ActionError, match="unknown agent 'robot_7'"):
        env.step({"robot_0": 0, "robot_1": 0, "robot_7": 0})


def test_numpy_integer_seeds_give_the_same_episode_as_python_ints():
    a, b = acslam_env.parallel_env(map="small"), acslam_env.parallel_env(map="small")
    obs_a, _ = a.reset(seed=np.int64(3))
    obs_b, _ = b.reset(seed=3)
    np.testing.assert_array_equal(obs_a["robot_0"]["self"], obs_b["robot_0"]["self"])
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="seed must be a non-negative integer or None"):
            a.reset(seed=bad)


def test_state_follows_pettingzoo_state_api():
    from pettingzoo.test import state_test

    settings = {"map": "small", "num_robots": 2, "max_time_s": 20.0, "state_map_px": 16}
    state_test(acslam_env.env(**settings), acslam_env.parallel_env(**settings), num_cycles=5)
    parallel = _small_env(state_map_px=16)
    assert parallel.state_space.shape == (16 * 16 + 8 * 2,)
    assert parallel.state() in parallel.state_space


def test_state_holds_the_merged_map_and_every_robots_pose_goal_and_idle_flag():
    env = _small_env(state_map_px=8)
    state = env.state()
    image, robots = state[:64].reshape(8, 8), state[64:].reshape(2, 8)
    cells = env.decision.merged.cells
    # Cell (i, j) of the state is the merged map's cell (i * H // 8, j * W // 8).
    r, c = 3 * cells.shape[0] // 8, 5 * cells.shape[1] // 8
    expected = {FREE: 1.0, OCCUPIED: 0.0}.get(int(cells[r, c]), 0.5)
    assert image[3, 5] == expected
    assert set(np.unique(image)) <= {0.0, 0.5, 1.0}
    pose = env.sim.robots[1].est_world_pose
    (x0, y0), (w, h) = env.world.origin_xy_m, env.world.size_m
    x, y = (pose[0] - x0) / w, (pose[1] - y0) / h
    np.testing.assert_allclose(
        robots[1], [x, y, np.cos(pose[2]), np.sin(pose[2]), x, y, 1.0, 0.0], rtol=1e-6, atol=1e-6
    )
    env.step({a: nearest_candidate(o) for a, o in obs_of(env).items()})
    robots = env.state()[64:].reshape(2, 8)
    for i, robot in enumerate(env.sim.robots):
        assert robots[i, 6] == float(robot.idle)
        if not robot.idle:
            np.testing.assert_allclose(
                robots[i, 4:6], (robot.goal_world_xy_m - (x0, y0)) / (w, h), rtol=1e-6
            )


def obs_of(env):
    return {a: env._observe(env.agent_index(a)) for a in env.agents}


def test_human_rendering_without_a_display_warns_once_and_never_sleeps(monkeypatch):
    import matplotlib
    import matplotlib.pyplot as plt

    matplotlib.use("Agg")
    monkeypatch.setattr(plt, "pause", lambda *_: pytest.fail("slept without a display"))
    env = acslam_env.parallel_env(map="small", num_robots=1, max_time_s=5.0, render_mode="human")
    with pytest.warns(UserWarning, match="render_mode='human' shows nothing"):
        env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second frame: no second warning
        env.step({"robot_0": env.wait_action})
