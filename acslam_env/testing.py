"""Invariant checks users can run on their own coordinators, as ``pettingzoo.test`` is for
PettingZoo envs.

    from acslam_env.testing import check_episode_invariants
    checker = check_episode_invariants(env, my_coordinator, seed=0)   # raises InvariantError

or, beside other listeners of the episode loop::

    checker = InvariantChecker(env, "my run", coverage_drop_tolerance=0.02)
    acslam_env.run_episode(env, my_coordinator, seed=0, listeners=[checker])

Checked after ``reset`` and every ``step`` (an ``InvariantError`` names the episode, the step
and what broke):

- observations, rewards and infos hold no NaN or infinite value; the reward is the same for
  every agent;
- every robot's true pose is inside the map with its disc in free space (the ground truth);
- coverage lies in [0, 1] and never falls by more than ``coverage_drop_tolerance`` in one step
  (default ``COVERAGE_DROP_TOLERANCE``, 2 %: coverage is not monotonic, since a scan from a
  drifted pose, a noisy beam end, a loop closure that moves scans, or the merge's resampling can
  turn a mapped free cell unknown or occupied; in full 1200 s ``frontier`` episodes (seed 0) on
  the four shipped maps the largest dip was 0.21 percentage points in a step (aws_hospital), so a
  fall of 2 % means a lost map, not a moved scan); the simulated time increases at
  every step and never passes ``max_time_s`` by a tick; the episode ends (terminated or
  truncated, the same for every agent) no later than ``max_time_s``, and within
  ``max_time_s / dt_s`` steps;
- a decision is due at every step that does not end the episode (``async``: some robot is
  idle; ``sync``: every robot is; or it is a retarget point, ``retarget_period_s``); the action
  mask always allows WAIT, allows a candidate only to an idle robot (or, at a retarget point,
  a busy one) and only a valid one with a path, and is not WAIT-only for every robot
  while all of them are idle after a step (the env ends such an episode: nobody can go
  anywhere; after ``reset`` it ends at the first step);
- the coordinator's actions are allowed by the mask (no ``invalid_action`` event).

The checks read the env's public state: ``env.unwrapped.config``, ``.sim.world``,
``.sim.robots`` (``true_pose``, ``est_pose``, ``idle``, ``index``), ``.sim.time_s``,
``.decision.retarget``, ``.agents`` and ``.agent_index``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from acslam_env.errors import ACSlamError
from acslam_env.rollout import Transition, run_episode
from acslam_env.world import center_free_mask

__all__ = [
    "COVERAGE_DROP_TOLERANCE",
    "InvariantChecker",
    "InvariantError",
    "check_episode_invariants",
]

# Tolerance [s] of the time checks (the clock is a sum of dt_s).
_TIME_EPS_S = 1e-6
# The largest fall of the coverage (a share of the reachable free area) in one step that is
# recorded rather than raised (see the module docstring for why coverage may dip at all).
COVERAGE_DROP_TOLERANCE = 0.02


class InvariantError(ACSlamError, AssertionError):
    """An invariant of the env broke during an episode."""


class InvariantChecker:
    """The invariants of one episode (see the module docstring), checked after ``reset`` and
    after every ``step``.

    A listener of ``acslam_env.run_episode`` (call it with each ``Transition``), or driven by
    hand: ``after_reset``, then per step ``before_step`` and ``after_step``.

    Args:
        env: the episode's env (wrappers allowed), built, reset or not.
        label: names the episode in the error messages.
        coverage_drop_tolerance: the largest decrease of the coverage (a share in [0, 1]) in
            one step that is recorded (``coverage_drops``) rather than raised; 0: none.

    Attributes (after the episode): ``steps``, the last ``coverage`` and ``time_s`` [s],
    ``terminated``, ``coverage_drops`` ((step, drop) pairs).
    """

    def __init__(
        self, env, label: str = "episode", coverage_drop_tolerance: float = COVERAGE_DROP_TOLERANCE
    ) -> None:
        self.env = env.unwrapped
        self.label = label
        self.coverage_drop_tolerance = coverage_drop_tolerance
        # Every decrease of the coverage within the tolerance: (step, drop).
        self.coverage_drops: list[tuple[int, float]] = []
        cfg = self.env.config
        self.max_time_s = cfg.max_time_s
        self.dt_s = cfg.dt_s
        self.sync = cfg.coordination == "sync"
        world = self.env.sim.world
        self.world = world
        # The robot's centre is where its disc touches no wall of the ground truth.
        self.disc_free = center_free_mask(world, cfg.robot_radius_m)
        self.max_steps = math.ceil(cfg.max_time_s / cfg.dt_s) + 1
        self.steps = 0
        self.coverage = -1.0
        self.time_s = -1.0
        self.ended = False
        self.terminated = False
        self._last_obs: Mapping[str, Any] = {}

    def __call__(self, transition: Transition) -> None:
        """Check one transition of ``acslam_env.run_episode``: the actions against the mask the
        coordinator saw, then what the step returned."""
        if transition.after_reset:
            self.after_reset(transition.observations, transition.infos)
        else:
            self.before_step(self._last_obs, transition.actions)
            self.after_step(
                transition.observations,
                transition.rewards,
                transition.terminations,
                transition.truncations,
                transition.infos,
            )
        self._last_obs = transition.observations

    def fail(self, what: str) -> None:
        raise InvariantError(f"{self.label}, step {self.steps}: {what}")

    def after_reset(
        self, obs: Mapping[str, Mapping[str, Any]], infos: Mapping[str, Mapping[str, Any]]
    ) -> None:
        self._check_obs(obs, ended=False)
        self._check_infos(infos)
        self._check_poses()

    def before_step(self, obs: Mapping[str, Any], actions: Mapping[str, int]) -> None:
        """The coordinator's actions: one per live agent, allowed by its mask."""
        if set(actions) - set(obs):
            self.fail(f"actions for agents without observations: {sorted(set(actions) - set(obs))}")
        for agent, action in actions.items():
            mask = obs[agent]["action_mask"]
            if not (
                isinstance(action, int | np.integer) and 0 <= action < len(mask) and mask[action]
            ):
                self.fail(
                    f"{agent}'s action {action!r} is not allowed by its mask "
                    f"{np.flatnonzero(mask).tolist()}"
                )

    def after_step(self, obs, rewards, terminations, truncations, infos) -> None:
        self.steps += 1
        agents = set(rewards)
        if set(terminations) != agents or set(truncations) != agents or set(infos) != agents:
            self.fail("rewards, terminations, truncations and infos name different agents")
        if (
            len({bool(v) for v in terminations.values()}) > 1
            or len({bool(v) for v in truncations.values()}) > 1
        ):
            self.fail(f"agents disagree on the end: {terminations}, {truncations}")
        terminated = any(terminations.values())
        truncated = any(truncations.values())
        ended = terminated or truncated
        if terminated and truncated:
            self.fail("terminated and truncated at once")
        values = list(rewards.values())
        if not all(isinstance(r, float) and math.isfinite(r) for r in values):
            self.fail(f"reward not a finite float: {rewards}")
        if len(set(values)) > 1:
            self.fail(f"the team reward differs between agents: {rewards}")
        self._check_obs(obs, ended)
        self._check_infos(infos)
        self._check_poses()
        time_s = self.env.sim.time_s
        if truncated and time_s < self.max_time_s - _TIME_EPS_S:
            self.fail(f"truncated at {time_s} s, before max_time_s = {self.max_time_s} s")
        if not ended and time_s >= self.max_time_s - _TIME_EPS_S:
            self.fail(f"not ended at {time_s} s >= max_time_s = {self.max_time_s} s")
        if ended != (not self.env.agents):
            self.fail(f"ended = {ended} but env.agents = {self.env.agents}")
        if self.steps > self.max_steps:
            self.fail(f"{self.steps} steps: more than max_time_s / dt_s = {self.max_steps - 1}")
        for agent, info in infos.items():
            kinds = [e["kind"] for e in info["events"]]
            if "invalid_action" in kinds:
                self.fail(f"{agent}: the env recorded an invalid action: {info['events']}")
        self.ended = ended
        self.terminated = terminated

    # ------------------------------------------------------------------------ helpers
    def _check_obs(self, obs: Mapping[str, Mapping[str, Any]], ended: bool) -> None:
        sim = self.env.sim
        retarget = self.env.decision.retarget
        idle = []
        any_choice = False
        for agent, o in obs.items():
            for key in ("candidates", "self"):
                if not np.all(np.isfinite(o[key])):
                    self.fail(f"{agent}: obs[{key!r}] holds NaN or inf: {o[key]}")
            mask = np.asarray(o["action_mask"])
            if mask.dtype != np.int8 or not np.isin(mask, (0, 1)).all():
                self.fail(f"{agent}: action_mask is not 0/1 int8: {mask}")
            if mask[-1] != 1:
                self.fail(f"{agent}: WAIT is masked out")
            allowed = np.flatnonzero(mask[:-1])
            robot = sim.robots[self.env.agent_index(agent)]
            if bool(o["self"][0] > 0.5) != robot.idle:
                self.fail(
                    f"{agent}: obs['self'] idle flag {o['self'][0]} but robot idle = {robot.idle}"
                )
            if robot.idle:
                idle.append(agent)
            elif len(allowed) and not retarget:
                self.fail(f"{agent} is busy but its mask allows candidates {allowed.tolist()}")
            table = o["candidates"]
            if len(allowed) and (np.any(table[allowed, 0] != 1.0) or np.any(table[allowed, 3] < 0)):
                self.fail(
                    f"{agent}: the mask allows an invalid or unreachable candidate: "
                    f"{table[allowed][:, [0, 3]].tolist()}"
                )
            any_choice |= bool(len(allowed))
        if ended or not obs:
            return
        if self.sync and len(idle) != len(obs) and not retarget:
            self.fail(f"sync decision with busy robots: idle {idle} of {sorted(obs)}")
        if not idle and not retarget:
            self.fail("a decision point at which no robot is idle (nor a retarget point)")
        # After reset the env cannot end the episode yet (PettingZoo's reset does not
        # terminate): a team that sees no candidate there ends at its first step.
        if len(idle) == len(obs) and not any_choice and self.steps > 0:
            self.fail("every robot is idle and no mask allows a candidate, yet the episode goes on")

    def _check_infos(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        for agent, info in infos.items():
            for key in ("coverage", "explored_m2", "time_s", "ate_m", "team_ate_m"):
                if not math.isfinite(info[key]):
                    self.fail(f"{agent}: infos[{key!r}] = {info[key]}")
            if not np.all(np.isfinite(info["candidates_xy_m"])):
                self.fail(f"{agent}: candidates_xy_m holds NaN or inf")
        if not infos:
            return
        info = next(iter(infos.values()))
        coverage, time_s = info["coverage"], info["time_s"]
        if not 0.0 <= coverage <= 1.0:
            self.fail(f"coverage {coverage} outside [0, 1]")
        if coverage < self.coverage:
            drop = self.coverage - coverage
            self.coverage_drops.append((self.steps, drop))
            if drop > self.coverage_drop_tolerance:
                self.fail(
                    f"coverage decreased from {self.coverage:.6f} to {coverage:.6f} "
                    f"(by {drop:.3g}, {100 * drop:.3g} percentage points; tolerance "
                    f"{self.coverage_drop_tolerance:g})"
                )
        if self.steps and time_s <= self.time_s:
            self.fail(f"time did not advance: {self.time_s} s -> {time_s} s")
        if time_s > self.max_time_s + self.dt_s + _TIME_EPS_S:
            self.fail(f"time {time_s} s is past max_time_s = {self.max_time_s} s")
        self.coverage, self.time_s = coverage, time_s

    def _check_poses(self) -> None:
        world = self.world
        for robot in self.env.sim.robots:
            pose = robot.true_pose
            if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(robot.est_pose))):
                self.fail(
                    f"robot {robot.index}: pose not finite: true {pose}, estimated {robot.est_pose}"
                )
            r, c = world.world_to_cell(pose[:2])
            if not (world.contains((r, c)) and self.disc_free[r, c]):
                self.fail(
                    f"robot {robot.index}: true pose ({pose[0]:.3f}, {pose[1]:.3f}) m is "
                    f"outside the map or its disc touches a wall"
                )


def check_episode_invariants(
    env,
    coordinator,
    seed: int | None = 0,
    label: str = "episode",
    coverage_drop_tolerance: float = COVERAGE_DROP_TOLERANCE,
) -> InvariantChecker:
    """Run one episode of ``coordinator`` on ``env`` under the ``InvariantChecker``.

    Args:
        env: a ParallelEnv of acslam_env (wrappers allowed).
        coordinator: anything with ``reset(env)`` and ``act(observations, infos)``.
        seed: the env's reset seed.
        label, coverage_drop_tolerance: as ``InvariantChecker``.

    Returns:
        the checker: its ``steps``, final ``coverage``, ``terminated`` and ``coverage_drops``.

    Raises:
        InvariantError: an invariant broke.
    """
    checker = InvariantChecker(env, label, coverage_drop_tolerance)
    run_episode(env, coordinator, seed, listeners=[checker])
    return checker
