"""Soak: many episodes in one process with the env's invariants (``acslam_env.testing``)
checked at every step (``evaluate.soak``). CI runs a few; ``ACSLAM_SOAK_EPISODES=60`` runs more
by hand, and ``python -m evaluate soak`` prints the figures and the memory growth."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env import testing
from evaluate import soak

SOAK_EPISODES = int(os.environ.get("ACSLAM_SOAK_EPISODES", "8"))
SOAK_MAX_TIME_S = float(os.environ.get("ACSLAM_SOAK_MAX_TIME_S", "45"))
# Coverage dips a little when later scans turn a mapped free cell unknown or occupied (see
# test_coverage_never_decreases); a larger fall in one step is a bug.
COVERAGE_DROP_TOLERANCE = soak.DEFAULT_COVERAGE_DROP_TOLERANCE


@pytest.mark.slow
def test_soak_mixed_worlds_teams_and_coordinators():
    specs = soak.schedule(SOAK_EPISODES, seed=0, max_time_s=SOAK_MAX_TIME_S)
    report = soak.soak(
        specs, episode_timeout_s=600.0, coverage_drop_tolerance=COVERAGE_DROP_TOLERANCE
    )
    assert len(report.episodes) == SOAK_EPISODES
    for result in report.episodes:
        assert result.steps >= 1
        assert result.sim_time_s <= result.spec.max_time_s + 1e-6
        assert result.terminated or result.sim_time_s >= result.spec.max_time_s - 1e-6
    if SOAK_EPISODES >= 8:
        # The schedule covers every axis within its first rounds.
        assert {e.spec.world for e in report.episodes} == {
            k if a is None else f"{k}:{a:g}" for k, a in soak.WORLDS
        }
        assert {e.spec.num_robots for e in report.episodes} == set(soak.ROBOTS)
        assert {e.spec.coordinator for e in report.episodes} == set(policies.scripted())
        assert {e.spec.coordination for e in report.episodes} == {"async", "sync"}


def test_schedule_is_deterministic_and_a_shorter_run_is_its_start():
    long = soak.schedule(20, seed=3)
    assert soak.schedule(20, seed=3) == long
    assert soak.schedule(7, seed=3) == long[:7]
    assert soak.schedule(20, seed=4) != long
    # Each value of an axis comes once in every round of that axis's length.
    assert sorted(s.num_robots for s in long[:8]) == list(soak.ROBOTS)
    names = policies.scripted()
    assert sorted(s.coordinator for s in long[: len(names)]) == sorted(names)
    assert {"acslam", "mags", "frontier", "utility", "hungarian", "random"} <= set(
        policies.scripted()
    )


def test_coverage_falls_only_a_little_and_only_when_the_map_is_corrected(tmp_path):
    # Coverage is read off a SLAM map, so it is not monotonic: a loop closure moves keyframe
    # scans (cells seen from a drifted pose change), and a noisy return can re-mark a free cell.
    # What a user can rely on: without loop closures it falls by less than 0.1 % per step, and
    # with them by less than the soak's tolerance. Episodes 2 (office:60, odometry, frontier)
    # and 8 (office:60, pose_graph, hungarian, where 4 closures come) of the mixed schedule.
    for spec in soak.schedule(9, seed=0, max_time_s=60.0)[2::6]:
        env = soak.make_env(spec, tmp_path)
        checker = testing.check_episode_invariants(
            env,
            policies.make(spec.coordinator),
            spec.seed,
            spec.label(),
            coverage_drop_tolerance=math.inf,
        )
        fall = max((drop for _, drop in checker.coverage_drops), default=0.0)
        bound = soak.DEFAULT_COVERAGE_DROP_TOLERANCE if spec.slam == "pose_graph" else 1e-3
        assert fall < bound, (spec.label(), fall)


# ------------------------------------------------------- the checker itself catches breakage
@pytest.fixture
def checked_env():
    env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=30.0)
    obs, infos = env.reset(seed=0)
    checker = testing.InvariantChecker(env, "test")
    checker.after_reset(obs, infos)
    actions = {a: env.wait_action for a in obs}
    checker.before_step(obs, actions)
    step = env.step(actions)
    checker.after_step(*step)
    return env, checker, step


def test_checker_accepts_a_real_step(checked_env):
    _, checker, _ = checked_env
    assert checker.steps == 1 and 0.0 < checker.coverage <= 1.0


def _copy_step(step):
    obs, rewards, terms, truncs, infos = step
    obs = {a: {k: v.copy() for k, v in o.items()} for a, o in obs.items()}
    infos = {a: dict(i) for a, i in infos.items()}
    return obs, dict(rewards), dict(terms), dict(truncs), infos


@pytest.mark.parametrize(
    ("breakage", "words"),
    [
        ("nan_obs", "NaN or inf"),
        ("inf_reward", "finite float"),
        ("unequal_reward", "differs between agents"),
        ("coverage_down", "coverage decreased"),
        ("time_stuck", "time did not advance"),
        ("pose_in_wall", "touches a wall"),
        ("wait_masked", "WAIT is masked out"),
        ("disagree_end", "disagree on the end"),
    ],
)
def test_checker_catches_a_broken_invariant(checked_env, breakage, words):
    env, checker, step = checked_env
    obs, rewards, terms, truncs, infos = _copy_step(step)
    for info in infos.values():
        info["time_s"] += 1.0  # a plausible next step, but for the one thing broken
    if breakage == "nan_obs":
        obs["robot_0"]["candidates"][0, 1] = np.nan
    elif breakage == "inf_reward":
        rewards = {a: math.inf for a in rewards}
    elif breakage == "unequal_reward":
        rewards["robot_1"] += 1.0
    elif breakage == "coverage_down":  # a 5 pp fall, beyond the checker's 2 % a step
        checker.coverage = 0.5
        for info in infos.values():
            info["coverage"] = 0.45
    elif breakage == "time_stuck":
        for info in infos.values():
            info["time_s"] = checker.time_s
    elif breakage == "pose_in_wall":
        env.sim.robots[0].true_pose[:2] = (0.01, 0.01)  # the building's outer wall
    elif breakage == "wait_masked":
        obs["robot_0"]["action_mask"][-1] = 0
    elif breakage == "disagree_end":
        terms["robot_0"] = True
    with pytest.raises(testing.InvariantError, match=f"test, step 2: .*{words}"):
        checker.after_step(obs, rewards, terms, truncs, infos)


def test_checker_rejects_a_masked_action(checked_env):
    env, checker, (obs, *_) = checked_env
    masked = int(np.flatnonzero(obs["robot_0"]["action_mask"] == 0)[0])
    with pytest.raises(testing.InvariantError, match="not allowed by its mask"):
        checker.before_step(obs, {"robot_0": masked, "robot_1": env.wait_action})


def test_soak_script_prints_the_figures(capsys):
    code = soak.main(
        [
            "--episodes",
            "3",
            "--map",
            "small",
            "--robots",
            "1",
            "--max-time-s",
            "10",
            "--warmup",
            "1",
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    for words in (
        "episodes: 3",
        "steps: ",
        "wall time: ",
        "peak memory (max RSS): ",
        "memory growth: ",
        "bound 64 MB: ok",
    ):
        assert words in out
