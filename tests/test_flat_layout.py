"""The action-masking layout (``FlatLayout``) and the seeded SB3 vec env (``sb3_vec_env``): the
layout's spaces and contents, PettingZoo's API test on it, and SB3 PPO runs with ``seed=0``."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo.test import parallel_api_test

import acslam_env
from acslam_env.wrappers import FlatLayout, MultiMapEnv, flat_space

FAST = {"map": "small", "num_robots": 2, "max_time_s": 30.0, "slam": "perfect", "lidar_beams": 90}
K = 32  # max_candidates


@pytest.mark.parametrize("crop_px", [0, 6])
def test_flat_layout_passes_the_api_test_with_its_spaces(crop_px):
    env = FlatLayout(acslam_env.parallel_env(**FAST, obs_map_crop_px=crop_px))
    space = env.observation_space("robot_1")
    assert set(space.spaces) == {"observation", "action_mask"}
    size = K * 8 + 8 + crop_px * crop_px
    assert space["observation"].shape == (size,) and space["observation"].dtype == np.float32
    assert space["action_mask"].shape == (K + 1,) and space["action_mask"].dtype == np.int8
    assert env.action_space("robot_1") == spaces.Discrete(K + 1)
    parallel_api_test(env, num_cycles=5)


def test_flat_observation_is_the_env_observation_in_order():
    inner = acslam_env.parallel_env(**FAST, obs_map_crop_px=4)
    env = FlatLayout(inner)
    flat, _ = env.reset(seed=3)
    plain, _ = acslam_env.parallel_env(**FAST, obs_map_crop_px=4).reset(seed=3)
    for agent, o in plain.items():
        expected = np.concatenate(
            [o["candidates"].ravel(), o["self"], o["map"].ravel().astype(np.float32) / 255.0]
        )
        np.testing.assert_allclose(flat[agent]["observation"], expected, rtol=1e-6)
        np.testing.assert_array_equal(flat[agent]["action_mask"], o["action_mask"])
        assert env.observation_space(agent).contains(flat[agent])
    assert env.unwrapped is inner and env.possible_agents == inner.possible_agents
    # The map part of the bounds is scaled as its values are: [0, 1].
    box = env.observation_space("robot_0")["observation"]
    assert box.low[-16:].min() == 0.0 and box.high[-16:].max() == 1.0


def test_flat_layout_wraps_the_multi_map_env_and_names_a_wrong_space():
    env = FlatLayout(
        MultiMapEnv(["small", "procedural"], **{k: v for k, v in FAST.items() if k != "map"})
    )
    obs, _ = env.reset(seed=0)
    assert obs["robot_0"]["observation"].shape == (K * 8 + 8,)
    with pytest.raises(ValueError, match="a Dict with candidates, self, action_mask"):
        flat_space(spaces.Box(0, 1, (3,)))


def _ppo(env, seed=0):
    torch = pytest.importorskip("torch")
    pytest.importorskip("supersuit")
    from stable_baselines3 import PPO

    from acslam_env.wrappers import sb3_vec_env

    torch.set_num_threads(1)
    venv = sb3_vec_env(env, num_envs=2)
    assert venv.num_envs == 4  # 2 copies x 2 robots
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=8,
        batch_size=16,
        n_epochs=1,
        seed=seed,
        device="cpu",
        policy_kwargs={"net_arch": [16]},
    )
    model.learn(64)
    assert model.num_timesteps == 64
    return torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach()


def test_sb3_ppo_on_the_flat_layout_with_seed_0_is_reproducible():
    first = _ppo(FlatLayout(acslam_env.parallel_env(**FAST)))
    again = _ppo(FlatLayout(acslam_env.parallel_env(**FAST)))
    assert np.array_equal(first.numpy(), again.numpy())


def test_sb3_ppo_on_the_dict_observation_with_seed_0():
    """The README's recipe on the plain env (SuperSuit alone raises AttributeError there:
    its concatenated vec env has no seed)."""
    params = _ppo(acslam_env.parallel_env(**FAST))
    assert np.isfinite(params.numpy()).all()


def test_sb3_vec_env_is_imported_on_first_use_and_checks_num_envs():
    pytest.importorskip("supersuit")
    import acslam_env.wrappers as wrappers

    assert wrappers.sb3_vec_env.__module__ == "acslam_env.wrappers.sb3"
    with pytest.raises(acslam_env.ConfigError, match="num_envs must be an integer >= 1, got 0"):
        wrappers.sb3_vec_env(acslam_env.parallel_env(**FAST), num_envs=0)
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        _ = wrappers.nothing
