"""Stable-Baselines3 vector envs over an AC-SLAM ``ParallelEnv``, seeded (needs the rl extra).

    import acslam_env
    from acslam_env.wrappers import FlatLayout, sb3_vec_env
    from stable_baselines3 import PPO

    venv = sb3_vec_env(FlatLayout(acslam_env.parallel_env(map="small", num_robots=3)),
                       num_envs=2)
    model = PPO("MultiInputPolicy", venv, seed=0).learn(10_000)

``sb3_vec_env`` is SuperSuit's recipe, ``pettingzoo_env_to_vec_env_v1`` (one vec slot per robot,
so one shared policy acts for every robot) then ``concat_vec_envs_v1`` (``num_envs`` copies
stepped in turn in this process), with seeding that works: SB3 seeds a vec env by calling its
``seed(seed)`` (``PPO(..., seed=0)`` does, at construction), and SuperSuit's concatenated env has
no ``seed`` (it raises ``AttributeError: 'ConcatVecEnv' object has no attribute 'seed'``), while
its SB3 adapter drops the seed at ``reset``. ``SeededSuperSuitVecEnv`` keeps the seed for the
next ``reset``, which resets copy i with ``seed + i``; each copy draws its later episodes from
its own generator, so a run is a function of its seed.

This module imports SuperSuit and Stable-Baselines3; ``acslam_env.wrappers`` imports it only
when one of its names is used, so ``import acslam_env`` stays light.
"""

from __future__ import annotations

from typing import Any

try:
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper
except ImportError as err:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        f"acslam_env.wrappers.sb3_vec_env needs SuperSuit and Stable-Baselines3: "
        f"pip install 'acslam-env[rl]' ({err})"
    ) from err
import numpy as np
from pettingzoo import ParallelEnv

from acslam_env.errors import ConfigError

__all__ = ["SeededSuperSuitVecEnv", "sb3_vec_env"]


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


def sb3_vec_env(
    env: ParallelEnv, num_envs: int = 1, *, seed: int | None = None, monitor: bool = True
) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` copies of ``env``, one slot per robot.

    Args:
        env: the ``ParallelEnv`` (``acslam_env.parallel_env``, ``MultiMapEnv``, ``FlatLayout``
            over either); it is copied (pickled) for each of the ``num_envs`` copies.
        num_envs: copies, stepped in turn in this process; the vec env has
            ``num_envs * num_robots`` slots.
        seed: seed of the first reset (copy i gets ``seed + i``); None: leave it to the
            algorithm (``PPO(..., seed=0)`` seeds it) or unseeded.
        monitor: wrap in SB3's ``VecMonitor`` (episode returns and lengths in the infos).

    Raises:
        ConfigError: ``num_envs`` < 1.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
        raise ConfigError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    markov = ss.pettingzoo_env_to_vec_env_v1(env)
    # num_cpus=1: copies are stepped in turn in this process (no worker processes).
    concat = ss.concat_vec_envs_v1(markov, int(num_envs), num_cpus=1, base_class="gymnasium")
    venv: VecEnv = SeededSuperSuitVecEnv(concat)
    if seed is not None:
        venv.seed(seed)
    return VecMonitor(venv) if monitor else venv
