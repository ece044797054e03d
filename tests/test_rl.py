"""RL training path: the wrappers (several maps, the server as one agent), the candidate-scoring
policy (set equivariance, busy robots give no policy gradient), the model file and its errors,
and smoke runs of ``python -m train`` both ways that save, reload and evaluate the model."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import acslam_env
import policies
from acslam_env import ConfigError
from acslam_env.frontiers.columns import CandidateColumn as Col
from acslam_env.wrappers import CentralEnv, MultiMapEnv, parse_map_spec, served_observation

FAST = {"num_robots": 2, "max_time_s": 30.0, "slam": "perfect", "lidar_beams": 90}


# ------------------------------------------------------------------------------ wrappers
def test_wrappers_and_policies_import_without_torch():
    code = (
        "import sys, acslam_env.wrappers, policies; print([m for m in ('torch', "
        "'stable_baselines3', 'sb3_contrib', 'supersuit') if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_map_specs():
    assert parse_map_spec("small").settings() == {"map": "small", "map_seed": None}
    assert parse_map_spec("hospital:7").settings() == {"map": "hospital", "map_seed": 7}
    spec = parse_map_spec("procedural")
    assert spec.random and spec.name == "small" and spec.label == "small:random"
    a = spec.settings(np.random.default_rng(3))
    assert a == spec.settings(np.random.default_rng(3)) and a["map_seed"] >= 10_000
    for bad, words in (
        ("smal", ["'smal'", "small"]),
        ("small:x", ["layout seed", "random"]),
        ("nowhere.yaml", ["no such yaml"]),
    ):
        with pytest.raises(ConfigError) as err:
            parse_map_spec(bad)
        assert all(w in str(err.value) for w in words)
    assert parse_map_spec("willow_garage").settings() == {"map": "willow_garage", "map_seed": None}
    with pytest.raises(ConfigError) as err:
        parse_map_spec("aws_hospital:3")
    assert str(err.value).startswith(
        "map spec 'aws_hospital:3': 'aws_hospital' is a fixed "
        "floor plan, it has no layout seeds; give a map name ("
    )
    with pytest.raises(ConfigError, match="map_seed"):
        MultiMapEnv(["small"], map_seed=3)
    with pytest.raises(ConfigError, match="allowed: area, coverage"):
        MultiMapEnv(["small"], reward="m2")


def test_map_specs_carry_an_area_and_the_slam_style():
    spec = parse_map_spec("office:random@600+slam")
    assert (spec.name, spec.random, spec.area_m2, spec.style) == ("office", True, 600.0, "slam")
    assert spec.label == "office:random@600+slam"
    drawn = spec.settings(np.random.default_rng(3))
    assert drawn["map_area_m2"] == 600.0 and drawn["map_style"] == "slam"
    assert (
        drawn["map_seed"]
        == parse_map_spec("office:random").settings(np.random.default_rng(3))["map_seed"]
    )
    assert parse_map_spec("office@600").settings() == {
        "map": "office",
        "map_seed": None,
        "map_area_m2": 600.0,
    }
    assert parse_map_spec("hospital:7@450.5").label == "hospital:7@450.5"
    assert parse_map_spec("willow_garage+slam").settings() == {
        "map": "willow_garage",
        "map_seed": None,
        "map_style": "slam",
    }
    assert parse_map_spec("procedural+slam").label == "small:random+slam"
    for bad, words in (
        ("office:random@abc", ["after '@'", "[50, 20000]"]),
        ("office@10", ["after '@'", "'10'"]),
        ("willow_garage@600", ["'@AREA'", "fixed floor plan"]),
        ("office+ragged", ["only 'slam'"]),
        ("office@600+slam+slam", ["after '@'"]),
    ):
        with pytest.raises(ConfigError) as err:
            parse_map_spec(bad)
        assert all(w in str(err.value) for w in words), str(err.value)
    for name in ("map_area_m2", "map_style"):
        with pytest.raises(ConfigError, match=name):
            MultiMapEnv(["small"], **{name: "slam" if name == "map_style" else 300.0})


def test_an_area_and_style_spec_makes_that_world():
    env = MultiMapEnv(["small:random@100+slam"], **FAST)
    _, infos = env.reset(seed=0)
    seed = env.unwrapped.config.map_seed
    assert infos["robot_0"]["map"] == f"small:{seed}@100+slam"
    np.testing.assert_array_equal(
        env.unwrapped.world.cells,
        acslam_env.load_world("small", map_seed=seed, map_area_m2=100.0, map_style="slam").cells,
    )


def _robots_free(settings: dict) -> dict:
    return {k: v for k, v in settings.items() if k != "num_robots"}


def test_multi_map_env_draws_robot_counts_within_the_curriculum():
    specs = ["small", "small:random@300", "open_plan:random@200"]
    env = MultiMapEnv(specs, robots=[4, 2, 3, 2], **_robots_free(FAST))
    assert env.robot_counts == (2, 3, 4)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2", "robot_3"]
    assert env.curriculum_level == 1.0

    def draws(level: float, seeds: range) -> set[tuple[str, int]]:
        env.set_curriculum(level)
        seen = set()
        for seed in seeds:
            _, infos = env.reset(seed=seed)
            n = len(env.agents)
            assert env.unwrapped.config.num_robots == n and set(infos) == set(env.agents)
            assert set(env.agents) <= set(env.possible_agents)
            seen.add(
                (
                    env.unwrapped.config.map
                    + (env.map_label.partition("@")[1] and "@" + env.map_label.partition("@")[2]),
                    n,
                )
            )
        return seen

    # Sizes 150 (small), 300, 200 m²: distinct sorted [150, 200, 300]; counts [2, 3, 4].
    # Level 0 and 0.49 (floor(0.98) = 0): the smallest spec, the smallest count.
    assert draws(0.0, range(4)) == {("small", 2)}
    assert draws(0.49, range(4)) == {("small", 2)}
    # Level 0.5: sizes <= 200 (small, open_plan@200), counts 2 and 3.
    half = draws(0.5, range(12))
    assert {m for m, _ in half} == {"small", "open_plan@200"}
    assert {n for _, n in half} == {2, 3}
    # Level 1: everything.
    full = draws(1.0, range(24))
    assert {m for m, _ in full} == {"small", "open_plan@200", "small@300"}
    assert {n for _, n in full} == {2, 3, 4}
    # A seeded reset at a level is one episode.
    env.set_curriculum(0.5)
    a = env.reset(seed=5)[0]
    label, n = env.map_label, len(env.agents)
    b = env.reset(seed=5)[0]
    assert (env.map_label, len(env.agents)) == (label, n)
    np.testing.assert_array_equal(a["robot_0"]["candidates"], b["robot_0"]["candidates"])
    # The per-agent spaces are the same for every count.
    assert env.observation_space("robot_3") == env.observation_space("robot_0")
    for bad in (1.5, -0.1, "high", True):
        with pytest.raises(ConfigError, match="curriculum level"):
            env.set_curriculum(bad)
    for robots in (0, [], [2, 0], "3"):
        with pytest.raises(ConfigError, match="robots must be"):
            MultiMapEnv(["small"], robots=robots, **_robots_free(FAST))
    with pytest.raises(ConfigError, match="not both"):
        MultiMapEnv(["small"], robots=2, **FAST)
    with pytest.raises(ConfigError, match="num_robots"):
        MultiMapEnv(["small"], robots=[2, 40], **_robots_free(FAST))


def test_one_robot_count_draws_the_episodes_num_robots_draws():
    a = MultiMapEnv(["procedural", "small"], **FAST)
    b = MultiMapEnv(["procedural", "small"], robots=2, **_robots_free(FAST))
    for seed in range(3):
        oa, _ = a.reset(seed=seed)
        ob, _ = b.reset(seed=seed)
        assert a.map_label == b.map_label and a.agents == b.agents
        np.testing.assert_array_equal(oa["robot_0"]["candidates"], ob["robot_0"]["candidates"])


def test_central_env_follows_the_episodes_robot_count():
    env = CentralEnv(MultiMapEnv(["small"], robots=[1, 3], **_robots_free(FAST)))
    seen = set()
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        n = env.env.unwrapped.config.num_robots
        assert env.num_robots == n
        seen.add(n)
        assert env.observation_space.contains(obs)
        served = int(env.env.unwrapped.agent_index(env.served_agent))
        assert obs["served"][0] == pytest.approx(served / (n - 1) if n > 1 else 0.0)
    assert seen == {1, 3}
    env.set_curriculum(0.0)
    env.reset(seed=0)
    assert env.num_robots == 1
    with pytest.raises(ConfigError, match="no curriculum"):
        CentralEnv(map="small", **FAST).set_curriculum(0.5)


def test_multi_map_env_draws_maps_reproducibly_with_a_coverage_reward():
    env = MultiMapEnv(["procedural", "small"], reward="coverage", **FAST)
    parallel_api_test(env, num_cycles=5)
    labels = []
    for seed in range(16):
        obs, infos = env.reset(seed=seed)
        labels.append(infos["robot_0"]["map"])
        assert env.unwrapped.config.map == "small"
    assert "small" in labels and len(set(labels)) >= 3  # the fixed layout and fresh ones
    first = env.reset(seed=4)[0]["robot_0"]["candidates"]
    np.testing.assert_array_equal(first, env.reset(seed=4)[0]["robot_0"]["candidates"])
    # The reward is 100 x the coverage gained, and the last step reports the episode's end.
    obs, infos = env.reset(seed=1)
    coverage, total = infos["robot_0"]["coverage"], 0.0
    coordinator = policies.make("frontier")
    coordinator.reset(env)
    while env.agents:
        obs, rewards, _, _, infos = env.step(coordinator.act(obs, infos))
        assert len(set(rewards.values())) == 1
        total += rewards["robot_0"]
    final = infos["robot_0"]["final"]
    assert final["coverage"] == infos["robot_0"]["coverage"] > coverage
    assert total == pytest.approx(100 * (final["coverage"] - coverage), abs=1e-6)


def test_coverage_time_return_is_the_time_weighted_coverage_gain():
    # Σ_k 100 Δc_k (T - t_k) / T, from the infos alone: earlier gains weigh more.
    env = MultiMapEnv(["small"], reward="coverage_time", **FAST)
    horizon_s = env.unwrapped.config.max_time_s
    obs, infos = env.reset(seed=2)
    coverage, total, expected = infos["robot_0"]["coverage"], 0.0, 0.0
    coordinator = policies.make("frontier")
    coordinator.reset(env)
    while env.agents:
        obs, rewards, _, _, infos = env.step(coordinator.act(obs, infos))
        total += rewards["robot_0"]
        now = infos["robot_0"]
        expected += 100 * (now["coverage"] - coverage) * (horizon_s - now["time_s"]) / horizon_s
        coverage = now["coverage"]
    assert expected > 0 and total == pytest.approx(expected, abs=1e-9)


# The candidate and self features are unbounded on purpose (lengths and positions in m);
# gymnasium's check_env calls infinite bounds "probably too low / too high".
UNBOUNDED_FEATURES = pytest.mark.filterwarnings(
    "ignore:.*A Box observation space (minimum|maximum) value is:UserWarning"
)


@pytest.mark.parametrize("coordination", ["sync", "async"])
@UNBOUNDED_FEATURES
def test_central_env_passes_check_env_and_always_has_an_action(coordination):
    env = CentralEnv(MultiMapEnv(["small"], reward="coverage", coordination=coordination, **FAST))
    check_env(env, skip_render_check=True)
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=2)
    served, steps, done = [], 0, False
    while not done:
        mask = env.action_masks()
        assert mask.any() and env.observation_space.contains(obs)
        np.testing.assert_array_equal(mask, obs["action_mask"].astype(bool))
        served.append((env.env.unwrapped.sim.time_s, info["served"]))
        obs, _, terminated, truncated, info = env.step(int(rng.choice(np.flatnonzero(mask))))
        done, steps = terminated or truncated, steps + 1
    assert steps >= 4 and env.env_steps >= 2
    if coordination == "sync":
        # One cycle serves the idle robots in index order.
        for (t0, a0), (t1, a1) in itertools.pairwise(served):
            if t0 == t1:
                assert a0 < a1
    with pytest.raises(acslam_env.ActionError, match="episode is over"):
        env.step(0)


def test_handed_rows_take_the_most_unknown_reachable_points_ties_by_path():
    from acslam_env.wrappers.central import hand_mask, handed_rows

    table = np.zeros((6, 8), np.float32)
    table[:4, Col.UNKNOWN] = [0.2, 0.9, 0.9, 0.95]
    table[:4, Col.PATH_M] = [5.0, 7.0, 3.0, 1.0]
    allowed = np.array([1, 1, 1, 0, 0, 0], np.int8)  # row 3 is unreachable
    np.testing.assert_array_equal(handed_rows(table, allowed, 2), [2, 1])
    np.testing.assert_array_equal(handed_rows(table, allowed, 8), [2, 1, 0])
    # Counts (0, 1, 2, 4, 8, 16, 32) for K = 32: up to the first that covers the reachable.
    for reachable, allowed_counts in ((0, 1), (1, 2), (3, 4), (4, 4), (5, 5), (32, 7)):
        mask = hand_mask(np.arange(32) < reachable, 32)
        np.testing.assert_array_equal(mask, np.arange(32) < allowed_counts)


@UNBOUNDED_FEATURES
def test_handing_points_charges_the_server_per_point_and_waits_for_its_answer():
    env = CentralEnv(
        hand_points=True,
        map="small",
        num_robots=2,
        max_time_s=120.0,
        profile="ahmed2024",
        slam="perfect",
        lidar_beams=90,
    )
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    server, now = env.env.unwrapped.server, env.env.unwrapped.sim.time_s
    assert obs["phase"][0] == 0 and obs["server"][2:].tolist() == pytest.approx([2.4, 6.7])
    assert obs["server"][0] == 0.0  # free at the first decision
    table = obs["candidates"]
    reachable = int(((table[:, Col.VALID] > 0) & (table[:, Col.PATH_M] >= 0)).sum())
    assert reachable >= 2
    obs, reward, *_ = env.step(2)  # HAND_COUNTS[2] = 2 points
    assert reward == 0.0 and obs["phase"][0] == 1 and obs["handed"].sum() == 2
    assert server.points_evaluated == 2
    # The answer takes the fixed cost and 2.4 s per point: 6.7 + 2 x 2.4 = 11.5 s.
    assert obs["server"][0] == pytest.approx(11.5)
    handed = np.flatnonzero(obs["handed"])
    np.testing.assert_array_equal(np.flatnonzero(obs["action_mask"]), handed)
    assert (obs["reward"][handed] != 0).all() and (np.delete(obs["reward"], handed) == 0).all()
    goal = int(handed[np.argmax(obs["reward"][handed])])
    robot = env.env.unwrapped.sim.robots[0]
    env.step(goal)
    # Released when the server has answered, plus the controller's 1.5 s of ROS time, 1.5 / 0.27
    # s of the env's clock (real_time_factor).
    assert not robot.idle and robot.released_s == pytest.approx(now + 11.5 + 1.5 / 0.27)
    # Count 0: no service, no charge; the robot chooses among all it can reach.
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(0)
    assert server.points_evaluated == 0 and obs["phase"][0] == 1
    assert obs["handed"].sum() == 0 and obs["action_mask"].sum() == reachable


def test_central_observation_counts_goals_given_earlier_in_the_cycle():
    env = acslam_env.parallel_env(map="small", coordination="sync", **FAST)
    obs, _ = env.reset(seed=0)
    xy = env.decision.candidates.xy_m
    mine = obs["robot_1"]
    plain = served_observation(mine, 1, 2, xy)
    np.testing.assert_array_equal(plain["candidates"], mine["candidates"])
    assert plain["served"][0] == 1.0 and plain["action_mask"].shape == (32,)
    pending = served_observation(mine, 1, 2, xy, [xy[0]])
    assert pending["candidates"][0, Col.GOAL_M] == 0.0  # that goal is taken
    d = np.hypot(*(xy - xy[0]).T)
    np.testing.assert_allclose(pending["candidates"][: len(xy), Col.GOAL_M], d, atol=1e-5)


# ------------------------------------------------------------------------------ policy
@pytest.fixture(scope="module")
def th():
    return pytest.importorskip("torch")


def make_policy(th, k=12, wait=True, crop=0, maskable=False):
    from gymnasium import spaces

    from policies.rl.network import CandidatePolicy, MaskableCandidatePolicy

    obs = {
        "candidates": spaces.Box(-np.inf, np.inf, (k, 8), np.float32),
        "self": spaces.Box(-np.inf, np.inf, (8,), np.float32),
        "action_mask": spaces.Box(0, 1, (k + wait,), np.int8),
    }
    if crop:
        obs["map"] = spaces.Box(0, 255, (1, crop, crop), np.uint8)
    cls = MaskableCandidatePolicy if maskable else CandidatePolicy
    th.manual_seed(0)
    return cls(spaces.Dict(obs), spaces.Discrete(k + wait), lambda _: 3e-4)


@pytest.mark.parametrize("coordination", ["sync", "async"])
def test_a_hand_points_model_runs_the_same_as_coordinator_and_in_training(th, coordination):
    """The coordinator replays CentralEnv's two steps per robot: the same episode."""
    from sb3_contrib import MaskablePPO

    from policies.rl import RLCoordinator
    from policies.rl.network import MaskableCandidatePolicy

    settings = dict(
        map="small",
        num_robots=2,
        max_time_s=90.0,
        profile="ahmed2024",
        slam="perfect",
        lidar_beams=90,
        max_candidates=16,
        coordination=coordination,
    )
    central = CentralEnv(hand_points=True, **settings)
    th.manual_seed(3)
    model = MaskablePPO(MaskableCandidatePolicy, central, n_steps=16, seed=3, device="cpu")
    obs, _ = central.reset(seed=5)
    done, counts = False, []
    while not done:
        action, _ = model.predict(obs, action_masks=central.action_masks(), deterministic=True)
        if obs["phase"][0] == 0:
            counts.append(int(action))
        obs, _, terminated, truncated, info = central.step(int(action))
        done = terminated or truncated
    trained = central.env.unwrapped
    env = acslam_env.parallel_env(**settings)
    coordinator = RLCoordinator.from_model(model)
    obs, infos = env.reset(seed=5)
    coordinator.reset(env)
    assert coordinator.hand_points
    while env.agents:
        obs, _, _, _, infos = env.step(coordinator.act(obs, infos))
    assert len(counts) >= 3 and 0 < env.server.points_evaluated == trained.server.points_evaluated
    assert env.server.requests == trained.server.requests
    np.testing.assert_array_equal(env.sim.robots[1].true_pose, trained.sim.robots[1].true_pose)
    assert infos["robot_0"]["coverage"] == info["coverage"]


