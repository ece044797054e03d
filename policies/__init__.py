"""Scripted coordinators of acslam-env: the paper's method and its baselines, one protocol.

    import acslam_env, policies
    env = acslam_env.parallel_env(map="small", num_robots=2)
    obs, infos = env.reset(seed=0)
    coordinator = policies.make("acslam")        # policies.available() lists the names
    coordinator.reset(env)
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(coordinator.act(obs, infos))

or, the same loop with listeners called after reset and every step (``acslam_env.rollout``):
``outcome = policies.run_episode(env, coordinator, seed=0, listeners=[...])``.

================  ===========================================================================
name              method
================  ===========================================================================
``acslam``        Ahmed et al., MFI 2024: merged list, PER_UNK / RAD frontier management,
                  D-optimality reward matrices, spread R - K/d², priorities, GOAL_SKIP_WAIT
``mags``          Placed & Castellanos, IROS 2021, on each robot's own frontiers (MAGS)
``frontier``      Yamauchi 1997: nearest own frontier by path length
``nearest``       nearest candidate of the merged table by path length, no coordination (the
                  demos' driver; ``frontier`` keeps to the robot's own frontiers)
``explore_lite``  m-explore's explore_lite on each robot (the paper's Frontier baseline as
                  run): cost 3 x distance - frontier size, frontiers >= 0.5 m, a blacklist
``utility``       Burgard et al., T-RO 2005: utility reduction near assigned targets
``hungarian``     optimal assignment (Kuhn 1955) on path length minus information gain
``random``        a uniformly random reachable candidate
``rl``            a model trained by ``python -m train`` or ``python -m train.marl``
                  (``make("rl", path=...)``: a model.zip, or a train.marl output folder; needs
                  torch, imported only when a model is loaded)
================  ===========================================================================

``make(name, **params)`` builds one; ``env_settings(name)`` the env settings it declares it
needs (``explore_lite``: ``retarget_period_s`` 3 s, its re-planning period); every parameter
is a constructor argument with the paper's value as its default. An unknown name or parameter
is a ``ConfigError`` (a ``ValueError``) that lists the valid ones. ``register(name, cls)`` adds a
coordinator (a trained-model adapter, say).
"""

from __future__ import annotations

import difflib
import inspect
from typing import Any

from acslam_env.cli_settings import parse_env_settings
from acslam_env.errors import ConfigError
from acslam_env.rollout import EpisodeOutcome, Transition, run_episode
from policies import management
from policies.acslam import ACSlamCoordinator
from policies.base import Coordinator, CoordinatorProtocol, NotResetError
from policies.baselines import HungarianCoordinator, RandomCoordinator, UtilityCoordinator
from policies.explore_lite import ExploreLiteCoordinator
from policies.frontier import FrontierCoordinator
from policies.mags import MAGSCoordinator
from policies.nearest import NearestCoordinator
from policies.rl import RLCoordinator

__all__ = [
    "ACSlamCoordinator",
    "Coordinator",
    "CoordinatorProtocol",
    "EpisodeOutcome",
    "ExploreLiteCoordinator",
    "FrontierCoordinator",
    "HungarianCoordinator",
    "MAGSCoordinator",
    "NearestCoordinator",
    "NotResetError",
    "RLCoordinator",
    "RandomCoordinator",
    "Transition",
    "UtilityCoordinator",
    "available",
    "env_settings",
    "make",
    "management",
    "parse_method",
    "register",
    "run_episode",
    "scripted",
]

_REGISTRY: dict[str, type[CoordinatorProtocol]] = {}


