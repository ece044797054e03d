"""Training on several maps: a ``ParallelEnv`` that draws the map of each episode.

    from acslam_env.wrappers import MultiMapEnv
    env = MultiMapEnv(maps=["procedural", "hospital"], num_robots=3, reward="coverage")
    obs, infos = env.reset(seed=0)          # the same API and spaces as acslam_env.parallel_env

A *map spec* is one string:

=====================  ==========================================================================
spec                   world of an episode
=====================  ==========================================================================
``small``              a preset's fixed layout (``acslam_env.presets()``)
``willow_garage``      a shipped real floor plan (``acslam_env.shipped_maps()``)
``hospital:7``         a procedural preset's kind and size, the layout of seed 7 (``map_seed=7``)
``hospital:random``    a procedural preset's kind and size, a fresh layout every episode
``procedural``         ``small:random``: fresh 150 m² office plans, the cheap way to generalise
``maps/lab.yaml``      a ROS map_server yaml
=====================  ==========================================================================

Each episode picks one spec uniformly, and for ``:random`` a layout seed, from the wrapper's own
generator (``np.random.default_rng(seed)`` made at ``reset(seed=...)``); the inner env is reset
with a seed drawn from the same generator, so a seeded reset gives the same episode. Random
layout seeds are drawn from [10_000, 2³¹): the presets' fixed layouts (seeds < 10) and small
hand-picked seeds stay held out.

Reward (``reward=``): ``"area"`` is the env's own (newly explored m², minus its travel term);
``"coverage"`` is 100 × the increase of ``infos[agent]["coverage"]``, i.e. percentage points of
the reachable free area, the same scale on a 150 m² and a 2000 m² map, so one policy can train
on both. ``"coverage_time"`` weighs that increase by the share of the episode still to come,
100 · Δc_k · (T - t_k) / T for a step ending at t_k of an episode of T = ``max_time_s``: the
episode's return is then the time-averaged coverage (the area under the coverage curve, in
percentage points), which rewards exploring sooner. A decision step lasts as long as the goal
it set, so with the plain ``"coverage"`` reward a discount per step favours far goals (fewer
steps for the same area), and on a map that is fully explored before T every policy earns the
same undiscounted return; the time weight removes both. Every agent gets the same (team)
reward, as from the env.

``env.unwrapped`` is the current episode's ``ACSlamEnv`` (its ``server``, ``decision``,
``config``), so scripted coordinators and ``policies.make("rl", ...)`` run on this wrapper too.
``infos[agent]["map"]`` names the episode's map (``"small:12345"`` for a random layout). At the
last step of an episode ``infos[agent]["final"]`` holds ``coverage``, ``explored_m2``, ``time_s``
and ``map`` of the episode's end, under a key of its own so that it survives vector envs that
merge the next episode's reset infos into the last step's (SuperSuit's do).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pettingzoo import ParallelEnv

from acslam_env.env import ACSlamEnv
from acslam_env.errors import ConfigError
from acslam_env.world import presets, procedural_presets, shipped_maps

__all__ = ["REWARDS", "MapSpec", "MultiMapEnv", "parse_map_spec"]

REWARDS = ("area", "coverage", "coverage_time")
# Layout seeds drawn for ``:random`` specs lie in [_RANDOM_SEED_LO, _RANDOM_SEED_HI).
_RANDOM_SEED_LO = 10_000
_RANDOM_SEED_HI = 2**31
_ALIASES = {"procedural": "small:random"}


@dataclass(frozen=True)
class MapSpec:
    """One parsed map spec: a preset (fixed layout, a given seed, or random) or a yaml path."""

    name: str
    """Preset name or yaml path."""
    layout_seed: int | None = None
    """``map_seed`` of the env; None: the preset's fixed layout (or a yaml)."""
    random: bool = False
    """Draw a fresh layout seed every episode."""

    @property
    def label(self) -> str:
        """The spec as a string (``"small"``, ``"small:7"``, ``"small:random"``)."""
        if self.random:
            return f"{self.name}:random"
        return self.name if self.layout_seed is None else f"{self.name}:{self.layout_seed}"

    def settings(self, rng: np.random.Generator | None = None) -> dict[str, Any]:
        """``map`` and ``map_seed`` settings of one episode; ``rng`` draws a random layout."""
        if not self.random:
            return {"map": self.name, "map_seed": self.layout_seed}
        if rng is None:
            raise ConfigError(f"map spec {self.label!r} needs a generator to draw its layout")
        return {"map": self.name,
                "map_seed": int(rng.integers(_RANDOM_SEED_LO, _RANDOM_SEED_HI))}


def parse_map_spec(spec: str) -> MapSpec:
    """Parse one map spec (see the module docstring).

    Raises:
        ConfigError: not a string, an unknown preset, a bad ``:SEED`` part, or a yaml that does
            not exist; the message lists what is allowed.
    """
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"a map spec must be a non-empty string, got {spec!r}")
    spec = _ALIASES.get(spec, spec)
    allowed = (f"a map name ({', '.join(presets())}), PRESET:SEED, PRESET:random for a "
               f"procedural preset ({', '.join(procedural_presets())}), 'procedural' or the path "
               "of a map_server .yaml")
    if spec.endswith((".yaml", ".yml")):
        if not Path(spec).is_file():
            raise ConfigError(f"map spec {spec!r}: no such yaml file")
        return MapSpec(spec)
    if spec in shipped_maps():
        return MapSpec(spec)
    name, sep, rest = spec.partition(":")
    if name in shipped_maps():
        raise ConfigError(f"map spec {spec!r}: {name!r} is a fixed floor plan, it has no "
                          f"layout seeds; give {allowed}")
    if name not in procedural_presets():
        raise ConfigError(f"map spec {spec!r}: {name!r} is not a map name; give {allowed}")
    if not sep:
        return MapSpec(name)
    if rest == "random":
        return MapSpec(name, random=True)
    if rest.isdigit():
        return MapSpec(name, layout_seed=int(rest))
    raise ConfigError(f"map spec {spec!r}: after ':' give a layout seed (an integer >= 0) or "
                      f"'random'; allowed specs: {allowed}")