def random_obs(k, n, busy=False, wait=True, crop=0, seed=0, batch=4):
    rng = np.random.default_rng(seed)
    table = np.zeros((batch, k, 8), np.float32)
    table[:, :n, Col.VALID] = 1
    table[:, :n, Col.DX : Col.DY + 1] = rng.normal(0, 5, (batch, n, 2))
    table[:, :n, Col.PATH_M] = np.where(
        rng.random((batch, n)) < 0.2, -1, rng.uniform(1, 20, (batch, n))
    )
    table[:, :n, Col.UNKNOWN] = rng.random((batch, n))
    table[:, :n, Col.ROBOT_M] = rng.uniform(0, 10, (batch, n))
    table[:, :n, Col.GOAL_M] = -1
    table[:, :n, Col.OWN] = rng.random((batch, n)) < 0.5
    own = rng.normal(0, 1, (batch, 8)).astype(np.float32)
    own[:, 0] = 0.0 if busy else 1.0
    mask = np.zeros((batch, k + wait), np.int8)
    if not busy:
        mask[:, :n] = table[:, :n, Col.PATH_M] >= 0
    if wait:
        mask[:, -1] = 1
    obs = {"candidates": table, "self": own, "action_mask": mask}
    if crop:
        obs["map"] = rng.integers(0, 256, (batch, 1, crop, crop), dtype=np.uint8)
    return obs