def register(name: str, cls: type[CoordinatorProtocol]) -> None:
    """Make ``cls`` (a ``Coordinator`` subclass, or any class with ``reset(env)`` and
    ``act(observations, infos)``) available to ``make`` under ``name``."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a coordinator name must be a non-empty string, got {name!r}")
    if not (callable(getattr(cls, "reset", None)) and callable(getattr(cls, "act", None))):
        raise ConfigError(f"{cls!r} has no reset(env) and act(observations, infos) methods")
    _REGISTRY[name] = cls


def available() -> tuple[str, ...]:
    """The names ``make`` accepts, sorted."""
    return tuple(sorted(_REGISTRY))


def env_settings(name: str) -> dict[str, Any]:
    """The env settings coordinator ``name`` declares it needs to run as intended (its class's
    ``env_settings``, e.g. ``{"retarget_period_s": 3.0}`` for ``explore_lite``); {} for one that
    declares none.

    Raises:
        ConfigError: an unknown name.
    """
    if name not in _REGISTRY:
        raise ConfigError(f"unknown coordinator {name!r}; available: {', '.join(available())}")
    return dict(getattr(_REGISTRY[name], "env_settings", {}))


def scripted() -> tuple[str, ...]:
    """The names ``make`` builds with no parameters (every coordinator but ``rl``, which needs
    a model file), sorted: what a sweep over "every method" runs."""
    return tuple(name for name in available() if not _required(_REGISTRY[name]))


def make(name: str, **params: Any) -> CoordinatorProtocol:
    """A new coordinator ``name`` with ``params`` for its constructor.

    Raises:
        ConfigError: unknown name (the message lists ``available()``), unknown parameter (it
            lists the coordinator's parameters), or a parameter out of its range.
    """
    if name not in _REGISTRY:
        close = difflib.get_close_matches(str(name), _REGISTRY, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown coordinator {name!r}{hint} Available: {', '.join(available())}")
    cls = _REGISTRY[name]
    valid = _parameters(cls)
    unknown = [p for p in params if p not in valid]
    if unknown:
        listed = ", ".join(valid) if valid else "none"
        raise ConfigError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))} of coordinator "
            f"{name!r}; its parameters: {listed}"
        )
    missing = [p for p in _required(cls) if p not in params]
    if missing:
        raise ConfigError(
            f"coordinator {name!r} needs the parameter(s) "
            f"{', '.join(map(repr, missing))}, e.g. make({name!r}, "
            f"{missing[0]}=...)"
        )
    return cls(**params)


def _required(cls: type[CoordinatorProtocol]) -> tuple[str, ...]:
    """The constructor's parameters that have no default."""
    signature = inspect.signature(cls.__init__).parameters
    return tuple(p for p in _parameters(cls) if signature[p].default is inspect.Parameter.empty)


def _parameters(cls: type[CoordinatorProtocol]) -> tuple[str, ...]:
    """The constructor's parameter names (``*args`` / ``**kwargs`` left out)."""
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return tuple(
        name
        for name, p in inspect.signature(cls.__init__).parameters.items()
        if name != "self" and p.kind in kinds
    )


for _cls in (
    ACSlamCoordinator,
    ExploreLiteCoordinator,
    FrontierCoordinator,
    HungarianCoordinator,
    MAGSCoordinator,
    NearestCoordinator,
    RandomCoordinator,
    RLCoordinator,
    UtilityCoordinator,
):
    register(_cls.name, _cls)
del _cls


def parse_method(spec: str) -> tuple[str, dict[str, Any]]:
    """A method spec as ``python -m evaluate --methods`` and ``python -m train baselines`` take it:
    ``"name"`` -> (name, {}); ``"name:KEY=VALUE,..."`` -> (name, {KEY: VALUE, ...}), each
    VALUE read as JSON or kept as a string (``mags:candidates=merged``); ``"name:ARG"``
    otherwise -> (name, {"path": ARG}) (``rl:runs/ppo/model.zip``)."""
    name, sep, arg = spec.partition(":")
    if not name or (sep and not arg):
        raise ConfigError(
            f"method {spec!r}: expected NAME, NAME:KEY=VALUE,... or NAME:PATH, "
            "e.g. acslam, mags:candidates=merged or rl:runs/ppo/model.zip"
        )
    if not sep:
        return name, {}
    parts = arg.split(",")
    if all("=" in part for part in parts):
        return name, parse_env_settings(parts, option=f"method {spec!r}:")
    return name, {"path": arg}
