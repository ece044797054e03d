"""Training on several maps: a ``ParallelEnv`` that draws the map of each episode.

    from acslam_env.wrappers import MultiMapEnv
    env = MultiMapEnv(maps=["procedural", "hospital"], num_robots=3, reward="coverage")
    obs, infos = env.reset(seed=0)          # the same API and spaces as acslam_env.parallel_env
    env = MultiMapEnv(maps=["small:random", "office:random@600+slam"], robots=[2, 3, 4])
    env.set_curriculum(0.0)                 # 2 robots on the smallest maps only

A *map spec* is one string, ``WORLD[@AREA][+slam]``:

=====================  ==========================================================================
spec                   world of an episode
=====================  ==========================================================================
``small``              a preset's fixed layout (``acslam_env.presets()``)
``willow_garage``      a shipped real floor plan (``acslam_env.shipped_maps()``)
``hospital:7``         a procedural preset's kind and size, the layout of seed 7 (``map_seed=7``)
``hospital:random``    a procedural preset's kind and size, a fresh layout every episode
``procedural``         ``small:random``: fresh 150 m² office plans, the cheap way to generalise
``maps/lab.yaml``      a ROS map_server yaml
``office:random@600``  a procedural kind at another free area [m²] (``map_area_m2=600``), a
                       fresh layout every episode; ``@AREA`` goes with a procedural preset
                       (``office@600``: its fixed layout seed at 600 m²; ``office:7@600``)
``office:random+slam`` made ragged like a SLAM-made map (``map_style="slam"``); ``+slam`` goes
                       with any world (``willow_garage+slam``, ``maps/lab.yaml+slam``,
                       ``office:random@600+slam``)
=====================  ==========================================================================

Robots (``robots=``): one count, or several of which each episode draws one uniformly
(``agents`` are that episode's, ``possible_agents`` the largest count's: every name that may
appear); None: ``num_robots`` from the settings. The per-agent spaces do not depend on the
count; ``state_space`` and ``state()`` are the current episode's (S² + 8 R values), so with
several counts they change from episode to episode.

Curriculum (``set_curriculum(level)``, ``level`` in [0, 1], 1 until set): with the allowed
robot counts sorted, c_0 < ... < c_{m-1}, an episode draws among c_0 .. c_j, j =
floor(level (m - 1)); with the distinct sizes of the specs sorted, a_0 < ... < a_{k-1}, among
the specs of size <= a_i, i = floor(level (k - 1)). A spec's size is its free area: ``@AREA``,
else the procedural preset's own area, else the fixed map's free area (loaded once at
construction). Level 0: only the smallest count on the smallest specs; level 1: everything.

Each episode picks one spec uniformly (of those the curriculum allows), then a robot count
(only when ``robots`` has several), and for ``:random`` a layout seed, from the wrapper's own
generator (``np.random.default_rng(seed)`` made at ``reset(seed=...)``); the inner env is reset
with a seed drawn from the same generator, so a seeded reset (at a given curriculum level) gives
the same episode. Random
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
``infos[agent]["map"]`` names the episode's map (``"small:12345"`` for a random layout,
``"office:12345@600+slam"`` with an area and the style). At the
last step of an episode ``infos[agent]["final"]`` holds ``coverage``, ``explored_m2``, ``time_s``
and ``map`` of the episode's end, under a key of its own so that it survives vector envs that
merge the next episode's reset infos into the last step's (SuperSuit's do).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pettingzoo import ParallelEnv

from acslam_env.config import EnvConfig
from acslam_env.env import ACSlamEnv
from acslam_env.errors import ConfigError
from acslam_env.world import load_world, presets, procedural_presets, shipped_maps
from acslam_env.world.floorplan import AREA_RANGE_M2, preset_area_m2

__all__ = ["REWARDS", "MapSpec", "MultiMapEnv", "parse_map_spec"]

REWARDS = ("area", "coverage", "coverage_time")
# Layout seeds drawn for ``:random`` specs lie in [_RANDOM_SEED_LO, _RANDOM_SEED_HI).
_RANDOM_SEED_LO = 10_000
_RANDOM_SEED_HI = 2**31
_ALIASES = {"procedural": "small:random"}
_SLAM_SUFFIX = "+slam"


@dataclass(frozen=True)
class MapSpec:
    """One parsed map spec: a preset (fixed layout, a given seed, or random) or a yaml path."""

    name: str
    """Preset name or yaml path."""
    layout_seed: int | None = None
    """``map_seed`` of the env; None: the preset's fixed layout (or a yaml)."""
    random: bool = False
    """Draw a fresh layout seed every episode."""
    area_m2: float | None = None
    """``map_area_m2`` of the env (``@AREA``); None: the preset's own size."""
    style: str = "plan"
    """``map_style`` of the env (``+slam``: ``"slam"``)."""

    @property
    def label(self) -> str:
        """The spec as a string (``"small"``, ``"small:7"``, ``"small:random@600+slam"``)."""
        if self.random:
            world = f"{self.name}:random"
        else:
            world = self.name if self.layout_seed is None else f"{self.name}:{self.layout_seed}"
        return world + self.suffix

    @property
    def suffix(self) -> str:
        """The ``@AREA`` and ``+slam`` parts of the spec ("" when neither is given)."""
        area = "" if self.area_m2 is None else f"@{self.area_m2:g}"
        return area + (_SLAM_SUFFIX if self.style == "slam" else "")

    def settings(self, rng: np.random.Generator | None = None) -> dict[str, Any]:
        """``map`` and ``map_seed`` settings of one episode, with ``map_area_m2`` and
        ``map_style`` when the spec gives them; ``rng`` draws a random layout."""
        extra: dict[str, Any] = {}
        if self.area_m2 is not None:
            extra["map_area_m2"] = self.area_m2
        if self.style != "plan":
            extra["map_style"] = self.style
        if not self.random:
            return {"map": self.name, "map_seed": self.layout_seed, **extra}
        if rng is None:
            raise ConfigError(f"map spec {self.label!r} needs a generator to draw its layout")
        return {
            "map": self.name,
            "map_seed": int(rng.integers(_RANDOM_SEED_LO, _RANDOM_SEED_HI)),
            **extra,
        }

    def size_m2(self) -> float:
        """The spec's free area [m²] (the curriculum's order): ``@AREA``, else the procedural
        preset's own, else the fixed map's (loaded)."""
        if self.area_m2 is not None:
            return self.area_m2
        if self.name in procedural_presets():
            return preset_area_m2(self.name)
        return load_world(self.name).free_area_m2()


