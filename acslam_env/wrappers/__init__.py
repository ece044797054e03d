"""Wrappers for training coordinators: several maps per run, and the server as one agent.

- ``MultiMapEnv``: a ``ParallelEnv`` that draws each episode's map from a list of specs
  (presets, fixed or random procedural layouts, yaml files), with an optional map-size-free
  coverage reward. What ``python -m train ppo`` trains on, through SuperSuit.
- ``CentralEnv``: a ``gymnasium.Env`` in which each step assigns the goal of the robot the
  server is serving, ``Discrete(max_candidates)`` with ``action_masks()`` for sb3-contrib's
  ``MaskablePPO``. What ``python -m train central`` trains on.

Neither imports torch or Stable-Baselines3.
"""

from acslam_env.wrappers.central import CentralEnv, central_observation_space, served_observation
from acslam_env.wrappers.maps import REWARDS, MapSpec, MultiMapEnv, parse_map_spec

__all__ = [
    "REWARDS",
    "CentralEnv",
    "MapSpec",
    "MultiMapEnv",
    "central_observation_space",
    "parse_map_spec",
    "served_observation",
]