def probabilities(policy, obs):
    tensors, _ = policy.obs_to_tensor(obs)
    with __import__("torch").no_grad():
        return policy.get_distribution(tensors).distribution.probs.numpy()


@pytest.mark.parametrize("crop", [0, 16])
def test_permuting_candidates_permutes_the_probabilities(th, crop):
    k, n = 12, 9
    policy = make_policy(th, k, crop=crop)
    with th.no_grad():  # sharper scores than the near-uniform initial ones
        policy.scorer.psi[-1].weight.mul_(300.0)
    obs = random_obs(k, n, crop=crop)
    perm = np.random.default_rng(1).permutation(k)
    shuffled = {
        **obs,
        "candidates": obs["candidates"][:, perm],
        "action_mask": np.concatenate(
            [obs["action_mask"][:, perm], obs["action_mask"][:, k:]], axis=1
        ),
    }
    p, q = probabilities(policy, obs), probabilities(policy, shuffled)
    np.testing.assert_allclose(q[:, :k], p[:, perm], atol=1e-6)
    np.testing.assert_allclose(q[:, k], p[:, k], atol=1e-6)  # WAIT
    assert p[:, :k].std() > 1e-3  # the test is not vacuous
    assert np.all(p[obs["action_mask"] == 0] == 0)  # masked: never chosen
    values = [policy.predict_values(policy.obs_to_tensor(o)[0]) for o in (obs, shuffled)]
    np.testing.assert_allclose(values[0].detach().numpy(), values[1].detach().numpy(), atol=1e-5)


