"""Wrappers for training coordinators: several maps per run, the server as one agent, the
action-masking layout, and seeded Stable-Baselines3 vector envs.

- ``MultiMapEnv``: a ``ParallelEnv`` that draws each episode's map from a list of specs
  (presets, shipped maps, fixed or random procedural layouts, yaml files), with an optional
  map-size-free coverage reward. What ``python -m train ppo`` trains on, through SuperSuit.
- ``CentralEnv``: a ``gymnasium.Env`` in which each step assigns the goal of the robot the
  server is serving, ``Discrete(max_candidates)`` with ``action_masks()`` for sb3-contrib's
  ``MaskablePPO``. What ``python -m train central`` trains on.
- ``FlatLayout``: a ``ParallelEnv`` whose observations are ``{"observation": flat float32,
  "action_mask": int8}``, the layout of PettingZoo's action-masking tutorials.
- ``sb3_vec_env`` (and its ``SeededSuperSuitVecEnv``): SuperSuit's vec-env recipe, one slot per
  robot, seeded so that ``PPO(..., seed=0)`` works. These two need the rl extra (SuperSuit,
  Stable-Baselines3) and are imported on first use.

Importing this package imports neither torch, Stable-Baselines3 nor SuperSuit.
"""

from typing import Any

from acslam_env.wrappers.central import CentralEnv, central_observation_space, served_observation
from acslam_env.wrappers.flat import FlatLayout, flat_space
from acslam_env.wrappers.multi_map import REWARDS, MapSpec, MultiMapEnv, parse_map_spec

__all__ = [
    "REWARDS",
    "CentralEnv",
    "FlatLayout",
    "MapSpec",
    "MultiMapEnv",
    "central_observation_space",
    "flat_space",
    "parse_map_spec",
    "served_observation",
]
# Imported on first use (they import SuperSuit and Stable-Baselines3): not in ``__all__``, so
# ``from acslam_env.wrappers import *`` works without the rl extra.
_LAZY = {
    "SeededSuperSuitVecEnv": "acslam_env.wrappers.sb3",
    "sb3_vec_env": "acslam_env.wrappers.sb3",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