def parse_map_spec(spec: str) -> MapSpec:
    """Parse one map spec, ``WORLD[@AREA][+slam]`` (see the module docstring).

    Raises:
        ConfigError: not a string, an unknown preset, a bad ``:SEED``, ``@AREA`` or ``+``
            part, an area for a fixed floor plan, or a yaml that does not exist; the message
            lists what is allowed.
    """
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"a map spec must be a non-empty string, got {spec!r}")
    style = "plan"
    world = spec
    if spec.endswith(_SLAM_SUFFIX):
        style, world = "slam", spec[: -len(_SLAM_SUFFIX)]
    elif "+" in Path(spec).name:
        raise ConfigError(
            f"map spec {spec!r}: after '+' only 'slam' is allowed (a ragged, "
            "SLAM-made look: map_style='slam')"
        )
    area_m2: float | None = None
    if not world.endswith((".yaml", ".yml")) and "@" in world:
        world, _, area_text = world.rpartition("@")
        area_m2 = _parse_area(spec, area_text)
    parsed = _parse_world(spec, _ALIASES.get(world, world))
    if area_m2 is not None and parsed.name not in procedural_presets():
        raise ConfigError(
            f"map spec {spec!r}: '@AREA' sizes a procedural preset "
            f"({', '.join(procedural_presets())}); {parsed.name!r} is a fixed "
            "floor plan"
        )
    return MapSpec(parsed.name, parsed.layout_seed, parsed.random, area_m2, style)


def _parse_area(spec: str, text: str) -> float:
    """The free area [m²] of an ``@AREA`` part."""
    lo, hi = AREA_RANGE_M2
    try:
        area = float(text)
    except ValueError:
        area = math.nan
    if not (math.isfinite(area) and lo <= area <= hi):
        raise ConfigError(
            f"map spec {spec!r}: after '@' give the free area in m², a number in "
            f"[{lo:g}, {hi:g}], got {text!r}"
        )
    return area