def test_one_network_scores_any_number_of_candidates(th):
    from policies.rl.network import CandidateScorer

    th.manual_seed(0)
    scorer = CandidateScorer(has_wait=True, use_map=False)
    for k, n in ((4, 3), (32, 20), (100, 57)):
        obs = {
            key: th.as_tensor(v, dtype=th.float32) for key, v in random_obs(k, n, batch=3).items()
        }
        logits, values = scorer(obs)
        assert logits.shape == (3, k + 1) and values.shape == (3, 1)
        probs = th.softmax(logits, -1)
        assert th.all(probs[obs["action_mask"] == 0] == 0)
        assert th.allclose(probs.sum(-1), th.ones(3))


def test_busy_robots_contribute_no_policy_gradient(th):
    """A busy robot may only WAIT: log-prob and entropy are 0 exactly and have zero gradient,
    whatever the advantage, while its value loss still trains the value head."""
    policy = make_policy(th)
    tensors, _ = policy.obs_to_tensor(random_obs(12, 9, busy=True, batch=8))
    actions = th.full((8,), 12)
    advantages = th.randn(8) * 10
    old_log_prob = th.zeros(8)
    values, log_prob, entropy = policy.evaluate_actions(tensors, actions)
    assert th.all(log_prob == 0) and th.all(entropy == 0)
    ratio = th.exp(log_prob - old_log_prob)
    clipped = th.clamp(ratio, 0.8, 1.2)
    policy_loss = -th.min(advantages * ratio, advantages * clipped).mean() - 0.01 * entropy.mean()
    policy.zero_grad()
    policy_loss.backward()
    grads = [p.grad for p in policy.parameters() if p.grad is not None]
    assert all(th.all(g == 0) for g in grads)
    # Idle robots do get a policy gradient; and the value loss reaches the network either way.
    policy.zero_grad()
    idle, _ = policy.obs_to_tensor(random_obs(12, 9, busy=False, batch=8))
    _, log_prob, _ = policy.evaluate_actions(idle, th.full((8,), 12))
    (-(advantages * log_prob).mean()).backward()
    assert any(th.any(p.grad != 0) for p in policy.parameters() if p.grad is not None)
    policy.zero_grad()
    values, _, _ = policy.evaluate_actions(tensors, actions)
    ((values.squeeze(-1) - 5.0) ** 2).mean().backward()
    assert any(th.any(p.grad != 0) for p in policy.scorer.value_head.parameters())


