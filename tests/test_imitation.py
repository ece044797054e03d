"""The warm start of RL training: acslam's choices on the server's env (the expert), their
Minari dataset, and behaviour cloning of the candidate policy on it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")
pytest.importorskip("minari")

from acslam_env.frontiers.columns import CandidateColumn as Col
from acslam_env.wrappers import CentralEnv
from acslam_env.wrappers.central import hand_counts
from policies.management import manage_frontiers
from train.imitation import (
    AcslamExpert,
    clone,
    discounted_returns,
    record,
)
from train.settings import Settings

SETTINGS = Settings(
    algorithm="central",
    map=["small"],
    robots=2,
    max_time_s=90.0,
    max_candidates=32,
    hand_points=True,
    env=["profile=ahmed2024", "slam=perfect", "lidar_beams=90"],
    reward="coverage",
)


def test_discounted_returns_by_hand():
    # G_2 = 2; G_1 = 0 + 0.5 * 2 = 1; G_0 = 1 + 0.5 * 1 = 1.5
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 0.0, 2.0]), 0.5), [1.5, 1.0, 2.0])


def test_the_expert_hands_the_management_count_and_takes_the_best_reward():
    env = CentralEnv(
        hand_points=True,
        map="small",
        num_robots=2,
        max_time_s=90.0,
        profile="ahmed2024",
        slam="perfect",
        lidar_beams=90,
        max_candidates=32,
    )
    expert = AcslamExpert()
    obs, _ = env.reset(seed=1)
    base = env.env.unwrapped
    table = obs["candidates"]
    reachable = np.flatnonzero((table[:, Col.VALID] > 0) & (table[:, Col.PATH_M] >= 0))
    kept = manage_frontiers(
        base.server.merged_map(), base.decision.candidates.xy_m[reachable]
    ).keep.sum()
    action = expert(env, obs)
    counts = hand_counts(32)
    # The smallest power-of-two count that holds the management's points.
    assert counts[action] >= kept > (counts[action - 1] if action > 1 else 0)
    obs, *_ = env.step(action)
    handed = np.flatnonzero(obs["action_mask"])
    goal = expert(env, obs)
    # No goal assigned before: the spread changes nothing, the best reward wins.
    assert goal == handed[np.argmax(obs["reward"][handed])]
    np.testing.assert_array_equal(expert.assigned_xy_m[0], base.decision.candidates.xy_m[goal])


# minari's DataCollector drops its TemporaryDirectory objects (rmtree, not cleanup()): a
# ResourceWarning, shown only under -W default.
@pytest.mark.filterwarnings("ignore:Implicitly cleaning up <TemporaryDirectory:ResourceWarning")
def test_a_recorded_minari_dataset_is_cloned_by_the_policy(tmp_path):
    from sb3_contrib import MaskablePPO

    from policies.rl.network import MaskableCandidatePolicy
    from train.envs import multi_map_env

    dataset = record(SETTINGS, 2, tmp_path / "minari")
    assert dataset.total_episodes == 2 and (tmp_path / "minari").is_dir()
    episode = next(dataset.iterate_episodes())
    phases = episode.observations["phase"][:-1, 0]
    assert set(np.unique(phases)) == {0.0, 1.0}  # counts and goals, in turn
    env = CentralEnv(multi_map_env(SETTINGS), hand_points=True)
    model = MaskablePPO(MaskableCandidatePolicy, env, n_steps=16, seed=0, device="cpu")
    before = clone(model.policy, dataset, 0.99, epochs=0)
    after = clone(model.policy, dataset, 0.99, epochs=100, batch_size=64)
    assert after["samples"] == dataset.total_steps
    # From a near-uniform policy to most of the expert's choices (some are ties the features
    # cannot tell apart), and a value head that learnt the returns' scale.
    assert after["accuracy"] >= max(0.6, before["accuracy"] + 0.3)
    assert after["value_mse"] < 50.0
