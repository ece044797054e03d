"""The protocol every coordinator follows, its base class and shared helpers.

A coordinator is the central server's goal-assignment logic over the env's services::

    coordinator = policies.make("acslam")
    coordinator.reset(env)                       # a ParallelEnv (wrappers allowed)
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(coordinator.act(obs, infos))

``act`` returns an action for every live agent: an index into the env's candidate table (the
rows of ``obs[agent]["candidates"]``, the same order as ``env.unwrapped.decision.candidates.xy_m``)
where ``obs[agent]["action_mask"]`` is 1, or WAIT (the mask's last index). Robots that are not
idle get WAIT, except at the env's retarget points (``retarget_period_s``) from a coordinator
that retargets (``retargets``): there WAIT keeps a busy robot's goal and a candidate replaces
it. A coordinator declares the env settings it needs to run as intended in ``env_settings``
(a sweep applies them under its explicit settings). In async mode the env serves at most
``server_capacity`` goals per cycle: a coordinator returns goals only for the robots it serves
this cycle (the others WAIT), so the env never drops one of its choices.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from acslam_env.errors import ACSlamError, ConfigError
from acslam_env.rollout import CoordinatorProtocol  # noqa: F401 (policies' public name)

if TYPE_CHECKING:
    from pettingzoo import ParallelEnv

    from acslam_env.env import ACSlamEnv

Observations = Mapping[str, Mapping[str, np.ndarray]]
Infos = Mapping[str, Mapping[str, Any]]

# obs["self"][IDLE] is 1 when the robot is idle (asking for a goal).
IDLE = 0


class NotResetError(ACSlamError, RuntimeError):
    """``act`` was called before ``reset(env)``."""


# --------------------------------------------------------------------------------- helpers
def wait_action(obs: Mapping[str, np.ndarray]) -> int:
    """The WAIT action of an observation: the action mask's last index."""
    return len(obs["action_mask"]) - 1


def is_idle(obs: Mapping[str, np.ndarray]) -> bool:
    """Whether the robot is idle, i.e. asking for a goal."""
    return bool(obs["self"][IDLE] > 0.5)


def allowed_candidates(obs: Mapping[str, np.ndarray]) -> np.ndarray:
    """(M,) int: indices of the candidates the mask allows (WAIT left out), ascending."""
    return np.flatnonzero(np.asarray(obs["action_mask"])[:-1])


def check_number(
    owner: str,
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    integer: bool = False,
) -> None:
    """Raise a ConfigError naming ``owner``'s parameter ``name`` unless ``value`` is a finite
    number (an int when ``integer``) in [lo, hi]."""
    is_int = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    is_num = is_int or (isinstance(value, (float, np.floating)) and np.isfinite(value))
    if integer and not is_int:
        raise ConfigError(f"{owner}: parameter {name!r} must be an integer, got {value!r}")
    if not is_num:
        raise ConfigError(f"{owner}: parameter {name!r} must be a finite number, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(
            f"{owner}: parameter {name!r} is {value!r}; allowed range: "
            f"[{lo}, {'inf' if hi is None else hi}]"
        )


def check_choice(owner: str, name: str, value: Any, choices: tuple[str, ...]) -> None:
    """Raise a ConfigError naming ``owner``'s parameter ``name`` unless it is one of ``choices``."""
    if value not in choices:
        raise ConfigError(
            f"{owner}: parameter {name!r} is {value!r}; allowed: {', '.join(choices)}"
        )


