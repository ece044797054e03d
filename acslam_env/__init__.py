"""acslam-env: multi-robot active collaborative SLAM as a PettingZoo environment.

import acslam_env
env = acslam_env.parallel_env(map="hospital", num_robots=3, coordination="async")
obs, infos = env.reset(seed=0)
"""

from acslam_env.config import EnvConfig
from acslam_env.env import ACSlamEnv, env, parallel_env, raw_env
from acslam_env.errors import (
    ACSlamError,
    ActionError,
    ConfigError,
    MapFileError,
    MapFileNotFoundError,
)
from acslam_env.profiles import profiles
from acslam_env.rollout import run_episode
from acslam_env.world import OccupancyGrid, load_map, load_world, make_preset, presets, shipped_maps

__version__ = "0.1.0"

__all__ = [
    "ACSlamEnv",
    "ACSlamError",
    "ActionError",
    "ConfigError",
    "EnvConfig",
    "MapFileError",
    "MapFileNotFoundError",
    "OccupancyGrid",
    "env",
    "load_map",
    "load_world",
    "make_preset",
    "parallel_env",
    "presets",
    "profiles",
    "raw_env",
    "run_episode",
    "shipped_maps",
]
