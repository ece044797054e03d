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

``server``         Box (4,) float32                  the server as the served robot sees it:
                                                     time until it is free [s] (this cycle's
                                                     work so far included), the robots still
                                                     waiting for a goal at this decision
                                                     (this one included), and its cost per
                                                     point and per request [s]
                                                     (``server_time_per_point_s``,
                                                     ``server_time_per_request_s``)
=================  ================================  ===========================================

**Handing points to the server** (``hand_points=True``; the paper's trade-off, priced by the
``ahmed2024`` profile). Each served robot takes two steps. In the first (``phase`` 0) the
action picks how many points the robot hands the server, ``HAND_COUNTS[action]`` (0, 1, 2, 4,
..., up to K; the mask allows the counts up to the first that covers all its reachable
candidates). The points handed are its reachable candidates with the largest unknown share
within RAD (column ``UNKNOWN``, PER_UNK's measure at the paper's RAD = 1 m = ``info_radius_m``),
ties by path length: the order the paper's frontier management keeps them in. With a count > 0
the server merges them (``Server.apply_merge_timeout``, which may time out: the robot then gets
no goal this cycle and asks again) and computes the robot's D-optimality reward of each
(``Server.reward_matrix``): both charge the server's clock as for any coordinator, so handing
more points delays this robot's goal and every later one. In the second step (``phase`` 1) the
action is the goal, among the handed points with a finite reward (count 0: among all reachable
candidates, with no server work and no reward seen, as a robot that decides alone). Extra keys:

=================  ================================  ===========================================
``phase``          Box (1,) float32 in [0, 1]        0: choose the count; 1: choose the goal
``handed``         Box (K,) int8                     1 on the points handed (phase 1)
``reward``         Box (K,) float32                  the server's reward of each handed point
                                                     (Placed's D-optimality), 0 elsewhere
=================  ================================  ===========================================

Action: ``Discrete(K)``, K = ``max_candidates``: the served robot's goal (with ``hand_points``,
in phase 0 the index of its count in ``HAND_COUNTS``). A masked goal is passed on to the
wrapped env, which ignores it (an ``invalid_action`` event; the robot stays idle and asks
again); with ``hand_points`` a goal it was not handed is not passed on (it WAITs), and a masked
count hands every reachable point.
Reward: the team reward of the wrapped env accrued since the previous step of this env (zero for
all but the last assignment of a sync cycle, and for the count steps).
Terminated / truncated: as the wrapped env's episode. ``info``: the served robot's info from the
wrapped env (``coverage``, ``explored_m2``, ``time_s``, ...), with ``served`` (its name).
``env_steps`` counts the steps of the wrapped env (decision points) since construction.
Over a ``MultiMapEnv`` that draws the robot count per episode, ``num_robots`` follows the
episode's count (read at every reset); no space depends on it (``served`` is the index over
N - 1). ``set_curriculum(level)`` passes the level on to the ``MultiMapEnv``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from acslam_env.env import CANDIDATE_FEATURES, SELF_FEATURES, ACSlamEnv, parallel_env
from acslam_env.errors import ActionError, ConfigError
from acslam_env.frontiers.columns import CandidateColumn

__all__ = [
    "HAND_COUNTS",
    "SERVER_FEATURES",
    "CentralEnv",
    "HandedPoints",
    "central_observation_space",
    "hand_counts",
    "hand_mask",
    "hand_points",
    "handed_rows",
    "served_observation",
    "server_vector",
    "with_hand_keys",
]

HAND_COUNTS = (0, 1, 2, 4, 8, 16, 32, 64, 128)
"""The numbers of points a robot may hand the server (``hand_points``), those up to K apply."""
SERVER_FEATURES = 4


def hand_counts(max_candidates: int) -> tuple[int, ...]:
    """The counts of ``HAND_COUNTS`` up to K = ``max_candidates`` (the phase-0 actions)."""
    return tuple(c for c in HAND_COUNTS if c <= max_candidates)


def central_observation_space(
    max_candidates: int, obs_map_crop_px: int = 0, hand_points: bool = False
) -> spaces.Dict:
    """The observation space of ``CentralEnv`` for K = ``max_candidates`` and crop side P."""
    k = max_candidates
    obs: dict[str, spaces.Space] = {
        "candidates": spaces.Box(-np.inf, np.inf, (k, CANDIDATE_FEATURES), np.float32),
        "self": spaces.Box(-np.inf, np.inf, (SELF_FEATURES,), np.float32),
        "action_mask": spaces.Box(0, 1, (k,), np.int8),
        "served": spaces.Box(0.0, 1.0, (1,), np.float32),
        "server": spaces.Box(0.0, np.inf, (SERVER_FEATURES,), np.float32),
    }
    if hand_points:
        obs["phase"] = spaces.Box(0.0, 1.0, (1,), np.float32)
        obs["handed"] = spaces.Box(0, 1, (k,), np.int8)
        obs["reward"] = spaces.Box(-np.inf, np.inf, (k,), np.float32)
    if obs_map_crop_px > 0:
        p = obs_map_crop_px
        obs["map"] = spaces.Box(0, 255, (1, p, p), np.uint8)
    return spaces.Dict(obs)


