"""The action-masking layout: ``{"observation": flat float32 vector, "action_mask": int8}``.

    from acslam_env.wrappers import FlatLayout
    env = FlatLayout(acslam_env.parallel_env(map="small", num_robots=3))
    obs, infos = env.reset(seed=0)
    obs["robot_0"]["observation"].shape    # (K * 8 + 8,) float32, K = max_candidates
    obs["robot_0"]["action_mask"]          # (K + 1,) int8, the last entry WAIT

The layout of PettingZoo's action-masking tutorials and of the libraries that follow them (the
classic games' ``observation`` / ``action_mask`` dicts): one flat ``Box`` for the network, and
the mask beside it.

=================  ================================  =============================================
key                space                             meaning
=================  ================================  =============================================
``observation``    Box (K·8 + 8 [+ P²],) float32     the env's ``candidates`` table (K, 8) row by
                                                     row, then ``self`` (8,), then, when
                                                     ``obs_map_crop_px`` = P > 0, the map crop
                                                     (1, P, P) row by row scaled to [0, 1]
                                                     (free 1, unknown 0.5, occupied 0)
``action_mask``    Box (K + 1,) int8 in {0, 1}       the env's ``action_mask`` (last: WAIT)
=================  ================================  =============================================

Actions, rewards, terminations, truncations and infos are the env's; ``env.unwrapped`` is the
``ACSlamEnv`` (its ``server``, ``config``). The scripted coordinators read the env's Dict
observations, so they run on the wrapped env, not on this one. ``FlatLayout.flatten(obs)`` turns
one agent's env observation into this layout, for a model trained on it that acts in the plain
env.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, cast

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

__all__ = ["FlatLayout", "flat_space"]

# The parts of the env's Dict observation that go into the flat vector, in this order.
_PARTS = ("candidates", "self", "map")
_MAP_SCALE = 1.0 / 255.0  # the crop's uint8 grey levels -> [0, 1]


class FlatLayout(BaseParallelWrapper):
    """A ``ParallelEnv`` whose observations are ``{"observation", "action_mask"}`` (see the
    module docstring).

    Args:
        env: the AC-SLAM ``ParallelEnv`` (``acslam_env.parallel_env``, ``MultiMapEnv``, or one
            wrapping them) whose observations hold ``candidates``, ``self``, ``action_mask``
            and optionally ``map``.

    Raises:
        ValueError: the env's observation space is not such a Dict.
    """

    def __init__(self, env: ParallelEnv) -> None:
        super().__init__(env)
        self._spaces = {a: flat_space(env.observation_space(a)) for a in env.possible_agents}

    def observation_space(self, agent: str) -> spaces.Dict:
        try:
            return self._spaces[agent]
        except KeyError:
            # The env's own error: it names the agent and the valid ones.
            self.env.observation_space(agent)
            raise

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict, dict]:
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._flat(observations), infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return self._flat(observations), rewards, terminations, truncations, infos

    @staticmethod
    def flatten(observation: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One agent's env observation in this layout: the parts it has, in the documented
        order."""
        parts = []
        for key in _PARTS:
            if key in observation:
                part = np.asarray(observation[key], dtype=np.float32).ravel()
                parts.append(part * np.float32(_MAP_SCALE) if key == "map" else part)
        return {
            "observation": np.concatenate(parts),
            "action_mask": np.asarray(observation["action_mask"], dtype=np.int8),
        }

    def _flat(self, observations: Mapping[str, Mapping[str, np.ndarray]]) -> dict:
        return {agent: self.flatten(obs) for agent, obs in observations.items()}


def flat_space(space: spaces.Space) -> spaces.Dict:
    """The ``{"observation", "action_mask"}`` space of an env observation space.

    Raises:
        ValueError: ``space`` is not a Dict with ``candidates``, ``self`` and ``action_mask``.
    """
    needed = ("candidates", "self", "action_mask")
    if not isinstance(space, spaces.Dict) or any(k not in space.spaces for k in needed):
        raise ValueError(
            f"FlatLayout needs an AC-SLAM observation space, a Dict with "
            f"{', '.join(needed)} (and optionally map); got {space}"
        )
    lows, highs = [], []
    for key in _PARTS:
        if key not in space.spaces:
            continue
        part = cast(spaces.Box, space.spaces[key])  # the env's parts are Boxes
        scale = _MAP_SCALE if key == "map" else 1.0
        lows.append(np.asarray(part.low, dtype=np.float32).ravel() * np.float32(scale))
        highs.append(np.asarray(part.high, dtype=np.float32).ravel() * np.float32(scale))
    mask = space.spaces["action_mask"]
    return spaces.Dict(
        {
            "observation": spaces.Box(
                np.concatenate(lows), np.concatenate(highs), dtype=np.float32
            ),
            "action_mask": spaces.Box(0, 1, shape=mask.shape, dtype=np.int8),
        }
    )
