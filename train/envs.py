"""The vectorised envs of the two ways of training.

- ``ppo``: ``MultiMapEnv`` (a ParallelEnv) -> SuperSuit ``pettingzoo_env_to_vec_env_v1`` (one
  vec slot per robot, so one shared policy acts for all) -> ``concat_vec_envs_v1`` (``num_envs``
  copies, stepped in this process) -> an SB3 ``VecEnv`` -> ``VecMonitor``.
- ``central``: ``CentralEnv`` over ``MultiMapEnv`` (a gymnasium Env, one step per served
  robot) -> SB3 ``DummyVecEnv`` of ``num_envs`` copies -> ``VecMonitor``.

Seeding: copy i is reset with ``seed + i`` at the first reset, and draws its episodes from its
own generator afterwards, so a run is a function of its seed.

Episode ends: a truncation at ``max_time_s`` is treated by PPO as a termination (no
bootstrapping). That is right here: the observation carries the elapsed share of the episode,
so the state at the time limit *is* terminal for the objective (coverage by ``max_time_s``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor
from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

from acslam_env.wrappers import CentralEnv, MultiMapEnv
from train.settings import Settings


class SeededSuperSuitVecEnv(SB3VecEnvWrapper):
    """SuperSuit's SB3 adapter with ``seed`` (SB3 calls it; SuperSuit's has none): the seed is
    kept for the next ``reset``, which resets copy i with ``seed + i``."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self._seed: int | None = None

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of the ParallelEnv behind each slot (every robot of one env shares
        it); ``render_mode`` as SB3 expects. ``indices`` are not supported (all slots)."""
        if attr_name == "render_mode":
            return [self.render_mode] * self.num_envs
        values = []
        for markov in self.venv.vec_envs:
            values += [getattr(markov.par_env, attr_name)] * markov.num_envs
        return values

    def reset(self, seed: int | None = None, options: dict | None = None) -> Any:
        seed = self._seed if seed is None else seed
        self._seed = None
        observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
        return observations


def multi_map_env(settings: Settings) -> MultiMapEnv:
    """The ParallelEnv of the run: its maps, reward and env settings."""
    return MultiMapEnv(settings.map, reward=settings.reward, **settings.env_settings())


def make_vec_env(settings: Settings) -> VecEnv:
    """The training ``VecEnv`` of ``settings.way``, monitored (episode returns in infos)."""
    if settings.way == "ppo":
        import supersuit as ss

        markov = ss.pettingzoo_env_to_vec_env_v1(multi_map_env(settings))
        # num_cpus=1: copies are stepped in turn in this process (no worker processes).
        concat = ss.concat_vec_envs_v1(markov, settings.num_envs, num_cpus=1,
                                       base_class="gymnasium")
        venv: VecEnv = SeededSuperSuitVecEnv(concat)
    else:
        venv = DummyVecEnv([lambda: CentralEnv(multi_map_env(settings))
                            for _ in range(settings.num_envs)])
    venv.seed(settings.seed)
    return VecMonitor(venv)


def env_steps(settings: Settings, venv: VecEnv, timesteps: int) -> int:
    """Decision points of the wrapped ParallelEnvs so far (all copies).

    ppo: one per ``robots`` timesteps (every robot acts at every env step); central: counted by
    the ``CentralEnv`` copies (a step of the wrapped env per served cycle, plus WAIT steps)."""
    if settings.way == "ppo":
        return timesteps // settings.robots
    return int(np.sum(venv.get_attr("env_steps")))