def test_maskable_policy_without_wait_applies_both_masks(th):
    policy = make_policy(th, k=10, wait=False, maskable=True)
    obs = random_obs(10, 8, wait=False, batch=2)
    tensors, _ = policy.obs_to_tensor(obs)
    extra = obs["action_mask"].astype(bool).copy()
    extra[:, np.argmax(extra[0])] = False  # the env forbids one more
    with th.no_grad():
        probs = policy.get_distribution(tensors, action_masks=extra).distribution.probs.numpy()
    assert probs.shape == (2, 10) and np.all(probs[~extra] == 0)
    np.testing.assert_allclose(probs.sum(-1), 1.0, rtol=1e-6)


# ------------------------------------------------------------------------------ model files
def test_bad_model_files_name_the_path_and_the_problem(tmp_path):
    missing = tmp_path / "nope.zip"
    with pytest.raises(policies.rl.ModelFileNotFoundError) as err:
        policies.make("rl", path=missing)
    assert str(missing) in str(err.value) and isinstance(err.value, FileNotFoundError)
    text = tmp_path / "notes.zip"
    text.write_text("hello")
    with pytest.raises(policies.rl.ModelFileError, match="not a zip"):
        policies.make("rl", path=text)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("readme.txt", "x")
    with pytest.raises(policies.rl.ModelFileError, match="not a Stable-Baselines3 model"):
        policies.make("rl", path=other)
    future = tmp_path / "future.zip"
    with zipfile.ZipFile(future, "w") as z:
        z.writestr("data", "{}")
        z.writestr("policy.pth", "")
        z.writestr("acslam.json", json.dumps({"format": "acslam-rl/9"}))
    with pytest.raises(policies.rl.ModelFileError, match="acslam-rl/9"):
        policies.make("rl", path=future)