def _parse_world(spec: str, world: str) -> MapSpec:
    """The ``WORLD`` part of a spec: a name, ``PRESET:SEED``, ``PRESET:random`` or a yaml."""
    allowed = (
        f"a map name ({', '.join(presets())}), PRESET:SEED, PRESET:random for a "
        f"procedural preset ({', '.join(procedural_presets())}), 'procedural' or the path "
        "of a map_server .yaml, each optionally followed by @AREA (a procedural preset's "
        "free area [m²]) and +slam"
    )
    if world.endswith((".yaml", ".yml")):
        if not Path(world).is_file():
            raise ConfigError(f"map spec {spec!r}: no such yaml file {world!r}")
        return MapSpec(world)
    if world in shipped_maps():
        return MapSpec(world)
    name, sep, rest = world.partition(":")
    if name in shipped_maps():
        raise ConfigError(
            f"map spec {spec!r}: {name!r} is a fixed floor plan, it has no "
            f"layout seeds; give {allowed}"
        )
    if name not in procedural_presets():
        raise ConfigError(f"map spec {spec!r}: {name!r} is not a map name; give {allowed}")
    if not sep:
        return MapSpec(name)
    if rest == "random":
        return MapSpec(name, random=True)
    if rest.isdigit():
        return MapSpec(name, layout_seed=int(rest))
    raise ConfigError(
        f"map spec {spec!r}: after ':' give a layout seed (an integer >= 0) or "
        f"'random'; allowed specs: {allowed}"
    )


