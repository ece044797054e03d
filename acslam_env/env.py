"""``acslam_v0``: multi-robot active collaborative SLAM as a PettingZoo ``ParallelEnv``.

Robots explore an unknown building. Each maps it with its own lidar and localization; a central
server merges their frontiers into one candidate table and assigns goals. A ``step`` is a
*decision point*, not a tick: the simulation runs ``dt_s`` ticks until a decision is due
(``coordination="async"``: some robot is idle; ``"sync"``: every robot is) at a server cycle
at which the server is free. With ``retarget_period_s`` = T > 0 (off by default) a *retarget
point* comes too, at the first such cycle at or after each multiple of T from reset (exactly
at T, 2T, ... when T is a multiple of ``server_period_s`` and the server is free), even when
no robot is idle; ``env.decision.retarget`` says whether a point is one.

Agents: ``robot_0 … robot_{n-1}``; priority follows the index.

Action space: ``Discrete(max_candidates + 1)``: an index into the candidate table, or
``max_candidates`` = WAIT (stay idle, ask again at the next server cycle). Actions of robots that
are not idle are ignored, except at a retarget point; a masked index is ignored too (recorded
as an ``invalid_action`` event). At a retarget point a busy robot is askable: WAIT keeps its
goal; a candidate index replaces its goal with that one (a ``goal_retargeted`` event with
``goal_xy_m`` and ``previous_goal_xy_m``): its path is the one from where it stands, and the
goal's timers (``goal_timeout_s``, ``stuck_timeout_s``) restart as for a new goal; the
candidate that is its goal point itself is a no-op (it goes on, timers running). The replaced
goal does not count as ended (no outcome event, not left out of the candidates by
``blacklist_radius_m``). In sync mode an idle robot waits for the others at a retarget point
(WAIT only) unless every robot is idle. In async mode at most ``server_capacity`` goals,
retargets included, are served per cycle, in agent-index order; the rest wait (``deferred``
events; a deferred busy robot keeps its goal). The server's clock treats a retarget as any
request: a coordinator that calls no charging service (``explore_lite``) pays nothing and the
robot goes on at once; one whose services are charged for the robot's request pays as for a
goal, and the robot holds still from the retarget until the server releases it (plus
``controller_overhead_s``).

Observation space (``Dict``), K = ``max_candidates``:

- ``candidates`` (K, 8) float32, per candidate: valid (0/1); dx, dy [m] in the robot's
  heading frame; path length on its own map from where it is [m] (-1: robot busy outside a
  retarget point, or unreachable); unknown
  fraction of the merged map within ``info_radius_m``; distance to the nearest other robot [m]
  (-1: none); distance to the nearest other robot's goal [m] (-1: none); own (1 when the
  robot's own map has this frontier, 0 when only other robots' maps have it).
- ``self`` (8,) float32: idle (0/1); x, y [m] and cos, sin of the yaw, estimated, world frame;
  goal dx, dy [m] in the heading frame (0 when idle); elapsed share of ``max_time_s``.
- ``action_mask`` (K + 1,) int8: 1 where the action is allowed: the reachable candidates of an
  askable robot (an idle one; at a retarget point a busy one too, but an idle one in sync mode
  only when every robot is idle), and WAIT (always).
- ``map`` (1, P, P) uint8, only when ``obs_map_crop_px`` = P > 0: an egocentric crop of the
  merged map, heading up: free 255, unknown 128, occupied 0.

Global state (``state()``, ``state_space``: for centralised critics), a flat float32 ``Box`` of
S² + 8 R values, S = ``state_map_px``, R = ``num_robots``:

- the merged map resampled to S x S over the world's extent (nearest cell, row 0 = lowest y):
  free 1, unknown 0.5, occupied 0;
- per robot, in index order: x, y and cos, sin of the yaw, estimated, world frame; goal x, y
  (its own position when idle); idle (0/1); elapsed share of ``max_time_s``. Positions are
  shares of the world's extent, (x - x0) / width and (y - y0) / height (x0, y0: the world's
  origin), clipped to [0, 1], so every map has the same state space.

Reward: the team's newly explored area of the merged map [m²] since the last step, minus
``reward_travel_weight`` times the metres travelled, plus ``reward_uncertainty_weight`` times the
change of Σ_robots log d_opt, d_opt = (n · τ_w)^(1/n) the D-optimality of a robot's pose graph
(Placed & Castellanos 2021; ``slam.graph_d_optimality``), which a loop closure raises and a
stretch of odometry lowers; every agent gets the same reward.
Terminated when ``done_coverage`` of the reachable free area is explored, or when every robot is
idle and no candidate is reachable; truncated at ``max_time_s``.
``infos[agent]``: ``coverage`` (share of reachable free area), ``explored_m2``, ``time_s``,
``events`` (this robot's events of the step), ``candidates_xy_m`` (K', 2) world positions,
``ate_m`` (this robot's keyframe ATE) and ``team_ate_m``, ``loop_closures``, and
``map_merged`` (whether its map is in the merged map; with ``map_merge="estimated"`` only once
feature matching placed it).

Arguments: every field of ``acslam_env.config.EnvConfig`` (the table: ``docs/settings.md``).

Version history: v0, first release; ``retarget_period_s`` (off by default) added to v0, as
it changes nothing unless set.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import cv2
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from acslam_env.config import EnvConfig
from acslam_env.errors import ActionError, ConfigError
from acslam_env.frontiers.columns import CandidateColumn
from acslam_env.rendering import draw_frame, map_image
from acslam_env.server import Server
from acslam_env.simulation import Decision, Event, Simulation
from acslam_env.slam.d_optimality import graph_d_optimality
from acslam_env.world import FREE, OCCUPIED, load_world

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

CANDIDATE_FEATURES = len(CandidateColumn)
SELF_FEATURES = 8


class ACSlamEnv(ParallelEnv):
    """The AC-SLAM env. Build it with ``acslam_env.parallel_env(**settings)``."""

    metadata: ClassVar[dict[str, Any]] = {
        "name": "acslam_v0",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(self, **settings: Any) -> None:
        self.config = EnvConfig.from_kwargs(**settings)
        self.render_mode = self.config.render_mode
        self.world = load_world(
            self.config.map, self.config.map_seed, self.config.map_area_m2, self.config.map_style
        )
        self.possible_agents = [f"robot_{i}" for i in range(self.config.num_robots)]
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.sim = Simulation(self.config, self.world)
        self.server = Server(self.sim, self.possible_agents)
        self.agents: list[str] = []
        self._np_random: np.random.Generator | None = None
        self._window: tuple[Figure, AxesImage] | None = None  # render_mode="human"
        k = self.config.max_candidates
        obs: dict[str, spaces.Space] = {
            "candidates": spaces.Box(-np.inf, np.inf, (k, CANDIDATE_FEATURES), np.float32),
            "self": spaces.Box(-np.inf, np.inf, (SELF_FEATURES,), np.float32),
            "action_mask": spaces.Box(0, 1, (k + 1,), np.int8),
        }
        if self.config.obs_map_crop_px > 0:
            p = self.config.obs_map_crop_px
            obs["map"] = spaces.Box(0, 255, (1, p, p), np.uint8)
        # One space object per agent, made once: PettingZoo requires the same object each call.
        self._observation_spaces = {a: spaces.Dict(obs) for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(k + 1) for a in self.possible_agents}
        s, n = self.config.state_map_px, self.config.num_robots
        # Positions as shares of the world's extent: the same bounds on every map, so envs of
        # different maps (MultiMapEnv) share one state space.
        robot_low, robot_high = [0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0], [1.0] * 8
        self.state_space = spaces.Box(
            np.array([0.0] * (s * s) + robot_low * n, dtype=np.float32),
            np.array([1.0] * (s * s) + robot_high * n, dtype=np.float32),
            dtype=np.float32,
        )
        self._headless_warned = False

    # ----------------------------------------------------------------------- spaces
    def agent_index(self, agent: str) -> int:
        return self.server.agent_index(agent)

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._observation_spaces[self.possible_agents[self.agent_index(agent)]]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_spaces[self.possible_agents[self.agent_index(agent)]]

    @property
    def wait_action(self) -> int:
        return self.config.max_candidates

    @property
    def decision(self) -> Decision:
        """The decision point the robots are at (the server's)."""
        return self.server.decision

    # ----------------------------------------------------------------------- API
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, dict], dict[str, dict]]:
        if seed is not None:
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
                raise ConfigError(f"seed must be a non-negative integer or None, got {seed!r}")
            if seed < 0:
                raise ConfigError(f"seed must be a non-negative integer or None, got {seed}")
            seed = int(seed)  # numpy integers too: gymnasium's seeding takes Python ints only
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        self.sim.reset(self._np_random)
        self.server.reset()
        self.agents = self.possible_agents[:]
        self._distance_m = self._team_distance_m()
        self._log_d_opt = self._team_log_d_optimality()
        obs = self._observations()
        infos = self._infos([])
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(self, actions: dict[str, int]):
        if not self.agents:
            raise ActionError("the episode is over: call reset() before step()")
        if not isinstance(actions, Mapping):
            raise ActionError(
                f"step() takes a dict {{agent: action}} for every live agent "
                f"({', '.join(self.agents)}), got {type(actions).__name__}"
            )
        previous = self.decision
        events = self.server.serve(self._requests(actions))
        self.server.advance()
        events += self.sim.events
        self.sim.events = []
        distance = self._team_distance_m()
        log_d_opt = self._team_log_d_optimality()
        reward = (
            self.decision.explored_m2
            - previous.explored_m2
            - self.config.reward_travel_weight * (distance - self._distance_m)
            + self.config.reward_uncertainty_weight * (log_d_opt - self._log_d_opt)
        )
        self._distance_m, self._log_d_opt = distance, log_d_opt

        explored = self.decision.coverage >= self.config.done_coverage
        stuck = all(r.idle for r in self.sim.robots) and not any(
            np.isfinite(plan.lengths_m).any() for plan in self.decision.plans.values()
        )
        terminated = explored or stuck
        truncated = not terminated and self.sim.time_s >= self.config.max_time_s - 1e-9
        obs = self._observations()
        infos = self._infos(events)
        agents = self.agents
        rewards = {a: float(reward) for a in agents}
        terminations = {a: terminated for a in agents}
        truncations = {a: truncated for a in agents}
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state (see the module docstring): the merged map downsampled to
        ``state_map_px`` squared, and every robot's pose, goal and idle flag."""
        cells = self.decision.merged.cells
        s = self.config.state_map_px
        rows = (np.arange(s) * cells.shape[0]) // s
        cols = (np.arange(s) * cells.shape[1]) // s
        sampled = cells[np.ix_(rows, cols)]
        image = np.where(sampled == FREE, 1.0, np.where(sampled == OCCUPIED, 0.0, 0.5))
        share = min(self.sim.time_s / self.config.max_time_s, 1.0)
        origin, size = np.asarray(self.world.origin_xy_m), np.asarray(self.world.size_m)
        robots = []
        for robot in self.sim.robots:
            pose = robot.est_world_pose
            xy = (pose[:2] - origin) / size
            goal = xy if robot.idle else (robot.goal_world_xy_m - origin) / size
            robots.append(
                [
                    xy[0],
                    xy[1],
                    np.cos(pose[2]),
                    np.sin(pose[2]),
                    goal[0],
                    goal[1],
                    float(robot.idle),
                    share,
                ]
            )
        state = np.concatenate([image.ravel(), np.ravel(robots)]).astype(np.float32)
        return np.clip(state, self.state_space.low, self.state_space.high)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        frame = draw_frame(self.sim, self.decision.merged, self.decision.candidates.xy_m)
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None

    # ----------------------------------------------------------------- internals
    def _requests(self, actions: dict[str, int]) -> dict[int, int]:
        """Validate the actions: {robot index: candidate index} of the goal requests (WAIT
        left out)."""
        n_actions = self.config.max_candidates + 1
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ActionError(
                f"no action for live agent(s) {', '.join(missing)}: give every "
                f"live agent an action (WAIT = {self.wait_action})"
            )
        requests: dict[int, int] = {}
        for agent, action in actions.items():
            index = self.agent_index(agent)
            if agent not in self.agents:
                raise ActionError(f"agent {agent!r} is done; live agents: {self.agents}")
            if isinstance(action, np.ndarray) and action.shape == ():
                action = action.item()
            if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
                raise ActionError(
                    f"action for {agent!r} must be an integer in "
                    f"[0, {n_actions - 1}], got {action!r}"
                )
            if not 0 <= action < n_actions:
                raise ActionError(
                    f"action {action} for {agent!r} is out of range; valid: "
                    f"[0, {n_actions - 1}] ({n_actions - 1} = WAIT)"
                )
            if action != self.wait_action:
                requests[index] = int(action)
        return requests

    def _team_distance_m(self) -> float:
        return float(sum(robot.distance_m for robot in self.sim.robots))

    def _team_log_d_optimality(self) -> float:
        """Σ_robots log d_opt of the pose graphs; 0.0 unless the reward uses it (it costs a
        sparse factorisation per robot)."""
        if self.config.reward_uncertainty_weight == 0:
            return 0.0
        return float(sum(np.log(graph_d_optimality(robot.slam.graph)) for robot in self.sim.robots))

    def _mask(self, index: int) -> np.ndarray:
        mask = np.zeros(self.config.max_candidates + 1, dtype=np.int8)
        mask[-1] = 1
        plan = self.decision.plans.get(index)
        if plan is not None and index in self.decision.askable:
            mask[: len(plan.lengths_m)] = np.isfinite(plan.lengths_m)
        return mask

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        return {agent: self._observe(self._index[agent]) for agent in self.agents}

    def _observe(self, index: int) -> dict[str, np.ndarray]:
        sim, cfg, dec = self.sim, self.config, self.decision
        robot = sim.robots[index]
        pose = robot.est_world_pose
        c, s = np.cos(pose[2]), np.sin(pose[2])
        xy = dec.candidates.xy_m
        n = len(xy)
        table = np.zeros((cfg.max_candidates, CANDIDATE_FEATURES), dtype=np.float32)
        C = CandidateColumn
        if n:
            d = xy - pose[:2]
            table[:n, C.VALID] = 1.0
            table[:n, C.DX] = c * d[:, 0] + s * d[:, 1]
            table[:n, C.DY] = -s * d[:, 0] + c * d[:, 1]
            plan = dec.plans.get(index)
            lengths = plan.lengths_m if plan is not None else np.full(n, np.inf)
            table[:n, C.PATH_M] = np.where(np.isfinite(lengths), lengths, -1.0)
            table[:n, C.UNKNOWN] = dec.unknown_fraction
            others = [j for j in range(len(sim.robots)) if j != index]
            table[:n, C.ROBOT_M] = _nearest(xy, [sim.robots[j].est_world_pose[:2] for j in others])
            goals = [sim.robots[j].goal_world_xy_m for j in others]  # None: an idle robot
            table[:n, C.GOAL_M] = _nearest(xy, [goal for goal in goals if goal is not None])
            table[:n, C.OWN] = dec.candidates.seen_by[:, index]
        goal_dx = goal_dy = 0.0
        if not robot.idle:
            g = robot.goal_world_xy_m - pose[:2]
            goal_dx, goal_dy = c * g[0] + s * g[1], -s * g[0] + c * g[1]
        own = np.array(
            [
                float(robot.idle),
                pose[0],
                pose[1],
                c,
                s,
                goal_dx,
                goal_dy,
                sim.time_s / cfg.max_time_s,
            ],
            dtype=np.float32,
        )
        obs = {"candidates": table, "self": own, "action_mask": self._mask(index)}
        if cfg.obs_map_crop_px > 0:
            obs["map"] = self._map_crop(pose)
        return obs

    def _map_crop(self, pose: np.ndarray) -> np.ndarray:
        """Egocentric crop of the merged map, heading up, ``obs_map_crop_m`` on a side."""
        merged, cfg = self.decision.merged, self.config
        p = cfg.obs_map_crop_px
        image = map_image(merged.cells)  # row 0 = lowest y
        px_per_m = p / cfg.obs_map_crop_m
        center = merged.world_to_cell(pose[:2])
        # Rotate so the heading points to the crop's top (row p-1 before the flip below, row 0
        # after it).
        m = cv2.getRotationMatrix2D(
            (float(center[1]), float(center[0])),
            np.degrees(pose[2]) - 90.0,
            px_per_m * merged.resolution_m,
        )
        m[0, 2] += p / 2 - center[1]
        m[1, 2] += p / 2 - center[0]
        crop = cv2.warpAffine(
            image,
            m,
            (p, p),
            flags=cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=128,
        )
        return crop[::-1][None].copy()

    def _infos(self, events: list[Event]) -> dict[str, dict]:
        dec = self.decision
        ate, team_ate = self.sim.ate_m()
        infos = {}
        for agent in self.agents:
            index = self._index[agent]
            infos[agent] = {
                "coverage": dec.coverage,
                "explored_m2": dec.explored_m2,
                "time_s": self.sim.time_s,
                "ate_m": ate[index],
                "team_ate_m": team_ate,
                "loop_closures": self.sim.robots[index].slam.graph.num_loop_closures,
                "map_merged": self.sim.merger.merge_from_local[index] is not None,
                "events": [
                    {"time_s": e.time_s, "kind": e.kind, **e.detail}
                    for e in events
                    if e.robot == index
                ],
                "candidates_xy_m": dec.candidates.xy_m.copy(),
            }
        return infos

    def _show(self, frame: np.ndarray) -> None:
        try:
            import matplotlib
            import matplotlib.pyplot as plt
            from matplotlib.backends import BackendFilter, backend_registry
        except ImportError as err:
            raise ImportError(
                "render_mode='human' needs matplotlib: pip install 'acslam-env[eval]'"
            ) from err
        backend = matplotlib.get_backend().lower()
        if backend in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE):
            # No window can open (no display): say so once, and do not sleep every step.
            if not self._headless_warned:
                warnings.warn(
                    f"render_mode='human' shows nothing: matplotlib's backend is "
                    f"{backend!r} (no display). Use render_mode='rgb_array' to get "
                    "frames, or run where a display is available.",
                    stacklevel=3,
                )
                self._headless_warned = True
            return
        if self._window is None:
            fig, ax = plt.subplots()
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])


def _nearest(xy: np.ndarray, points: list[np.ndarray]) -> np.ndarray:
    """Distance from each of ``xy`` (K, 2) to the nearest of ``points``; -1 when there are none."""
    if not points:
        return np.full(len(xy), -1.0)
    pts = np.asarray(points)
    return np.sqrt(((xy[:, None, :] - pts[None]) ** 2).sum(-1)).min(axis=1)


def parallel_env(**settings: Any) -> ACSlamEnv:
    """The env as a PettingZoo ``ParallelEnv``; settings as in ``EnvConfig``."""
    return ACSlamEnv(**settings)


def raw_env(**settings: Any):
    """The AEC form of the env, without wrappers."""
    return parallel_to_aec(parallel_env(**settings))


def env(**settings: Any):
    """The AEC form with PettingZoo's standard checking wrappers."""
    aec = raw_env(**settings)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)