def server_vector(base: ACSlamEnv, waiting: int) -> np.ndarray:
    """(4,) the ``server`` key: time until the server is free [s], the robots waiting for a
    goal, and the server's cost per point and per request [s]."""
    cfg = base.config
    return np.array(
        [
            max(base.server.busy_until_s - base.sim.time_s, 0.0),
            waiting,
            cfg.server_time_per_point_s,
            cfg.server_time_per_request_s,
        ],
        dtype=np.float32,
    )


def served_observation(
    obs: Mapping[str, np.ndarray],
    index: int,
    num_robots: int,
    candidates_xy_m: np.ndarray,
    pending_goals_xy_m: Sequence[np.ndarray] = (),
    server: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The central observation of robot ``index`` from its ParallelEnv observation ``obs``.

    Args:
        obs: the robot's observation from ``ACSlamEnv`` (``candidates`` (K, 8), ``self`` (8,),
            ``action_mask`` (K + 1,), optional ``map``).
        index: the robot's index; num_robots: N.
        candidates_xy_m: (K', 2) world positions [m] of the candidate rows (K' <= K).
        pending_goals_xy_m: world (x, y) [m] of goals given to other robots earlier in this
            server cycle; they lower column ``CandidateColumn.GOAL_M`` where they are nearer
            than the robots' goals.
        server: the ``server`` key (``server_vector``); None: zeros.
    """
    table = np.array(obs["candidates"], dtype=np.float32, copy=True)
    n = len(candidates_xy_m)
    if len(pending_goals_xy_m) and n:
        pending = np.asarray(pending_goals_xy_m, dtype=np.float64).reshape(-1, 2)
        d = np.sqrt(((candidates_xy_m[:, None, :] - pending[None]) ** 2).sum(-1)).min(axis=1)
        current = table[:n, CandidateColumn.GOAL_M]
        table[:n, CandidateColumn.GOAL_M] = np.where(current < 0, d, np.minimum(current, d))
    out: dict[str, np.ndarray] = {
        "candidates": table,
        "self": np.asarray(obs["self"], dtype=np.float32).copy(),
        "action_mask": np.asarray(obs["action_mask"][:-1], dtype=np.int8).copy(),
        "served": np.array([index / (num_robots - 1) if num_robots > 1 else 0.0], dtype=np.float32),
        "server": (
            np.zeros(SERVER_FEATURES, np.float32)
            if server is None
            else np.asarray(server, dtype=np.float32).copy()
        ),
    }
    if "map" in obs:
        out["map"] = np.asarray(obs["map"], dtype=np.uint8).copy()
    return out


# ------------------------------------------------------------------ handing points
@dataclass(frozen=True)
class HandedPoints:
    """What the server answered a robot that handed it points (``hand_points``).

    Attributes:
        rows: the candidate rows the robot may take as its goal: the handed points with a
            finite reward (count 0: every reachable candidate).
        reward: (K,) float32, the server's reward of each handed point, 0 elsewhere.
        handed: (K,) int8, 1 on the points handed (count 0: none).
    """

    rows: np.ndarray
    reward: np.ndarray
    handed: np.ndarray


def handed_rows(candidates: np.ndarray, allowed: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` rows a robot hands the server: of its ``allowed`` (K,) candidates, those
    with the largest unknown share (``CandidateColumn.UNKNOWN``), ties by the shorter path,
    then the lower row; in that order."""
    rows = np.flatnonzero(allowed)
    order = np.lexsort(
        (rows, candidates[rows, CandidateColumn.PATH_M], -candidates[rows, CandidateColumn.UNKNOWN])
    )
    return rows[order][:count]


def hand_mask(allowed: np.ndarray, max_candidates: int) -> np.ndarray:
    """(K,) int8 mask of the phase-0 actions: the counts up to the first that covers the
    ``allowed`` candidates (count 0 always)."""
    reachable = int(np.count_nonzero(allowed))
    mask = np.zeros(max_candidates, dtype=np.int8)
    for i, count in enumerate(hand_counts(max_candidates)):
        mask[i] = 1
        if count >= reachable:
            break
    return mask


