"""The central server as a single-agent Gymnasium env: each step assigns one robot's goal.

    from acslam_env.wrappers import CentralEnv
    env = CentralEnv(map="small", num_robots=2, coordination="sync")   # or CentralEnv(parallel)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(int(env.action_masks().argmax()))

This is the server of Ahmed et al. (MFI 2024) as a decision process. At each decision point of the
wrapped ``ParallelEnv`` the robots the server serves in this cycle are queued: the idle robots
that have at least one reachable candidate, in priority (index) order, all of them with
``coordination="sync"``, the first ``server_capacity`` with ``"async"`` (the env's own serving
order). Each ``step(action)`` assigns the goal of the robot at the head of the queue; once every
queued robot has its goal the wrapped env is stepped (the other robots WAIT). A robot that is
idle but has no reachable candidate WAITs without a step of this env; when no robot can be served
the wrapped env is stepped with WAIT for all until one can, or the episode ends. So the mask
given to the agent (``action_masks()``) always allows at least one action.

=================  ================================  ===========================================
key                space                             meaning
=================  ================================  ===========================================
``candidates``     Box (K, 8) float32                the served robot's candidate table, as
                                                     in ``acslam_env.env``; column ``GOAL_M``
                                                     (``CandidateColumn``: distance to the
                                                     nearest other robot's goal) also
                                                     counts the goals given earlier in this
                                                     cycle
``self``           Box (8,) float32                  the served robot's ``self`` vector
``action_mask``    Box (K,) int8                     its reachable candidates (no WAIT)
``served``         Box (1,) float32 in [0, 1]        the served robot's index / (N - 1) (0 for
                                                     one robot): its priority
``map``            Box (1, P, P) uint8               its egocentric map crop, when
                                                     ``obs_map_crop_px`` = P > 0
=================  ================================  ===========================================

Action: ``Discrete(K)``, K = ``max_candidates``: the served robot's goal. A masked index is
passed on to the wrapped env, which ignores it (an ``invalid_action`` event; the robot stays
idle and asks again).
Reward: the team reward of the wrapped env accrued since the previous step of this env (zero for
all but the last assignment of a sync cycle).
Terminated / truncated: as the wrapped env's episode. ``info``: the served robot's info from the
wrapped env (``coverage``, ``explored_m2``, ``time_s``, ...), with ``served`` (its name).
``env_steps`` counts the steps of the wrapped env (decision points) since construction.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from acslam_env.env import CANDIDATE_FEATURES, SELF_FEATURES, parallel_env
from acslam_env.errors import ActionError, ConfigError
from acslam_env.frontiers.columns import CandidateColumn

__all__ = ["CentralEnv", "central_observation_space", "served_observation"]

def central_observation_space(max_candidates: int, obs_map_crop_px: int = 0) -> spaces.Dict:
    """The observation space of ``CentralEnv`` for K = ``max_candidates`` and crop side P."""
    k = max_candidates
    obs = {
        "candidates": spaces.Box(-np.inf, np.inf, (k, CANDIDATE_FEATURES), np.float32),
        "self": spaces.Box(-np.inf, np.inf, (SELF_FEATURES,), np.float32),
        "action_mask": spaces.Box(0, 1, (k,), np.int8),
        "served": spaces.Box(0.0, 1.0, (1,), np.float32),
    }
    if obs_map_crop_px > 0:
        p = obs_map_crop_px
        obs["map"] = spaces.Box(0, 255, (1, p, p), np.uint8)
    return spaces.Dict(obs)


def served_observation(obs: Mapping[str, np.ndarray], index: int, num_robots: int,
                       candidates_xy_m: np.ndarray,
                       pending_goals_xy_m: Sequence[np.ndarray] = ()) -> dict[str, np.ndarray]:
    """The central observation of robot ``index`` from its ParallelEnv observation ``obs``.

    Args:
        obs: the robot's observation from ``ACSlamEnv`` (``candidates`` (K, 8), ``self`` (8,),
            ``action_mask`` (K + 1,), optional ``map``).
        index: the robot's index; num_robots: N.
        candidates_xy_m: (K', 2) world positions [m] of the candidate rows (K' <= K).
        pending_goals_xy_m: world (x, y) [m] of goals given to other robots earlier in this
            server cycle; they lower column ``CandidateColumn.GOAL_M`` where they are nearer
            than the robots' goals.
    """
    table = np.array(obs["candidates"], dtype=np.float32, copy=True)
    n = len(candidates_xy_m)
    if len(pending_goals_xy_m) and n:
        pending = np.asarray(pending_goals_xy_m, dtype=np.float64).reshape(-1, 2)
        d = np.sqrt(((candidates_xy_m[:, None, :] - pending[None]) ** 2).sum(-1)).min(axis=1)
        current = table[:n, CandidateColumn.GOAL_M]
        table[:n, CandidateColumn.GOAL_M] = np.where(current < 0, d, np.minimum(current, d))
    out = {
        "candidates": table,
        "self": np.asarray(obs["self"], dtype=np.float32).copy(),
        "action_mask": np.asarray(obs["action_mask"][:-1], dtype=np.int8).copy(),
        "served": np.array([index / (num_robots - 1) if num_robots > 1 else 0.0],
                           dtype=np.float32),
    }
    if "map" in obs:
        out["map"] = np.asarray(obs["map"], dtype=np.uint8).copy()
    return out


class CentralEnv(gym.Env):
    """``gymnasium.Env`` over an acslam ``ParallelEnv``: one served robot's goal per step.

    Args:
        env: the ParallelEnv to wrap (``acslam_env.parallel_env(...)`` or a ``MultiMapEnv``);
            None: ``acslam_env.parallel_env(**settings)``.
        **settings: settings of the env made when ``env`` is None (none allowed otherwise).

    Raises:
        ConfigError: a bad setting, or both env and settings.
        ActionError: an action that is not an integer in [0, K).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"],
                                          "render_fps": 4}

    def __init__(self, env: ParallelEnv | None = None, **settings: Any) -> None:
        if env is None:
            env = parallel_env(**settings)
        elif settings:
            raise ConfigError(f"CentralEnv: give either env or settings, not both "
                              f"(got settings {', '.join(settings)})")
        self.env = env
        config = env.unwrapped.config
        self.num_robots = config.num_robots
        self.max_candidates = config.max_candidates
        self.render_mode = env.unwrapped.render_mode
        self.observation_space = central_observation_space(config.max_candidates,
                                                           config.obs_map_crop_px)
        self.action_space = spaces.Discrete(config.max_candidates)
        self._obs: dict[str, dict[str, np.ndarray]] = {}
        self._infos: dict[str, dict] = {}
        self._queue: list[str] = []
        self._actions: dict[str, int] = {}
        self._pending_xy: list[np.ndarray] = []
        self._served: str | None = None
        self._done = True
        self.env_steps = 0
        """Steps of the wrapped env since construction (all episodes)."""

    # ----------------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None,
              options: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._obs, self._infos = self.env.reset(seed=seed, options=options)
        self._done = False
        self._served = None
        self._new_cycle()
        self._advance()  # what accrues before the first decision is nobody's reward
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        if self._done:
            raise ActionError("CentralEnv: the episode is over; call reset() before step()")
        if isinstance(action, np.ndarray) and action.shape in ((), (1,)):
            action = action.reshape(()).item()
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise ActionError(f"CentralEnv: action must be an integer in "
                              f"[0, {self.max_candidates - 1}], got {action!r}")
        if not 0 <= action < self.max_candidates:
            raise ActionError(f"CentralEnv: action {action} is out of range; valid: "
                              f"[0, {self.max_candidates - 1}]")
        agent = self._queue.pop(0)
        self._actions[agent] = int(action)
        xy = self.env.unwrapped.decision.candidates.xy_m
        if self._obs[agent]["action_mask"][action] and action < len(xy):
            self._pending_xy.append(np.asarray(xy[action], dtype=np.float64))
        reward, terminated, truncated = self._advance()
        return self._observation(), reward, terminated, truncated, self._info()

    def action_masks(self) -> np.ndarray:
        """(K,) bool: the served robot's reachable candidates; never all False (all True once
        the episode is over, when no action is taken)."""
        if self._done or self._served is None:
            return np.ones(self.max_candidates, dtype=bool)
        return self._obs[self._served]["action_mask"][:-1].astype(bool)

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    @property
    def served_agent(self) -> str | None:
        """The robot whose goal the next ``step`` assigns (None once the episode is over)."""
        return None if self._done else self._served

    # ----------------------------------------------------------------- internals
    def _servable(self, agent: str) -> bool:
        obs = self._obs[agent]
        return bool(obs["self"][0] > 0.5 and np.any(obs["action_mask"][:-1]))

    def _new_cycle(self) -> None:
        """Queue the robots served at the current decision point of the wrapped env."""
        base = self.env.unwrapped
        agents = sorted((a for a in self.env.agents if self._servable(a)),
                        key=base.agent_index)
        if base.config.coordination == "async":
            agents = agents[: base.config.server_capacity]
        self._queue = agents
        self._actions = {}
        self._pending_xy = []

    def _advance(self) -> tuple[float, bool, bool]:
        """Step the wrapped env while no robot is waiting for its goal; the reward accrued."""
        reward, terminated, truncated = 0.0, False, False
        while not self._queue:
            base = self.env.unwrapped
            actions = {a: self._actions.get(a, base.wait_action) for a in self.env.agents}
            self._obs, rewards, terms, truncs, self._infos = self.env.step(actions)
            self.env_steps += 1
            reward += float(next(iter(rewards.values()))) if rewards else 0.0
            terminated = any(terms.values())
            truncated = any(truncs.values()) and not terminated
            if terminated or truncated or not self.env.agents:
                self._done = True
                break
            self._new_cycle()
        if self._queue:
            self._served = self._queue[0]
        return reward, terminated, truncated

    def _observation(self) -> dict[str, np.ndarray]:
        agent = self._served if self._served in self._obs else next(iter(self._obs))
        base = self.env.unwrapped
        pending = self._pending_xy if not self._done else []
        return served_observation(self._obs[agent], base.agent_index(agent), self.num_robots,
                                  base.decision.candidates.xy_m, pending)

    def _info(self) -> dict:
        agent = self._served if self._served in self._infos else next(iter(self._infos))
        return {**self._infos[agent], "served": agent}