class MultiMapEnv(ParallelEnv):
    """A ``ParallelEnv`` over ``ACSlamEnv`` whose map changes from episode to episode.

    Args:
        maps: map specs (one string or a sequence; see the module docstring), drawn uniformly
            per episode.
        reward: ``"area"`` (the env's reward, m²), ``"coverage"`` (percentage points of the
            reachable free area) or ``"coverage_time"`` (those, weighted by the time left).
        **settings: every other setting of ``acslam_env.parallel_env`` (not ``map`` /
            ``map_seed``: they come from ``maps``). The observation and action spaces depend
            only on them, so they are the same for every map.

    Raises:
        ConfigError: a bad map spec, reward, or setting (checked at construction).
    """

    metadata: ClassVar[dict[str, Any]] = {**ACSlamEnv.metadata, "name": "acslam_multimap_v0"}

    def __init__(self, maps: str | Sequence[str] = ("procedural",), reward: str = "area",
                 **settings: Any) -> None:
        for name in ("map", "map_seed"):
            if name in settings:
                raise ConfigError(f"MultiMapEnv takes its maps from 'maps'; do not give {name!r}")
        if reward not in REWARDS:
            raise ConfigError(f"reward is {reward!r}; allowed: {', '.join(REWARDS)}")
        specs = [maps] if isinstance(maps, str) else list(maps)
        if not specs:
            raise ConfigError("maps is empty; give at least one map spec")
        self.specs = tuple(parse_map_spec(s) for s in specs)
        self.reward = reward
        self.settings = dict(settings)
        self._rng = np.random.default_rng()
        self._fixed: dict[MapSpec, ACSlamEnv] = {}
        # The first map's env gives the spaces (and validates the settings now).
        self._env = self._make(self.specs[0], np.random.default_rng(0))
        self.map_label = self._label(self.specs[0], self._env)
        self.possible_agents = self._env.possible_agents[:]
        self.render_mode = self._env.render_mode
        self._coverage = 0.0

    # ----------------------------------------------------------------------- API
    @property
    def agents(self) -> list[str]:
        return self._env.agents

    @agents.setter
    def agents(self, value: list[str]) -> None:  # ParallelEnv's __init__ contract; not used
        self._env.agents = value

    @property
    def unwrapped(self) -> ACSlamEnv:
        """The current episode's env."""
        return self._env

    def observation_space(self, agent: str):
        return self._env.observation_space(agent)

    def action_space(self, agent: str):
        return self._env.action_space(agent)

    def reset(self, seed: int | None = None,
              options: dict | None = None) -> tuple[dict[str, dict], dict[str, dict]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        spec = self.specs[int(self._rng.integers(len(self.specs)))]
        self._env = self._make(spec, self._rng)
        self.map_label = self._label(spec, self._env)
        obs, infos = self._env.reset(seed=int(self._rng.integers(2**31)), options=options)
        self._coverage = _coverage(infos)
        return obs, self._tag(infos)

    def step(self, actions: dict[str, int]):
        obs, rewards, terminations, truncations, infos = self._env.step(actions)
        if self.reward in ("coverage", "coverage_time"):
            coverage = _coverage(infos)
            team = 100.0 * (coverage - self._coverage)
            self._coverage = coverage
            if self.reward == "coverage_time":
                horizon_s = self._env.config.max_time_s
                time_s = float(next(iter(infos.values()))["time_s"]) if infos else horizon_s
                team *= max(horizon_s - time_s, 0.0) / horizon_s
            rewards = {agent: float(team) for agent in rewards}
        infos = self._tag(infos)
        if any(terminations.values()) or any(truncations.values()):
            for info in infos.values():
                info["final"] = {key: info[key] for key in ("coverage", "explored_m2", "time_s",
                                                            "map")}
        return obs, rewards, terminations, truncations, infos

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()
        for env in self._fixed.values():
            env.close()

    @property
    def state_space(self):
        """The same on every map (``ACSlamEnv.state``: positions as shares of the extent)."""
        return self._env.state_space

    def state(self) -> np.ndarray:
        return self._env.state()

    # ----------------------------------------------------------------- internals
    def _make(self, spec: MapSpec, rng: np.random.Generator) -> ACSlamEnv:
        if not spec.random and spec in self._fixed:
            return self._fixed[spec]
        env = ACSlamEnv(**self.settings, **spec.settings(rng))
        if not spec.random:
            self._fixed[spec] = env
        return env

    @staticmethod
    def _label(spec: MapSpec, env: ACSlamEnv) -> str:
        seed = env.config.map_seed
        return spec.name if seed is None else f"{spec.name}:{seed}"

    def _tag(self, infos: dict[str, dict]) -> dict[str, dict]:
        for info in infos.values():
            info["map"] = self.map_label
        return infos


def _coverage(infos: dict[str, dict]) -> float:
    """The team's coverage from any agent's info (0 when there are none)."""
    return float(next(iter(infos.values()))["coverage"]) if infos else 0.0