def hand_points(
    base: ACSlamEnv, agent: str, candidates: np.ndarray, allowed: np.ndarray, count: int
) -> HandedPoints | None:
    """The robot ``agent`` hands ``count`` points to the server (``handed_rows``): merged
    (``Server.apply_merge_timeout``) and rewarded (``Server.reward_matrix``), both charged to the
    server's clock. None when the server gives it nothing to choose from (the merge timed out,
    or no handed point has a finite reward): it gets no goal at this decision."""
    k = len(allowed)
    reward, handed = np.zeros(k, np.float32), np.zeros(k, np.int8)
    if count == 0:
        return HandedPoints(np.flatnonzero(allowed), reward, handed)
    rows = base.server.apply_merge_timeout(agent, handed_rows(candidates, allowed, count))
    if not len(rows):
        return None
    values = base.server.reward_matrix(agent, base.decision.candidates.xy_m[rows])[:, 0]
    finite = np.isfinite(values)
    if not finite.any():
        return None
    handed[rows] = 1
    reward[rows[finite]] = values[finite]
    return HandedPoints(rows[finite], reward, handed)


def with_hand_keys(
    obs: dict[str, np.ndarray], reachable: np.ndarray, handed: HandedPoints | None
) -> dict[str, np.ndarray]:
    """``obs`` (a ``served_observation``) with the keys of ``hand_points``: phase 0 (``handed``
    None: the mask allows the counts) or phase 1 (the server's answer: the mask allows the
    goals it left to choose from); ``reachable`` (K,) is the robot's reachable candidates."""
    k = len(reachable)
    obs["phase"] = np.array([float(handed is not None)], dtype=np.float32)
    if handed is None:
        obs["handed"], obs["reward"] = np.zeros(k, np.int8), np.zeros(k, np.float32)
        obs["action_mask"] = hand_mask(reachable, k)
    else:
        obs["handed"], obs["reward"] = handed.handed.copy(), handed.reward.copy()
        obs["action_mask"] = np.zeros(k, np.int8)
        obs["action_mask"][handed.rows] = 1
    return obs


