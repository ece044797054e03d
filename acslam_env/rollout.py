"""One episode of a coordinator on an env: the loop every harness of the project runs.

    result = acslam_env.run_episode(env, coordinator, seed=0, listeners=[checker, probe])
    result.decisions, result.infos["robot_0"]["coverage"]

``run_episode`` resets the env with ``seed`` and the coordinator on it, then steps the env
with the coordinator's actions until no agent is left. A *listener* is any callable taking one
``Transition``: it is called once after the resets (``transition.decision == 0``) and once after
every ``env.step``, and must only read (the invariant checker of ``acslam_env.testing``, a
coverage sampler, a progress line). An exception a listener raises ends the episode there and
propagates.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from pettingzoo import ParallelEnv

__all__ = ["CoordinatorProtocol", "EpisodeOutcome", "Listener", "Transition", "run_episode"]


@runtime_checkable
class CoordinatorProtocol(Protocol):
    """What the loop (and the evaluation harness) relies on: scripted coordinators
    (``policies``) and trained ones alike."""

    def reset(self, env: ParallelEnv) -> None: ...

    def act(
        self, observations: Mapping[str, Mapping[str, Any]], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, int]: ...


@dataclass(frozen=True)
class Transition:
    """What the env returned at one point of an episode.

    Attributes:
        decision: decision points answered so far: 0 after ``reset``, ``k`` after the k-th
            ``env.step``.
        actions: the actions the coordinator sent to that step, per agent (empty after reset).
        observations: per live agent, as ``env.step`` returned them.
        infos: per agent; ``infos[a]["time_s"]`` is the simulated time [s].
        rewards, terminations, truncations: per agent (empty after reset).
    """

    decision: int
    actions: Mapping[str, int]
    observations: Mapping[str, Mapping[str, Any]]
    infos: Mapping[str, Mapping[str, Any]]
    rewards: Mapping[str, float] = field(default_factory=dict)
    terminations: Mapping[str, bool] = field(default_factory=dict)
    truncations: Mapping[str, bool] = field(default_factory=dict)

    @property
    def after_reset(self) -> bool:
        """Whether this is the state right after ``reset`` (no step taken yet)."""
        return self.decision == 0

    @property
    def terminated(self) -> bool:
        """Whether the episode ended by termination (explored, or nowhere to go) at this step."""
        return any(self.terminations.values())

    @property
    def truncated(self) -> bool:
        """Whether the episode ended by its time limit (``max_time_s``) at this step."""
        return any(self.truncations.values())


Listener = Callable[[Transition], None]
"""Called with every ``Transition`` of an episode; it must not change the env."""


@dataclass(frozen=True)
class EpisodeOutcome:
    """How an episode ended.

    Attributes:
        decisions: env steps taken (decision points answered).
        last: the final ``Transition`` (the reset one when the episode took no step).
    """

    decisions: int
    last: Transition

    @property
    def observations(self) -> Mapping[str, Mapping[str, Any]]:
        return self.last.observations

    @property
    def infos(self) -> Mapping[str, Mapping[str, Any]]:
        """Per agent, the infos of the final step (``time_s`` [s], ``coverage``, ...)."""
        return self.last.infos

    @property
    def terminated(self) -> bool:
        return self.last.terminated

    @property
    def truncated(self) -> bool:
        return self.last.truncated


def run_episode(
    env: ParallelEnv,
    coordinator: CoordinatorProtocol,
    seed: int | None,
    listeners: Iterable[Listener] = (),
) -> EpisodeOutcome:
    """Run one episode of ``coordinator`` on ``env`` (a ParallelEnv of acslam_env, wrappers
    allowed), reset with ``seed``, to its end.

    Args:
        env: the env; ``env.reset(seed=seed)`` starts the episode.
        coordinator: anything with ``reset(env)`` and ``act(observations, infos)``.
        seed: the env's reset seed; None keeps its generator going.
        listeners: callables given every ``Transition``, in this order: after the resets, then
            after every step.

    Returns:
        the number of decisions and the final transition (its observations and infos).
    """
    listeners = tuple(listeners)
    obs, infos = env.reset(seed=seed)
    coordinator.reset(env)
    last = Transition(0, {}, obs, infos)
    for listener in listeners:
        listener(last)
    decisions = 0
    while env.agents:
        actions = coordinator.act(obs, infos)
        obs, rewards, terminations, truncations, infos = env.step(actions)
        decisions += 1
        last = Transition(decisions, actions, obs, infos, rewards, terminations, truncations)
        for listener in listeners:
            listener(last)
    return EpisodeOutcome(decisions, last)
