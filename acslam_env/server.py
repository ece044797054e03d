"""The central server over the simulation: its clock, its queue, and the services coordinators
call, as the paper's server nodes provide them.

The server owns the whole serving model. It advances the simulation to the next server cycle at
which robots ask for goals and it is free (``advance``); it serves the goal requests of a cycle
in priority order (robot_0 first), at most ``server_capacity`` of them in async mode, every
robot in sync mode, and defers the rest (``serve``). With ``retarget_period_s`` > 0 it also
stops every that many seconds (at a free server cycle) for a *retarget point*, at which busy
robots may be given a new goal. Every service that evaluates frontier
points counts them and charges the robot's request ``server_time_per_point_s`` of simulated
time per point, plus ``server_time_per_request_s`` once per request; at ``serve`` the decision's
charges are folded into the clock (``busy_until_s``): in async mode one request at a time (the
sum), in sync mode the robots' matrices of a round in parallel (the maximum over robots). A
robot served at a cycle is released onto its goal when the server has finished that work, so a
coordinator that evaluates fewer points serves its robots sooner, as on the real server; a robot
that arrives while the server is busy waits for the first cycle after it is free. A
merge-points request (``apply_merge_timeout``) may time out on a long list
(``merge_timeout_share``): the robot gets no points and asks again at the next cycle. What it
made of each request is an event (``RequestOutcome``).

The reward matrix R = [reward, x, y] (Ahmed et al. MFI 2024, Eq. 1) of a robot and a set of
points is Placed & Castellanos's reward (IROS 2021): the D-optimality of the robot's pose graph
hallucinated along its planned path to each point, computed by ``acslam_env.reward``; the
server times it and charges its clock for it.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from acslam_env import reward
from acslam_env.errors import ActionError
from acslam_env.navigation import Plan
from acslam_env.simulation import Decision, Event, Simulation
from acslam_env.world import OccupancyGrid

# A busy robot's request for a point this close to its goal, at a retarget point, is its own
# goal again: a no-op [m].
SAME_GOAL_M = 1e-6

if TYPE_CHECKING:
    from acslam_env.slam.pose_graph import PoseGraph


class RequestOutcome(enum.Enum):
    """What the server made of a robot's request, as ``GoalOutcome`` for goals: an ``Event``
    carries the value, the string written to records."""

    INVALID_ACTION = "invalid_action"  # a candidate the robot cannot reach
    DEFERRED = "deferred"  # past the cycle's capacity: asked again at the next cycle
    GOAL_ASSIGNED = "goal_assigned"
    GOAL_RETARGETED = "goal_retargeted"  # a busy robot's new goal, at a retarget point
    MERGE_TIMEOUT = "merge_timeout"  # its merge-points request timed out (no points)


class Server:
    """The central server of one env's simulation; agents are named ``robot_0`` ...

    Args:
        sim: the simulation it serves.
        agents: the agents' names, by robot index.

    Attributes:
        decision: the decision point the robots are at (``Simulation.decide``).
        busy_until_s: simulated time [s] until which the server computes (a property: this
            decision's charges included).
        next_cycle_s: simulated time [s] of the next server cycle.
        next_retarget_s: simulated time [s] of the next multiple of ``retarget_period_s``
            (unused when that is 0).
        points_evaluated: frontier points evaluated this episode (path lengths, rewards).
        calls: service calls that evaluated points this episode.
        requests: robot requests that used the server this episode (one per robot and
            decision at which it called a charging service, timed-out merges included).
        merge_requests: ``apply_merge_timeout`` calls; ``long_merge_requests`` those on long lists
            that the timeout rule counted; ``merge_timeouts`` those that timed out.
        reward_calls: ``reward_matrix`` calls this episode.
        hallucinated_nodes: pose-graph nodes hallucinated by those calls, in all.
        hallucinated_closures: loop closures hallucinated by them, in all
            (``hallucination_loop_closures``).
        reward_wall_s: wall-clock time spent in them [s] (real time, not simulated).
    """

    def __init__(self, sim: Simulation, agents: Sequence[str]) -> None:
        self.sim = sim
        self.config = sim.config
        self.agents = list(agents)
        self._index = {agent: i for i, agent in enumerate(self.agents)}
        self._decision: Decision | None = None
        self._reset_clock()

    @property
    def decision(self) -> Decision:
        """The decision point the robots are at; RuntimeError before ``reset``."""
        if self._decision is None:
            raise RuntimeError("the server has no decision point before reset()")
        return self._decision

    def _reset_clock(self) -> None:
        self._busy_s = 0.0  # committed work, up to the last fold
        # The decision's charges, in order: (robot index, seconds); ``_evaluating``: the robots
        # whose requests evaluated points at this decision, each pays the fixed cost once.
        self._charges: list[tuple[int, float]] = []
        self._evaluating: set[int] = set()
        self._events: list[Event] = []
        self._merge_outcome: bool | None = None  # sync: the round's one merge
        self.next_cycle_s = self.config.env_s(self.config.server_period_s)  # reset: cycle 0
        self.next_retarget_s = self.config.env_s(self.config.retarget_period_s)  # 0: none
        self._retarget_due = False
        self.points_evaluated = 0
        self.calls = 0
        self.reward_calls = 0
        self.hallucinated_nodes = 0
        self.hallucinated_closures = 0
        self.reward_wall_s = 0.0
        self.requests = 0
        self.merge_requests = 0
        self.long_merge_requests = 0
        self.merge_timeouts = 0

    def reset(self) -> Decision:
        """Start the episode's serving (after ``sim.reset``): the first decision point."""
        self._reset_clock()
        self._decision = self.sim.decide()
        return self._decision

    def agent_index(self, agent: str) -> int:
        try:
            return self._index[agent]
        except KeyError:
            raise ActionError(
                f"unknown agent {agent!r}; agents are {', '.join(self.agents)}"
            ) from None

    # ------------------------------------------------------------------------ clock
    @property
    def busy_until_s(self) -> float:
        """Simulated time [s] until which the server computes, this decision's charges
        included: from now (or the end of earlier work), in async mode the sum of the requests'
        costs (one request at a time), in sync mode their maximum (the robots' matrices of a
        round are computed in parallel). A request that evaluated points costs
        ``server_time_per_request_s`` plus ``server_time_per_point_s`` per point; one whose
        merge timed out, ``merge_timeout_s``."""
        if not self._charges:
            return self._busy_s
        per_robot: dict[int, float] = {}
        for index, seconds in self._charges:
            if index not in per_robot:
                per_robot[index] = (
                    self.config.server_time_per_request_s if index in self._evaluating else 0.0
                )
            per_robot[index] += seconds
        t = max(self._busy_s, self.sim.time_s)
        if self.config.coordination == "sync":
            return t + max(per_robot.values())
        for seconds in per_robot.values():
            t += seconds
        return t

    def _fold(self) -> set[int]:
        """Commit this decision's charges to the clock (``busy_until_s``); the robots whose
        requests used the server."""
        requesting = {index for index, _ in self._charges}
        if requesting:
            self._busy_s = self.busy_until_s
            self.requests += len(requesting)
        self._charges, self._evaluating = [], set()
        self._merge_outcome = None
        return requesting

    def _charge(self, index: int, points: int) -> None:
        """Count ``points`` evaluated for robot ``index``'s request, and charge the clock
        ``server_time_per_point_s`` each (and, once per request, the fixed cost)."""
        self.points_evaluated += points
        self.calls += 1
        self._evaluating.add(index)
        self._charges.append((index, points * self.config.server_time_per_point_s))

    # --------------------------------------------------------------------- serving
    def serve(self, requests: Mapping[int, int]) -> list[Event]:
        """Serve this cycle's goal requests {robot index: candidate index} in priority order.

        A request of a robot that is not askable here (``Decision.askable``: a busy robot
        outside retarget points) is ignored; one for a candidate the robot cannot reach is an
        ``invalid_action`` event; past the cycle's capacity a request is ``deferred``. The
        decision's charges are committed first (``busy_until_s``); a served robot is released
        onto its goal when the server is free, ``controller_overhead_s`` later when its request
        used the server (the controller's loop; a coordinator that runs on the robot, calling no
        service, has none). At a retarget point a busy robot's request for a candidate other
        than its goal replaces the goal (``goal_retargeted``; served like a goal, in the same
        capacity, and released the same way: a retarget that used no service goes on at once,
        one that used the server holds the robot until its release); a request for its own
        goal point is a no-op (it goes on, timers running). The events also carry this
        decision's ``merge_timeout`` events.
        """
        sim, decision = self.sim, self.decision
        now = sim.time_s
        requesting = self._fold()
        release_s = max(now, self._busy_s)
        overhead_s = self.config.env_s(self.config.controller_overhead_s)
        capacity = (
            self.config.server_capacity if self.config.coordination == "async" else len(sim.robots)
        )
        events, self._events = self._events, []
        for index in sorted(requests):
            k, robot = requests[index], sim.robots[index]
            if index not in decision.askable:
                continue
            plan = decision.plans.get(index)
            if plan is None or not k < len(plan.lengths_m) or not np.isfinite(plan.lengths_m[k]):
                events.append(Event(now, index, RequestOutcome.INVALID_ACTION.value, {"action": k}))
                continue
            goal = decision.candidates.xy_m[k]
            previous = None if robot.idle else robot.goal_world_xy_m
            if previous is not None and np.allclose(goal, previous, rtol=0, atol=SAME_GOAL_M):
                continue  # its own goal again: keep going
            if capacity == 0:
                events.append(Event(now, index, RequestOutcome.DEFERRED.value, {"action": k}))
                continue
            sim.move_base.send(
                robot, plan, k, goal, release_s + (overhead_s if index in requesting else 0.0)
            )
            capacity -= 1
            if previous is None:
                events.append(
                    Event(
                        now, index, RequestOutcome.GOAL_ASSIGNED.value, {"goal_xy_m": goal.tolist()}
                    )
                )
            else:
                events.append(
                    Event(
                        now,
                        index,
                        RequestOutcome.GOAL_RETARGETED.value,
                        {"goal_xy_m": goal.tolist(), "previous_goal_xy_m": previous.tolist()},
                    )
                )
        return events

    def advance(self) -> Decision:
        """Tick the simulation to the next server cycle at which robots ask for goals and the
        server is free, or to the end of the episode; the decision point there.

        With ``retarget_period_s`` > 0 a retarget falls due at every multiple of it from reset;
        the first server cycle at or after it at which the server is free is a decision point
        (a *retarget point*) even when no robot asks for a goal, and there the busy robots are
        askable too (``Simulation.decide``). Multiples passed while the server is busy make
        one retarget point, when it is free."""
        sim, period = self.sim, self.config.env_s(self.config.server_period_s)
        retarget_s = self.config.env_s(self.config.retarget_period_s)
        self._fold()
        retarget = False
        while sim.time_s < self.config.max_time_s - 1e-9:
            sim.tick()
            if retarget_s > 0 and sim.time_s + 1e-9 >= self.next_retarget_s:
                self._retarget_due = True
                self.next_retarget_s = (np.floor(sim.time_s / retarget_s + 1e-9) + 1) * retarget_s
            if sim.time_s + 1e-9 >= self.next_cycle_s:
                self.next_cycle_s = (np.floor(sim.time_s / period + 1e-9) + 1) * period
                if sim.time_s + 1e-9 >= self._busy_s and (sim.decision_due() or self._retarget_due):
                    retarget, self._retarget_due = self._retarget_due, False
                    break
        self._decision = sim.decide(retarget)
        return self._decision

    # -------------------------------------------------------------------- services
    def merged_map(self) -> OccupancyGrid:
        """The merged map in the world frame at the current decision point."""
        return self.decision.merged

    def merged_points(self) -> np.ndarray:
        """(K, 2) the merged, de-duplicated frontier list in the world frame [m]."""
        return self.decision.candidates.xy_m.copy()

    def apply_merge_timeout(self, agent: str, rows: np.ndarray) -> np.ndarray:
        """The robot's merge-points request on the candidate rows ``rows`` (its merged list),
        which merges nothing (``merged_points`` is the merged list) but may time out: the same
        rows, or none when the request times out.

        The paper's merge-points client gives up after ``merge_timeout_s`` and returns an empty
        list; the robot asks again at the next cycle. The reference gives no merge time per
        point, only the share of long requests that timed out (80-90 % of those on lists of
        >= 50 points), so the rule is that share, spread evenly and deterministically: the
        k-th long request (at least ``merge_timeout_min_points`` rows) of the episode times out
        when ceil(k · share) > ceil((k - 1) · share) (share 0.85: the 1st to 6th, 8th to 13th,
        ...; 0.8: four of every five). In sync mode a round has one merge, so every robot of the
        decision gets the first request's outcome. A timed-out request holds the server for
        ``merge_timeout_s``, evaluates no point, and is a ``merge_timeout`` event; requests
        that succeed cost nothing here (the fixed cost per request covers the merge).
        """
        index = self.agent_index(agent)
        rows = np.asarray(rows, dtype=np.intp).reshape(-1)
        cfg = self.config
        self.merge_requests += 1
        long = len(rows) >= cfg.merge_timeout_min_points
        if cfg.coordination == "sync" and self._merge_outcome is not None:
            timed_out = self._merge_outcome
        else:
            timed_out = False
            if long and cfg.merge_timeout_share > 0:
                self.long_merge_requests += 1
                k = self.long_merge_requests
                share = cfg.merge_timeout_share
                timed_out = math.ceil(k * share - 1e-9) > math.ceil((k - 1) * share - 1e-9)
            self._merge_outcome = timed_out
        if not timed_out:
            return rows
        self.merge_timeouts += 1
        self._charges.append((index, cfg.merge_timeout_s))
        self._events.append(
            Event(self.sim.time_s, index, RequestOutcome.MERGE_TIMEOUT.value, {"points": len(rows)})
        )
        return rows[:0]

    def own_candidates(self, agent: str) -> np.ndarray:
        """Indices into the candidate table of the points in the robot's own frontier list."""
        return np.flatnonzero(self.decision.candidates.seen_by[:, self.agent_index(agent)])

    def estimated_pose(self, agent: str) -> np.ndarray:
        """(3,) the robot's pose as its SLAM estimates it, in the world frame."""
        return self.sim.robots[self.agent_index(agent)].est_world_pose

    def pose_graph(self, agent: str) -> PoseGraph:
        """The robot's pose graph, in its own frame, as its SLAM holds it (read it only)."""
        return self.sim.robots[self.agent_index(agent)].slam.graph

    def path_lengths_m(self, agent: str, xy_m: np.ndarray) -> np.ndarray:
        """(K,) path lengths [m] on the robot's own map to world points (inf: unreachable)."""
        xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        self._charge(self.agent_index(agent), len(xy_m))
        return self.sim.navigator.plan(self.sim.robots[self.agent_index(agent)], xy_m).lengths_m

    def reward_matrix(
        self,
        agent: str,
        xy_m: np.ndarray,
        variant: str = "placed",
        info_radius_m: float = reward.INFO_RADIUS_M,
    ) -> np.ndarray:
        """R = [reward, x, y]: the robot's reward of each world point, Placed's method.

        On the robot's own map and pose graph: one Dijkstra search from its estimated pose to
        all K points (``Navigator.plan``, within ``planner_window_m`` and with
        ``unknown_cost``, the robot's own planner); the cell path to each reached point, in the
        robot's frame; ceil(P / 100) + 1 hallucinated nodes along it (or one per
        ``hallucination_node_spacing_m`` of path, plus one), each edge's information scaled by
        1 + u, u the unknown fraction of the robot's map within ``info_radius_m`` of the node;
        with ``hallucination_loop_closures``, Placed's hallucinated loop closures where more
        than 3 % of that disc is occupied; the reward is the D-optimality of the grown graph
        (``acslam_env.reward``).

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
        spec = reward.RewardSpec(
            variant=variant,
            info_radius_m=info_radius_m,
            node_spacing_m=self.config.hallucination_node_spacing_m,
            loop_closures=self.config.hallucination_loop_closures,
        )
        index = self.agent_index(agent)
        started = time.perf_counter()
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        out = np.empty((0, 3))
        if len(xy):
            robot = self.sim.robots[index]
            result = reward.reward_matrix(
                robot, self.sim.navigator, self._plan(index, xy), xy, spec
            )
            out = result.matrix
            self.hallucinated_nodes += result.hallucinated_nodes
            self.hallucinated_closures += result.hallucinated_closures
        self._charge(index, len(xy))
        self.reward_calls += 1
        self.reward_wall_s += time.perf_counter() - started
        return out

    def _plan(self, index: int, xy_m: np.ndarray) -> Plan:
        """Paths from robot ``index`` to ``xy_m``: the decision point's own search when the
        points are all rows of its candidate table and nothing has moved since, else a new one."""
        decision, sim = self.decision, self.sim
        plan = decision.plans.get(index)
        table = decision.candidates.xy_m
        if plan is not None and decision.time_s == sim.time_s and len(table):
            match = np.all(np.isclose(xy_m[:, None, :], table[None], rtol=0, atol=1e-9), axis=2)
            if match.any(axis=1).all():
                return plan.rows(np.argmax(match, axis=1))
        return sim.navigator.plan(sim.robots[index], xy_m)