# ------------------------------------------------------------------------------ base class
class Coordinator(ABC):
    """Base class of the scripted coordinators: ``reset(env)``, then ``act(obs, infos)``.

    A subclass implements ``_choose(idle, observations, infos)``, returning goals (candidate
    indices) for some of the idle agents, and calls ``_assign(agent, k)`` for each goal as it
    is chosen, so later choices of the same decision can see it.

    A subclass with ``retargets = True`` is also given the busy robots at the env's retarget
    points (``env.decision.retarget``), in the same priority-ordered list: a goal for a busy
    one replaces its goal.

    Attributes:
        assigned_goals_xy_m: every goal this coordinator assigned in the episode, in order
            (retargets included).
        current_goals: agent -> world (x, y) [m] of the goal it is travelling to.
        env_settings: (class) env settings the method needs to run as intended, e.g.
            ``{"retarget_period_s": 3.0}``; the sweep (``evaluate.episode``) applies them under
            the job's explicit settings. Empty: the env's own.
        retargets: (class) whether it chooses for busy robots at retarget points.
    """

    name: ClassVar[str] = ""
    env_settings: ClassVar[dict[str, Any]] = {}
    retargets: ClassVar[bool] = False

    def __init__(self) -> None:
        self._env: ACSlamEnv | None = None
        self.assigned_goals_xy_m: list[np.ndarray] = []
        self.current_goals: dict[str, np.ndarray] = {}

    # ----------------------------------------------------------------------- protocol
    def reset(self, env: ParallelEnv) -> None:
        """Start an episode on ``env`` (a ParallelEnv of acslam_env, wrappers allowed); call it
        after ``env.reset``."""
        self._env = env.unwrapped
        self.assigned_goals_xy_m = []
        self.current_goals = {}
        self._on_reset()

    def act(self, observations: Observations, infos: Infos) -> dict[str, int]:
        """An action for every agent in ``observations``: goals for the robots served now,
        WAIT for every other one."""
        env = self.env
        actions = {agent: wait_action(obs) for agent, obs in observations.items()}
        for agent, obs in observations.items():
            if is_idle(obs):
                self.current_goals.pop(agent, None)  # its last goal ended
        retarget = self.retargets and env.decision.retarget
        idle = [
            a for a in self.priority_order(observations) if retarget or is_idle(observations[a])
        ]
        if idle:
            goals = self._choose(idle, observations, infos)
            for agent, k in goals.items():
                if agent not in idle:
                    raise ACSlamError(f"{self.name}: chose a goal for {agent}, which is busy")
                if not observations[agent]["action_mask"][k]:
                    raise ACSlamError(f"{self.name}: chose masked candidate {k} for {agent}")
            if env.config.coordination == "async" and len(goals) > self.capacity:
                raise ACSlamError(
                    f"{self.name}: {len(goals)} goals for a server capacity of {self.capacity}"
                )
            actions.update({agent: int(k) for agent, k in goals.items()})
        return actions

    # ----------------------------------------------------------------------- for subclasses
    @abstractmethod
    def _choose(self, idle: list[str], observations: Observations, infos: Infos) -> dict[str, int]:
        """Goals {agent: candidate index} for some of ``idle`` (in priority order; at a
        retarget point of a coordinator that ``retargets``, every live agent, busy ones
        included)."""

    def _on_reset(self) -> None:
        """Per-episode state of a subclass (its generator, counters, records)."""
        return

    @property
    def env(self) -> ACSlamEnv:
        """The unwrapped env of the episode."""
        if self._env is None:
            raise NotResetError(f"{self.name or type(self).__name__}: call reset(env) before act()")
        return self._env

    @property
    def sync(self) -> bool:
        return self.env.config.coordination == "sync"

    @property
    def capacity(self) -> int:
        """Goals the server gives out this cycle: every robot in sync mode, ``server_capacity``
        in async mode."""
        cfg = self.env.config
        return cfg.num_robots if cfg.coordination == "sync" else cfg.server_capacity

    def priority_order(self, agents: Mapping[str, Any] | list[str]) -> list[str]:
        """``agents`` by priority: robot_i before robot_j when i < j."""
        return sorted(agents, key=self.env.agent_index)

    def candidates_xy_m(self) -> np.ndarray:
        """(K', 2) world positions [m] of the candidate table rows at this decision."""
        return self.env.decision.candidates.xy_m

    def _assign(self, goals: dict[str, int], agent: str, k: int) -> None:
        """Record candidate ``k`` as ``agent``'s goal (in ``goals`` and the episode's list)."""
        xy = np.array(self.candidates_xy_m()[k], dtype=np.float64)
        goals[agent] = int(k)
        self.current_goals[agent] = xy
        self.assigned_goals_xy_m.append(xy)

    def busy_goals_xy_m(self, observations: Observations) -> list[np.ndarray]:
        """Goals of the robots still travelling (not idle) at this decision."""
        return [
            xy
            for agent, xy in self.current_goals.items()
            if agent in observations and not is_idle(observations[agent])
        ]

    @classmethod
    def parameters(cls) -> tuple[str, ...]:
        """The constructor's parameter names (what ``policies.make`` accepts)."""
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        return tuple(
            name
            for name, p in inspect.signature(cls.__init__).parameters.items()
            if name != "self" and p.kind in kinds
        )

    def __repr__(self) -> str:
        args = ", ".join(f"{p}={getattr(self, p)!r}" for p in self.parameters() if hasattr(self, p))
        return f"{type(self).__name__}({args})"


class IndependentCoordinator(Coordinator):
    """Each idle robot decides alone (``_pick``); the server serves them in priority order, as
    many as its capacity allows; a robot with nothing to choose WAITs and does not use a slot.
    With ``retargets``, at retarget points busy robots pick too (WAIT: keep the goal)."""

    def _choose(self, idle: list[str], observations: Observations, infos: Infos) -> dict[str, int]:
        goals: dict[str, int] = {}
        for agent in idle:
            if len(goals) >= self.capacity:
                break
            allowed = allowed_candidates(observations[agent])
            if len(allowed) == 0:
                continue
            k = self._pick(agent, observations[agent], allowed)
            if k is not None:
                self._assign(goals, agent, k)
        return goals

    @abstractmethod
    def _pick(self, agent: str, obs: Mapping[str, np.ndarray], allowed: np.ndarray) -> int | None:
        """A candidate index among ``allowed`` (non-empty) for ``agent``, or None (WAIT)."""