class CentralEnv(gym.Env):
    """``gymnasium.Env`` over an acslam ``ParallelEnv``: one served robot's goal per step.

    Args:
        env: the ParallelEnv to wrap (``acslam_env.parallel_env(...)`` or a ``MultiMapEnv``);
            None: ``acslam_env.parallel_env(**settings)``.
        hand_points: each served robot first hands the server a number of points, then
            chooses its goal among them (module docstring).
        **settings: settings of the env made when ``env`` is None (none allowed otherwise).

    Raises:
        ConfigError: a bad setting, both env and settings, or ``hand_points`` with a K too
            small for its counts.
        ActionError: an action that is not an integer in [0, K).
    """

    # Not a ClassVar: gymnasium.Env declares metadata an instance attribute.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self, env: ParallelEnv | None = None, hand_points: bool = False, **settings: Any
    ) -> None:
        if env is None:
            env = parallel_env(**settings)
        elif settings:
            raise ConfigError(
                f"CentralEnv: give either env or settings, not both "
                f"(got settings {', '.join(settings)})"
            )
        self.env = env
        config = env.unwrapped.config
        self.num_robots = config.num_robots
        self.max_candidates = config.max_candidates
        self.hand_points = bool(hand_points)
        if self.hand_points and len(hand_counts(config.max_candidates)) > config.max_candidates:
            raise ConfigError(
                f"CentralEnv: hand_points needs max_candidates >= 3, got {config.max_candidates}"
            )
        self.render_mode = env.unwrapped.render_mode
        self.observation_space = central_observation_space(
            config.max_candidates, config.obs_map_crop_px, self.hand_points
        )
        self.action_space = spaces.Discrete(config.max_candidates)
        self._obs: dict[str, dict[str, np.ndarray]] = {}
        self._infos: dict[str, dict] = {}
        self._queue: list[str] = []
        self._actions: dict[str, int] = {}
        self._pending_xy: list[np.ndarray] = []
        self._served: str | None = None
        self._handed: HandedPoints | None = None  # phase 1 of the served robot
        self._waiting = 0  # robots asking at this decision not yet served
        self._done = True
        self.env_steps = 0
        """Steps of the wrapped env since construction (all episodes)."""

    # ----------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._obs, self._infos = self.env.reset(seed=seed, options=options)
        # The episode's count: a MultiMapEnv may draw another one every episode.
        self.num_robots = self.env.unwrapped.config.num_robots
        self._done = False
        self._served, self._handed = None, None
        self._new_cycle()
        self._advance()  # what accrues before the first decision is nobody's reward
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        if self._done:
            raise ActionError("CentralEnv: the episode is over; call reset() before step()")
        if isinstance(action, np.ndarray) and action.shape in ((), (1,)):
            action = action.reshape(()).item()
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise ActionError(
                f"CentralEnv: action must be an integer in "
                f"[0, {self.max_candidates - 1}], got {action!r}"
            )
        if not 0 <= action < self.max_candidates:
            raise ActionError(
                f"CentralEnv: action {action} is out of range; valid: "
                f"[0, {self.max_candidates - 1}]"
            )
        if self.hand_points and self._handed is None:
            return self._hand(int(action))
        agent = self._queue.pop(0)
        self._waiting -= 1
        allowed = bool(self._allowed(agent)[action])
        self._handed = None
        xy = self.env.unwrapped.decision.candidates.xy_m
        if allowed or not self.hand_points:  # a goal it was not handed: it waits
            self._actions[agent] = int(action)
        if allowed and action < len(xy):
            self._pending_xy.append(np.asarray(xy[action], dtype=np.float64))
        reward, terminated, truncated = self._advance()
        return self._observation(), reward, terminated, truncated, self._info()

    def action_masks(self) -> np.ndarray:
        """(K,) bool: the served robot's allowed actions (phase 0 of ``hand_points``: its
        counts; else its reachable candidates, with ``hand_points`` only those handed); never
        all False (all True once the episode is over, when no action is taken)."""
        if self._done or self._served is None:
            return np.ones(self.max_candidates, dtype=bool)
        if self.hand_points and self._handed is None:
            return hand_mask(self._reachable(self._served), self.max_candidates).astype(bool)
        return self._allowed(self._served).astype(bool)

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def set_curriculum(self, level: float) -> None:
        """The wrapped ``MultiMapEnv``'s ``set_curriculum(level)`` (from the next episode on),
        so that a vector env's ``env_method("set_curriculum", level)`` reaches it.

        Raises:
            ConfigError: the wrapped env has no curriculum (it is not a ``MultiMapEnv``), or
                a bad level.
        """
        setter = getattr(self.env, "set_curriculum", None)
        if setter is None:
            raise ConfigError(
                f"CentralEnv: the wrapped {type(self.env).__name__} has no "
                "curriculum; wrap a MultiMapEnv"
            )
        setter(level)

    @property
    def curriculum_level(self) -> float | None:
        """The wrapped ``MultiMapEnv``'s curriculum level (None without one)."""
        return getattr(self.env, "curriculum_level", None)

    @property
    def served_agent(self) -> str | None:
        """The robot whose goal the next ``step`` assigns (None once the episode is over)."""
        return None if self._done else self._served

    # ----------------------------------------------------------------- internals
    def _reachable(self, agent: str) -> np.ndarray:
        return self._obs[agent]["action_mask"][:-1]

    def _allowed(self, agent: str) -> np.ndarray:
        """(K,) int8 the goals the agent may take now."""
        reachable = self._reachable(agent)
        if self._handed is None:
            return reachable
        mask = np.zeros_like(reachable)
        mask[self._handed.rows] = 1
        return mask

    def _hand(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        """Phase 0: the served robot hands ``HAND_COUNTS[action]`` points to the server."""
        agent = self._served
        assert agent is not None  # not done: a robot is served
        counts = hand_counts(self.max_candidates)
        allowed = self._reachable(agent)
        # A masked count hands what it can: every reachable point.
        count = counts[min(action, len(counts) - 1)]
        handed = hand_points(
            self.env.unwrapped, agent, self._obs[agent]["candidates"], allowed, count
        )
        if handed is not None:
            self._handed = handed
            return self._observation(), 0.0, False, False, self._info()
        self._queue.pop(0)  # nothing to choose from: it waits for the next cycle
        self._waiting -= 1
        reward, terminated, truncated = self._advance()
        return self._observation(), reward, terminated, truncated, self._info()

    def _servable(self, agent: str) -> bool:
        obs = self._obs[agent]
        return bool(obs["self"][0] > 0.5 and np.any(obs["action_mask"][:-1]))

    def _new_cycle(self) -> None:
        """Queue the robots served at the current decision point of the wrapped env."""
        base = self.env.unwrapped
        agents = sorted((a for a in self.env.agents if self._servable(a)), key=base.agent_index)
        self._waiting = len(agents)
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
        done = self._done
        waiting = 0 if done else self._waiting
        out = served_observation(
            self._obs[agent],
            base.agent_index(agent),
            self.num_robots,
            base.decision.candidates.xy_m,
            [] if done else self._pending_xy,
            server_vector(base, waiting),
        )
        if self.hand_points:
            with_hand_keys(out, self._reachable(agent), None if done else self._handed)
        return out

    def _info(self) -> dict:
        agent = self._served if self._served in self._infos else next(iter(self._infos))
        # A copy: a count step returns the same decision's info again.
        return {**copy.deepcopy(self._infos[agent]), "served": agent}
