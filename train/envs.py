"""The vectorised envs of the two ways of training.

- ``ppo``: ``MultiMapEnv`` (a ParallelEnv) -> ``acslam_env.wrappers.sb3_vec_env``: SuperSuit
  ``pettingzoo_env_to_vec_env_v1`` (one vec slot per robot, so one shared policy acts for all)
  -> ``concat_vec_envs_v1`` (``num_envs`` copies, stepped in this process) -> a seeded SB3
  ``VecEnv`` -> ``VecMonitor``.
- ``central``: ``CentralEnv`` over ``MultiMapEnv`` (a gymnasium Env, one step per served
  robot; with several ``--robots`` each episode draws its count) -> SB3 ``DummyVecEnv`` of
  ``num_envs`` copies (``SubprocVecEnv`` with ``--subprocesses``: one process each) ->
  ``VecMonitor``. ``venv.env_method("set_curriculum", level)`` reaches every copy's
  ``MultiMapEnv`` (``CentralEnv.set_curriculum``).

Seeding: copy i is reset with ``seed + i`` at the first reset, and draws its episodes from its
own generator afterwards, so a run is a function of its seed.

Episode ends: a truncation at ``max_time_s`` is treated by PPO as a termination (no
bootstrapping). That is right here: the observation carries the elapsed share of the episode,
so the state at the time limit *is* terminal for the objective (coverage by ``max_time_s``).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

from acslam_env.wrappers import CentralEnv, MultiMapEnv, sb3_vec_env

from .settings import Settings


def multi_map_env(settings: Settings) -> MultiMapEnv:
    """The ParallelEnv of the run: its maps, reward, robot counts and env settings."""
    env_settings = settings.env_settings()
    if len(settings.robot_counts) == 1:
        return MultiMapEnv(settings.map, reward=settings.reward, **env_settings)
    env_settings.pop("num_robots")
    return MultiMapEnv(
        settings.map, reward=settings.reward, robots=settings.robot_counts, **env_settings
    )


def make_vec_env(settings: Settings) -> VecEnv:
    """The training ``VecEnv`` of ``settings.algorithm``, monitored (episode returns in infos)."""
    if settings.algorithm == "ppo":
        return sb3_vec_env(multi_map_env(settings), settings.num_envs, seed=settings.seed)

    def make() -> CentralEnv:
        return CentralEnv(multi_map_env(settings), hand_points=settings.hand_points)

    vec = SubprocVecEnv if settings.subprocesses else DummyVecEnv
    venv = vec([make] * settings.num_envs)
    venv.seed(settings.seed)
    return VecMonitor(venv)


def env_steps(settings: Settings, venv: VecEnv, timesteps: int, resumed_steps: int = 0) -> int:
    """Decision points of the wrapped ParallelEnvs so far (all copies).

    ppo: one per ``robots`` timesteps (every robot acts at every env step); central: counted by
    the ``CentralEnv`` copies (a step of the wrapped env per served cycle, plus WAIT steps),
    which count from 0 in each process, so a resumed run adds ``resumed_steps``, the count its
    checkpoint recorded."""
    if settings.algorithm == "ppo":
        return timesteps // settings.num_robots
    return resumed_steps + int(np.sum(venv.get_attr("env_steps")))