COMMITTED_MODELS = sorted((Path(__file__).parents[1] / "models").glob("*.zip"))


@pytest.mark.parametrize("path", COMMITTED_MODELS, ids=lambda p: p.stem)
def test_each_committed_model_loads_and_takes_a_decision(th, path):
    """``models/*.zip`` pickle their policy class under the module it had when they were
    saved (``policies.rl_policy``): the loader maps it to ``policies.rl.network``'s."""
    from policies.rl.network import CandidatePolicy, MaskableCandidatePolicy

    coordinator = policies.make("rl", path=path)
    assert isinstance(coordinator.model.policy, (CandidatePolicy, MaskableCandidatePolicy))
    trained = coordinator.metadata["settings"]
    env = acslam_env.parallel_env(
        map="small",
        coordination=trained["coordination"],
        max_candidates=trained["max_candidates"],
        obs_map_crop_px=trained.get("obs_map_crop_px", 0),
        **FAST,
    )
    obs, infos = env.reset(seed=0)
    coordinator.reset(env)
    actions = coordinator.act(obs, infos)
    assert set(actions) == set(env.agents)
    assert any(a != env.unwrapped.wait_action for a in actions.values())


K128_MODEL = Path(__file__).parents[1] / "models" / "central_hand_points_ahmed2024_gae1.zip"


