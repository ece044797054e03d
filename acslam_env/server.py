"""Central-server services that coordinators call, as the paper's server nodes provide them.

Each service counts its work; evaluating frontier points also charges
``server_time_per_point_s`` of simulated time per point, so a coordinator that evaluates fewer
points serves its robots sooner, as on the real server.

The reward matrix R = [reward, x, y] (Ahmed et al. MFI 2024, Eq. 1) of a robot and a set of
points is Placed & Castellanos's reward (IROS 2021): the D-optimality of the robot's pose graph
hallucinated along its planned path to each point (``acslam_env.slam.hallucination``).
"""

from __future__ import annotations

import time
import weakref
from typing import TYPE_CHECKING

import numpy as np

from acslam_env import planning
from acslam_env.errors import ConfigError
from acslam_env.frontiers import unknown_fraction
from acslam_env.geometry import inverse, transform_points
from acslam_env.simulation import Plan
from acslam_env.slam.d_optimality import edge_weight, log_spanning_tree_count
from acslam_env.slam.hallucination import (
    INFO_RADIUS_M,
    entropy_variant_reward,
    hallucinated_d_optimality,
    hallucinated_node_indices,
    mean_ray_entropy,
)
from acslam_env.slam.occupancy import classify
from acslam_env.world import OccupancyGrid, cell_to_world

REWARD_VARIANTS = ("placed", "entropy")

if TYPE_CHECKING:
    from acslam_env.env import ACSlamEnv
    from acslam_env.slam.pose_graph import PoseGraph


