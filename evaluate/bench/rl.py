"""Section ``rl``: decisions per second of the central wrapper (``acslam_env.wrappers.CentralEnv``
over ``MultiMapEnv``, as ``python -m train central`` builds it) on ``hospital``, env only: each
step takes a random valid action from ``action_masks()`` (no PPO). One process, then two copies
in SB3's ``SubprocVecEnv`` (``forkserver`` start method where the platform has it, else
``spawn``), unpinned so that each copy may have a core; the masks are fetched with
``env_method("action_masks")`` as ``MaskablePPO`` does. A decision is one ``step`` of a copy;
decisions/s = decisions / wall time of the steps (process start and the first reset left out)."""

from __future__ import annotations

import functools
import importlib
import multiprocessing
import time
from typing import Any

import numpy as np

from .common import (
    SEED,
    SIM_MAP,
    SIM_ROBOTS,
    TARGET_RL_DECISIONS_PER_S,
    TARGET_RL_VEC_DECISIONS_PER_S,
    Budget,
    all_cores,
)
from .figures import Figure, Report, Target

VEC_ENVS = 2
# train/ beside evaluate/, as imported: train.settings from a checkout, acslam_train.settings
# once installed (pyproject.toml's package-dir maps acslam_evaluate and acslam_train).
TRAIN_SETTINGS = __package__.replace("evaluate.bench", "train.settings")


def central_env(time_s: float):
    """The central wrapper of ``python -m train central`` (its default settings) on ``SIM_MAP``
    with ``time_s`` [s] episodes; module level, so that ``SubprocVecEnv`` can pickle it."""
    from acslam_env.wrappers import CentralEnv, MultiMapEnv

    Settings = importlib.import_module(TRAIN_SETTINGS).Settings
    settings = Settings(algorithm="central", map=[SIM_MAP], robots=SIM_ROBOTS, max_time_s=time_s)
    return CentralEnv(MultiMapEnv(settings.map, reward=settings.reward, **settings.env_settings()))


def random_valid(mask: np.ndarray, rng: np.random.Generator) -> int:
    """A uniformly drawn index where ``mask`` is true."""
    return int(rng.choice(np.flatnonzero(mask)))


def one_process(time_s: float, episodes: int) -> tuple[int, float]:
    """(decisions, wall [s]) of ``episodes`` episodes of one env in this process."""
    env = central_env(time_s)
    rng = np.random.default_rng(SEED)
    decisions, wall = 0, 0.0
    for episode in range(episodes):
        env.reset(seed=SEED + episode)
        start = time.perf_counter()
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(random_valid(env.action_masks(), rng))
            decisions += 1
            done = terminated or truncated
        wall += time.perf_counter() - start
    env.close()
    return decisions, wall


def vectorised(time_s: float, steps: int) -> tuple[int, float]:
    """(decisions, wall [s]) of ``steps`` steps of a ``SubprocVecEnv`` of ``VEC_ENVS`` copies
    (each step is one decision of every copy; finished copies reset themselves)."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    venv = SubprocVecEnv([functools.partial(central_env, time_s)] * VEC_ENVS, start_method=method)
    try:
        venv.seed(SEED)
        venv.reset()
        rng = np.random.default_rng(SEED)
        start = time.perf_counter()
        for _ in range(steps):
            masks = venv.env_method("action_masks")
            venv.step(np.array([random_valid(m, rng) for m in masks]))
        wall = time.perf_counter() - start
    finally:
        venv.close()
    return steps * VEC_ENVS, wall


def bench_rl(budget: Budget, report: Report) -> None:
    report.section(
        f"rl: central wrapper on '{SIM_MAP}', {SIM_ROBOTS} robots, "
        f"{budget.rl_time_s:g} s episodes, random valid actions (env only, no PPO)"
    )
    decisions, wall = one_process(budget.rl_time_s, budget.rl_episodes)
    per_s = decisions / wall if wall > 0 else None
    short = report.quick
    report.add(
        Figure(
            "rl.central_decisions_per_s",
            "central wrapper: decisions/s, one process",
            per_s,
            "1/s",
            Target(">=", TARGET_RL_DECISIONS_PER_S),
            runs=decisions,
            shortened=short,
            judged=not short,
            note=f"{decisions} decisions in {budget.rl_episodes} episode(s), "
            f"{decisions / max(budget.rl_episodes, 1):.0f} per episode",
        )
    )
    value: float | None = None
    note: dict[str, Any] | str
    try:
        with all_cores() as cores:
            done, vec_wall = vectorised(budget.rl_time_s, max(decisions // budget.rl_episodes, 1))
        value = done / vec_wall if vec_wall > 0 else None
        note = f"{done} decisions over {VEC_ENVS} processes on {cores} CPU(s)"
    except Exception as err:  # the figure is reported missing, with the reason
        note = f"missing: SubprocVecEnv failed ({type(err).__name__}: {err})"
    report.add(
        Figure(
            "rl.central_vec_decisions_per_s",
            f"central wrapper: decisions/s, SubprocVecEnv x{VEC_ENVS}",
            value,
            "1/s",
            Target(">=", TARGET_RL_VEC_DECISIONS_PER_S),
            runs=1,
            shortened=short,
            judged=not short,
            note=note,
        )
    )