@pytest.mark.parametrize("k", [32, 64])
def test_a_k128_model_acts_on_an_env_with_another_k_and_fewer_robots(th, k):
    """The candidate network scores the env's own table: a committed K = 128, 3-robot model
    takes valid, masked goals for a whole episode on K = 32 and 64 with 2 robots."""
    coordinator = policies.make("rl", path=K128_MODEL)
    assert coordinator.metadata["settings"]["max_candidates"] == 128
    env = acslam_env.parallel_env(
        map="small",
        num_robots=2,
        coordination="async",
        max_time_s=120.0,
        max_candidates=k,
        slam="perfect",
        lidar_beams=90,
    )
    obs, infos = env.reset(seed=0)
    coordinator.reset(env)
    goals = 0
    while env.agents:
        actions = coordinator.act(obs, infos)
        for agent, action in actions.items():
            assert 0 <= action <= k and obs[agent]["action_mask"][action], (agent, action)
        goals += sum(a != env.unwrapped.wait_action for a in actions.values())
        obs, _, _, _, infos = env.step(actions)
    assert goals >= 4 and infos["robot_0"]["coverage"] > 0.3


def test_the_rows_scores_are_the_same_whether_the_table_has_32_or_128_rows(th):
    """One state of the env with K = 32 and with K = 128 (fewer than 32 candidates: the same
    rows, padded): the model gives the rows present the same count and goal scores, and the
    same value."""
    from acslam_env.wrappers.central import HandedPoints, server_vector, with_hand_keys

    model = policies.rl.load_model(K128_MODEL)[0]
    scored = []
    for k in (32, 128):
        env = acslam_env.parallel_env(
            map="small",
            num_robots=2,
            max_candidates=k,
            **{key: FAST[key] for key in ("slam", "lidar_beams")},
        )
        obs, _ = env.reset(seed=0)
        base = env.unwrapped
        served = served_observation(
            obs["robot_0"], 0, 2, base.decision.candidates.xy_m, server=server_vector(base, 2)
        )
        reachable = served["action_mask"].copy()
        rows = np.flatnonzero(reachable)  # all handed, each with its reward
        reward = np.zeros(k, np.float32)
        reward[rows] = np.linspace(1.0, 5.0, len(rows))
        handed = np.zeros(k, np.int8)
        handed[rows] = 1
        phases = [
            with_hand_keys(dict(served), reachable, None),
            with_hand_keys(dict(served), reachable, HandedPoints(rows, reward, handed)),
        ]
        with th.no_grad():
            scored.append(
                [
                    model.policy.scorer(
                        {key: th.as_tensor(v[None]).float() for key, v in o.items()}
                    )
                    for o in phases
                ]
            )
        valid = served["candidates"][:, Col.VALID] > 0.5
    n = int(valid.sum())
    assert 3 <= n < 32 and not valid[32:].any() and len(rows) >= 3
    (short, long) = scored
    assert short[1][0][0, rows].std() > 1e-4  # the goal scores differ: the test is not vacuous
    for (logits_32, value_32), (logits_128, value_128) in zip(short, long, strict=True):
        np.testing.assert_allclose(
            logits_32[0, :n].numpy(), logits_128[0, :n].numpy(), rtol=1e-5, atol=1e-5
        )
        np.testing.assert_allclose(value_32.numpy(), value_128.numpy(), rtol=1e-5, atol=1e-5)
    # The counts (0, 1, 2, ..., 32) of the K = 32 env are the first of the K = 128 model's.
    allowed = short[0][0][0] > -1e7
    assert allowed[:7].any() and not allowed[7:].any()


def test_a_model_that_cannot_be_mapped_onto_the_env_is_a_mismatch_error(th):
    coordinator = policies.make("rl", path=K128_MODEL)
    for settings, words in (
        ({"num_robots": 4}, ["num_robots", "at most 3 robots", "the env has 4"]),
        ({"obs_map_crop_px": 16}, ["obs_map_crop_px", "trained with 0", "has 16"]),
    ):
        env = acslam_env.parallel_env(map="small", **{**FAST, **settings})
        env.reset(seed=0)
        with pytest.raises(policies.rl.ModelMismatchError) as err:
            coordinator.reset(env)
        assert all(w in str(err.value) for w in words), str(err.value)


def test_cli_help_comes_from_the_settings_docstrings():
    from train.settings import Settings, field_docs, parse, parser

    docs = field_docs(Settings)
    assert "robot decisions for ppo" in docs["timesteps"]
    assert "--eval-maps" in parser().format_help()
    settings, given = parse(["central", "--map", "small", "hospital:random", "--robots", "4"])
    assert (settings.algorithm, settings.map, settings.robots) == (
        "central",
        ["small", "hospital:random"],
        [4],
    )
    assert given == {"map", "robots"}
    with pytest.raises(ConfigError, match="NAME=VALUE"):
        parse(["ppo", "--env", "slam"])