class Server:
    """The services of one env. Agents are named as in the env (``robot_0`` ...).

    Attributes:
        points_evaluated: frontier points evaluated this episode (path lengths, rewards).
        calls: service calls that evaluated points this episode.
        reward_calls: ``reward_matrix`` calls this episode.
        hallucinated_nodes: pose-graph nodes hallucinated by those calls, in all.
        reward_wall_s: wall-clock time spent in them [s] (real time, not simulated).
    """

    def __init__(self, env: ACSlamEnv) -> None:
        # A weak reference: the env holds its server, and a cycle would keep a finished env's
        # maps alive until the garbage collector's rare full pass.
        self._env_ref = weakref.ref(env)
        self.reset()

    def __getstate__(self) -> dict:
        # A weak reference cannot be pickled (vectorised training copies envs): pickle the env
        # itself, whose cycle with this server pickle resolves, and weaken it again on load.
        state = self.__dict__.copy()
        state["_env_ref"] = self._env
        return state

    def __setstate__(self, state: dict) -> None:
        env = state.pop("_env_ref")
        self.__dict__.update(state)
        self._env_ref = weakref.ref(env)

    @property
    def _env(self) -> ACSlamEnv:
        env = self._env_ref()
        if env is None:
            raise ReferenceError("the env of this server no longer exists")
        return env

    def reset(self) -> None:
        self.points_evaluated = 0
        self.calls = 0
        self.reward_calls = 0
        self.hallucinated_nodes = 0
        self.reward_wall_s = 0.0

    def merged_map(self) -> OccupancyGrid:
        """The merged map in the world frame at the current decision point."""
        return self._env.decision.merged

    def merged_points(self) -> np.ndarray:
        """(K, 2) the merged, de-duplicated frontier list in the world frame [m]."""
        return self._env.decision.candidates.xy_m.copy()

    def own_candidates(self, agent: str) -> np.ndarray:
        """Indices into the candidate table of the points in the robot's own frontier list."""
        seen_by = self._env.decision.candidates.seen_by
        return np.flatnonzero(seen_by[:, self._env.agent_index(agent)])

    def estimated_pose(self, agent: str) -> np.ndarray:
        """(3,) the robot's pose as its SLAM estimates it, in the world frame."""
        return self._env.sim.estimated_world_pose(self._env.agent_index(agent))

    def pose_graph(self, agent: str) -> PoseGraph:
        """The robot's pose graph, in its own frame, as its SLAM holds it (read it only)."""
        return self._env.sim.slam[self._env.agent_index(agent)].graph

    def path_lengths_m(self, agent: str, xy_m: np.ndarray) -> np.ndarray:
        """(K,) path lengths [m] on the robot's own map to world points (inf: unreachable)."""
        xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        self._charge(len(xy_m))
        return self._env.sim.plan(self._env.agent_index(agent), xy_m).lengths_m

    def reward_matrix(
        self,
        agent: str,
        xy_m: np.ndarray,
        variant: str = "placed",
        info_radius_m: float = INFO_RADIUS_M,
    ) -> np.ndarray:
        """R = [reward, x, y]: the robot's reward of each world point, Placed's method.

        On the robot's own map and pose graph: one Dijkstra search from its estimated pose to
        all K points (``Simulation.plan``); the cell path to each reached point, in the robot's
        frame; ceil(P / 100) + 1 hallucinated nodes along it, each edge's information scaled by
        1 + u, u the unknown fraction of the robot's map within ``info_radius_m`` of the node;
        the reward is the D-optimality of the grown graph (``hallucinated_d_optimality``).

        ``variant="entropy"``: the multi-robot code's reward
        spann + (1 - H) · 10^digits(spann) + exp(-0.6 d) (``entropy_variant_reward``), spann the
        D-optimality above, H the mean entropy of the robot's map along the straight ray from
        its estimated position to the point, d their Euclidean distance [m].

        Counts K points (``points_evaluated``) and charges ``server_time_per_point_s`` · K of
        simulated server time, like every service that evaluates points.

        Args:
            agent: ``robot_i``.
            xy_m: (K, 2) points in the world frame [m].
            variant: ``"placed"`` or ``"entropy"``.
            info_radius_m: radius of the unknown fraction around a hallucinated node [m].

        Returns:
            float64 (K, 3): reward (``-inf`` where the robot's map has no path to the point),
            then the points' x and y as given.

        Raises:
            ConfigError: an unknown variant, or a radius that is not positive.
            ActionError: an unknown agent.
        """
        if variant not in REWARD_VARIANTS:
            raise ConfigError(f"reward variant {variant!r} is unknown; valid: "
                              f"{', '.join(REWARD_VARIANTS)}")
        if not info_radius_m > 0:
            raise ConfigError(f"info_radius_m must be > 0, got {info_radius_m}")
        index = self._env.agent_index(agent)
        started = time.perf_counter()
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        out = np.empty((len(xy), 3))
        out[:, 0] = -np.inf
        out[:, 1:] = xy
        if len(xy):
            spann, new_nodes = self._placed_rewards(index, xy, info_radius_m)
            ok = np.isfinite(spann)
            out[ok, 0] = spann[ok]
            if variant == "entropy":
                self._add_entropy_terms(index, xy, out)
            self.hallucinated_nodes += new_nodes
        self._charge(len(xy))
        self.reward_calls += 1
        self.reward_wall_s += time.perf_counter() - started
        return out

    def _placed_rewards(self, index: int, xy: np.ndarray,
                        info_radius_m: float) -> tuple[np.ndarray, int]:
        """(K,) D-optimality rewards (-inf: unreachable) and the nodes hallucinated in all."""
        sim = self._env.sim
        lmap = sim.maps[index]
        plan = self._plan(index, xy)
        origin = sim.crop_origin(lmap, *plan.offset_rc)
        paths: list[tuple[int, np.ndarray, np.ndarray]] = []
        for k in np.flatnonzero(np.isfinite(plan.lengths_m)):
            path_rc = planning.extract_path(plan.parent, plan.reached_rc[k], plan.start_rc)
            if len(path_rc) == 0:
                continue
            path_xy = cell_to_world(path_rc, lmap.resolution_m, origin)  # the robot's frame
            paths.append((int(k), path_xy, path_xy[hallucinated_node_indices(len(path_xy))]))
        rewards = np.full(len(xy), -np.inf)
        if not paths:
            return rewards, 0
        # The unknown fraction on the seen crop of the robot's map is the one on its whole map
        # (``to_grid()``): every cell outside the seen box has log-odds 0, UNKNOWN, and
        # ``unknown_fraction`` counts cells off the grid as UNKNOWN too.
        r0, c0, r1, c1 = sim.crop_box(index)
        grid = OccupancyGrid(classify(lmap.evidence[r0:r1, c0:c1]), lmap.resolution_m,
                             sim.crop_origin(lmap, r0, c0))
        nodes = np.concatenate([nodes_xy for _, _, nodes_xy in paths])
        u_all = unknown_fraction(grid, nodes, info_radius_m)
        graph = sim.slam[index].graph
        weights = edge_weight(graph.edge_info) if graph.num_edges else np.zeros(0)
        log_tree = log_spanning_tree_count(graph.num_nodes, graph.edge_i, graph.edge_j, weights)
        start = 0
        for k, path_xy, nodes_xy in paths:
            u = u_all[start: start + len(nodes_xy)]
            start += len(nodes_xy)
            rewards[k] = hallucinated_d_optimality(graph, path_xy, u, edge_weights=weights,
                                                   log_tree_count=log_tree)
        return rewards, len(nodes)

    def _add_entropy_terms(self, index: int, xy: np.ndarray, out: np.ndarray) -> None:
        sim = self._env.sim
        lmap = sim.maps[index]
        own = sim.robots[index].est_pose[:2]
        local = transform_points(inverse(sim.world_from_local[index]), xy)
        for k in np.flatnonzero(np.isfinite(out[:, 0])):
            h = mean_ray_entropy(lmap.logodds, lmap.resolution_m, lmap.origin_xy_m, own,
                                 local[k])
            d = float(np.hypot(*(local[k] - own)))
            out[k, 0] = entropy_variant_reward(out[k, 0], h, d)

    def _plan(self, index: int, xy_m: np.ndarray) -> Plan:
        """Paths from robot ``index`` to ``xy_m``: the decision point's own search when the
        points are all rows of its candidate table and nothing has moved since, else a new one."""
        decision, sim = self._env.decision, self._env.sim
        plan = decision.plans.get(index)
        table = decision.candidates.xy_m
        if plan is not None and decision.time_s == sim.time_s and len(table):
            match = np.all(np.isclose(xy_m[:, None, :], table[None], rtol=0, atol=1e-9), axis=2)
            if match.any(axis=1).all():
                rows = np.argmax(match, axis=1)
                return Plan(plan.offset_rc, plan.start_rc, plan.parent, plan.lengths_m[rows],
                            plan.reached_rc[rows])
        return sim.plan(index, xy_m)

    def _charge(self, points: int) -> None:
        self.points_evaluated += points
        self.calls += 1
        self._env.sim.charge_server(points)