class MultiMapEnv(ParallelEnv):
    """A ``ParallelEnv`` over ``ACSlamEnv`` whose map (and robot count) changes from episode
    to episode.

    Args:
        maps: map specs (one string or a sequence; see the module docstring), drawn uniformly
            per episode.
        reward: ``"area"`` (the env's reward, m²), ``"coverage"`` (percentage points of the
            reachable free area) or ``"coverage_time"`` (those, weighted by the time left).
        robots: the robot count, or several counts of which each episode draws one; None:
            ``num_robots`` of the settings.
        **settings: every other setting of ``acslam_env.parallel_env`` (not ``map`` /
            ``map_seed`` / ``map_area_m2`` / ``map_style``: they come from ``maps``; not
            ``num_robots`` with ``robots``). The per-agent observation and action spaces
            depend only on them, so they are the same for every map and count.

    Raises:
        ConfigError: a bad map spec, reward, robot count or setting (checked at construction).
    """

    metadata: ClassVar[dict[str, Any]] = {**ACSlamEnv.metadata, "name": "acslam_multimap_v0"}

    def __init__(
        self,
        maps: str | Sequence[str] = ("procedural",),
        reward: str = "area",
        robots: int | Sequence[int] | None = None,
        **settings: Any,
    ) -> None:
        for name in ("map", "map_seed", "map_area_m2", "map_style"):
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
        if robots is not None and "num_robots" in settings:
            raise ConfigError(
                "MultiMapEnv: give the robot count as robots or as num_robots, not both"
            )
        self._rng = np.random.default_rng()
        self._fixed: dict[tuple[MapSpec, int | None], ACSlamEnv] = {}
        counts = _robot_counts(robots)
        self._counts_given = counts is not None
        for n in counts or ():  # every count is a valid setting (a clear error now)
            EnvConfig.from_kwargs(**{**self.settings, "num_robots": n})
        # The first map's env with the most robots gives the spaces and possible_agents (and
        # validates the settings now).
        self._env = self._make(
            self.specs[0], np.random.default_rng(0), None if counts is None else counts[-1]
        )
        self.robot_counts: tuple[int, ...] = (
            (self._env.config.num_robots,) if counts is None else counts
        )
        """The robot counts episodes draw from, ascending."""
        self.map_label = self._label(self.specs[0], self._env)
        self.possible_agents = self._env.possible_agents[:]
        self.render_mode = self._env.render_mode
        self._coverage = 0.0
        self._sizes = tuple(spec.size_m2() for spec in self.specs)
        self.curriculum_level = 1.0
        """The curriculum's level in [0, 1] (``set_curriculum``): 1, every spec and count."""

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
        return self._env.observation_space(self._known(agent))

    def action_space(self, agent: str):
        return self._env.action_space(self._known(agent))

    def set_curriculum(self, level: float) -> None:
        """Restrict the next episodes' draws to the curriculum's ``level`` (module docstring):
        0, the smallest robot count on the smallest specs; 1, everything.

        Raises:
            ConfigError: ``level`` is not a number in [0, 1].
        """
        if (
            isinstance(level, bool)
            or not isinstance(level, (int, float, np.integer, np.floating))
            or not 0.0 <= float(level) <= 1.0
        ):
            raise ConfigError(f"curriculum level must be a number in [0, 1], got {level!r}")
        self.curriculum_level = float(level)

    def allowed(self) -> tuple[tuple[MapSpec, ...], tuple[int, ...]]:
        """The specs (in the given order) and robot counts the curriculum allows now."""
        level = self.curriculum_level
        sizes = sorted(set(self._sizes))
        largest = sizes[math.floor(level * (len(sizes) - 1))]
        specs = tuple(s for s, size in zip(self.specs, self._sizes, strict=True) if size <= largest)
        counts = self.robot_counts[: 1 + math.floor(level * (len(self.robot_counts) - 1))]
        return specs, counts

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, dict], dict[str, dict]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        specs, counts = self.allowed()
        spec = specs[int(self._rng.integers(len(specs)))]
        count = self.robot_counts[0] if self._counts_given else None
        if len(self.robot_counts) > 1:
            count = counts[int(self._rng.integers(len(counts)))]
        self._env = self._make(spec, self._rng, count)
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
                info["final"] = {
                    key: info[key] for key in ("coverage", "explored_m2", "time_s", "map")
                }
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
    def _make(self, spec: MapSpec, rng: np.random.Generator, count: int | None) -> ACSlamEnv:
        """The env of one episode on ``spec`` with ``count`` robots (None: the settings')."""
        key = (spec, count)
        if not spec.random and key in self._fixed:
            return self._fixed[key]
        robots = {} if count is None else {"num_robots": count}
        env = ACSlamEnv(**self.settings, **spec.settings(rng), **robots)
        if not spec.random:
            self._fixed[key] = env
        return env

    def _known(self, agent: str) -> str:
        """``agent`` if it is one of ``possible_agents`` (every count's per-agent spaces are
        the same: the current env's first agent stands for the ones it lacks)."""
        if agent not in self.possible_agents:
            raise ConfigError(
                f"unknown agent {agent!r}; possible agents: {', '.join(self.possible_agents)}"
            )
        return agent if agent in self._env.possible_agents else self._env.possible_agents[0]

    @staticmethod
    def _label(spec: MapSpec, env: ACSlamEnv) -> str:
        seed = env.config.map_seed
        world = spec.name if seed is None else f"{spec.name}:{seed}"
        return world + spec.suffix

    def _tag(self, infos: dict[str, dict]) -> dict[str, dict]:
        for info in infos.values():
            info["map"] = self.map_label
        return infos


def _robot_counts(robots: int | Sequence[int] | None) -> tuple[int, ...] | None:
    """The distinct robot counts of ``robots``, ascending; None for None.

    Raises:
        ConfigError: not an int >= 1 or a non-empty sequence of them.
    """
    if robots is None:
        return None
    counts = [robots] if isinstance(robots, (int, np.integer)) else robots
    if (
        isinstance(counts, (str, bytes))
        or not isinstance(counts, Sequence)
        or not counts
        or not all(
            isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1 for n in counts
        )
    ):
        raise ConfigError(
            f"robots must be a robot count (an integer >= 1) or a non-empty "
            f"sequence of them, got {robots!r}"
        )
    return tuple(sorted({int(n) for n in counts}))


def _coverage(infos: dict[str, dict]) -> float:
    """The team's coverage from any agent's info (0 when there are none)."""
    return float(next(iter(infos.values()))["coverage"]) if infos else 0.0