# ------------------------------------------------------------------------------ smoke runs
SMOKE = [
    "--map",
    "procedural",
    "--robots",
    "2",
    "--max-time-s",
    "30",
    "--env",
    "slam=perfect",
    "lidar_beams=90",
    "--num-envs",
    "2",
    "--n-epochs",
    "2",
    "--eval-maps",
    "small",
    "--eval-episodes",
    "1",
    "--eval-baselines",
    "frontier",
]


def smoke(way, out, timesteps, n_steps, batch, extra=()):
    pytest.importorskip("torch")
    pytest.importorskip("sb3_contrib")
    pytest.importorskip("supersuit")
    from train import main

    start = time.perf_counter()
    main(
        [
            way,
            *SMOKE,
            "--timesteps",
            str(timesteps),
            "--n-steps",
            str(n_steps),
            "--batch-size",
            str(batch),
            "--checkpoint-every",
            str(timesteps // 2),
            "--eval-every",
            str(timesteps // 2),
            "--out",
            str(out),
            *extra,
        ]
    )
    return time.perf_counter() - start


def evaluate_one_episode(path, coordination):
    coordinator = policies.make("rl", path=path)
    env = acslam_env.parallel_env(map="small", coordination=coordination, **FAST)
    obs, infos = env.reset(seed=1000)
    coordinator.reset(env)
    goals = 0
    while env.agents:
        actions = coordinator.act(obs, infos)
        for agent, a in actions.items():
            assert obs[agent]["action_mask"][a]
        obs, _, _, _, infos = env.step(actions)
        goals += sum(e["kind"] == "goal_assigned" for i in infos.values() for e in i["events"])
    assert goals >= 2 and infos["robot_0"]["coverage"] > 0.2
    return coordinator


def test_smoke_train_decentralised_ppo_save_reload_evaluate_resume(tmp_path, capsys):
    out = tmp_path / "ppo"
    wall = smoke("ppo", out, 512, 64, 128)
    print(f"ppo smoke: 512 timesteps in {wall:.1f} s")
    for name in (
        "model.zip",
        "settings.json",
        "eval.csv",
        "baselines.csv",
        "episodes.csv",
        "learning_curve.png",
    ):
        assert (out / name).is_file(), name
    assert len(list((out / "checkpoints").glob("model_*.zip"))) == 2
    assert any((out / "tb").glob("*/events.out.tfevents.*"))
    coordinator = evaluate_one_episode(out / "model.zip", "async")
    assert coordinator.metadata["kind"] == "decentralised"
    assert coordinator.metadata["settings"]["num_robots"] == 2
    # A model trained with K = 32 acts on an env with K = 16; not on more robots.
    env = acslam_env.parallel_env(map="small", max_candidates=16, **FAST)
    obs, infos = env.reset(seed=0)
    coordinator.reset(env)
    for agent, action in coordinator.act(obs, infos).items():
        assert obs[agent]["action_mask"][action]
    env = acslam_env.parallel_env(map="small", **{**FAST, "num_robots": 3})
    env.reset(seed=0)
    with pytest.raises(policies.rl.ModelMismatchError) as err:
        coordinator.reset(env)
    assert "num_robots: the model was trained with at most 2 robots" in str(err.value)
    # --resume continues from the latest checkpoint to the new total.
    from train import main

    capsys.readouterr()
    assert main(["ppo", "--out", str(out), "--resume", "--timesteps", "700"]) == 0
    # 188 more asked, a rollout is 64 steps x 4 slots: one more rollout, to 768.
    assert (
        "[train] --timesteps 700 is rounded up to 768: PPO learns in whole rollouts of 256 "
        "timesteps, --n-steps 64 x 4 vec slots (--num-envs 2 x 2 robots)\n"
        in capsys.readouterr().out
    )
    record = policies.rl.read_metadata(out / "model.zip")
    assert record["timesteps"] == 768 and record["way"] == "ppo"


@pytest.mark.slow
def test_smoke_train_central_maskable_ppo_save_reload_evaluate(tmp_path):
    out = tmp_path / "central"
    wall = smoke("central", out, 512, 128, 128, ["--coordination", "sync"])
    print(f"central smoke: 512 timesteps in {wall:.1f} s")
    assert (out / "model.zip").is_file() and (out / "learning_curve.png").is_file()
    rows = (out / "eval.csv").read_text().splitlines()
    assert len(rows) == 3  # header, the midway and the final evaluation
    for coordination in ("sync", "async"):
        coordinator = evaluate_one_episode(out / "model.zip", coordination)
        assert coordinator.metadata["kind"] == "central"
        assert coordinator.metadata["algorithm"] == "MaskablePPO"
