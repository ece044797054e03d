"""Coordination baselines users compare against: utility reduction, optimal assignment, random.

- ``utility``: W. Burgard, M. Moors, C. Stachniss, F. Schneider, "Coordinated Multi-Robot
  Exploration", IEEE Transactions on Robotics 21(3), 2005 (Table I, the coordination algorithm).
- ``hungarian``: the optimal assignment of idle robots to candidates (H. W. Kuhn, "The Hungarian
  Method for the Assignment Problem", 1955), ``scipy.optimize.linear_sum_assignment``.
- ``random``: a uniformly random reachable candidate for each robot (a floor for the others).

All three use the candidate table as the env gives it (no server reward): path lengths on each
robot's own map (column ``CandidateColumn.PATH_M``) and the merged map's unknown fraction around
each candidate (column ``CandidateColumn.UNKNOWN``). In async mode they serve
``server_capacity`` robots per cycle, lowest index first; the others WAIT.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.optimize import linear_sum_assignment

from acslam_env.frontiers.columns import CandidateColumn
from policies.base import (
    Coordinator,
    IndependentCoordinator,
    Infos,
    Observations,
    allowed_candidates,
    check_number,
)

__all__ = ["HungarianCoordinator", "RandomCoordinator", "UtilityCoordinator"]

# Cost of a robot-candidate pair the mask forbids: far above any path length [m].
_FORBIDDEN_COST = 1e9


class UtilityCoordinator(Coordinator):
    """Coordinated exploration by utility reduction (Burgard et al., T-RO 2005).

    The idle robots, in priority order, each take the candidate t maximising
    ``U_t · utility_scale_m - beta · V_t``, V_t its path length on the robot's own map [m].
    Every U_t starts at 1 and, for every goal already assigned (the goals robots are travelling
    to, and those given earlier in this decision), is multiplied by 1 - P(d), P(d) =
    max(0, 1 - d / lidar_range_m) the probability that a robot at that goal sees t, d their
    distance [m].

    Choice (Burgard et al. scale U and V by hand): U is dimensionless in [0, 1] and V in metres,
    so U is scaled to metres by ``utility_scale_m``, by default the lidar range: a candidate no
    other robot covers is worth one sensor range of travel, one at another robot's goal nothing.
    The goals that reduce U are those of robots still travelling (as in the paper, targets of
    the other robots), not the finished ones.

    Args:
        beta: β >= 0, weight of the travel cost (1).
        utility_scale_m: metres of travel one unit of utility is worth; None: the env's
            ``lidar_range_m``.
    """

    name = "utility"

    def __init__(self, beta: float = 1.0, utility_scale_m: float | None = None) -> None:
        super().__init__()
        check_number(self.name, "beta", beta, 0.0)
        if utility_scale_m is not None:
            check_number(self.name, "utility_scale_m", utility_scale_m, 0.0)
        self.beta = float(beta)
        self.utility_scale_m = utility_scale_m

    def _choose(self, idle: list[str], observations: Observations, infos: Infos) -> dict[str, int]:
        max_range = self.env.config.lidar_range_m
        scale = max_range if self.utility_scale_m is None else self.utility_scale_m
        xy_all = self.candidates_xy_m()
        targets = list(self.busy_goals_xy_m(observations))
        goals: dict[str, int] = {}
        for agent in idle:
            if len(goals) >= self.capacity:
                break
            allowed = allowed_candidates(observations[agent])
            if len(allowed) == 0:
                continue
            xy = xy_all[allowed]
            utility = np.ones(len(allowed))
            for goal in targets:
                d = np.hypot(*(xy - goal).T)
                utility *= 1.0 - np.maximum(0.0, 1.0 - d / max_range)
            cost = np.asarray(observations[agent]["candidates"])[allowed, CandidateColumn.PATH_M]
            k = int(allowed[int(np.argmax(utility * scale - self.beta * cost))])
            self._assign(goals, agent, k)
            targets.append(xy_all[k])
        return goals


class HungarianCoordinator(Coordinator):
    """Optimal assignment of the idle robots to distinct candidates (Kuhn 1955).

    Cost of robot i going to candidate t: ``V_it - alpha · gain_scale_m · u_t``, V_it the path
    length on robot i's own map [m] and u_t the unknown fraction of the merged map around t
    (``info_radius_m``; column ``CandidateColumn.UNKNOWN``). Masked pairs cost 1e9 and, when
    the assignment still needs one (more robots than reachable candidates), that robot WAITs.
    In async mode every idle robot enters the assignment and the first ``server_capacity`` of
    them (priority order) get their part of it.

    Choice: u_t is a share in [0, 1]; ``gain_scale_m`` turns it into metres, by default the
    lidar range (a fully unknown neighbourhood is worth one sensor range of travel).

    Args:
        alpha: α >= 0, weight of the information gain (1).
        gain_scale_m: metres of travel a fully unknown neighbourhood is worth; None: the env's
            ``lidar_range_m``.
    """

    name = "hungarian"

    def __init__(self, alpha: float = 1.0, gain_scale_m: float | None = None) -> None:
        super().__init__()
        check_number(self.name, "alpha", alpha, 0.0)
        if gain_scale_m is not None:
            check_number(self.name, "gain_scale_m", gain_scale_m, 0.0)
        self.alpha = float(alpha)
        self.gain_scale_m = gain_scale_m

    def _choose(self, idle: list[str], observations: Observations, infos: Infos) -> dict[str, int]:
        scale = self.env.config.lidar_range_m if self.gain_scale_m is None else self.gain_scale_m
        robots = [a for a in idle if len(allowed_candidates(observations[a]))]
        if not robots:
            return {}
        n_cols = len(observations[robots[0]]["action_mask"]) - 1
        cost = np.full((len(robots), n_cols), _FORBIDDEN_COST)
        for i, agent in enumerate(robots):
            allowed = allowed_candidates(observations[agent])
            table = np.asarray(observations[agent]["candidates"], dtype=np.float64)
            cost[i, allowed] = (
                table[allowed, CandidateColumn.PATH_M]
                - self.alpha * scale * table[allowed, CandidateColumn.UNKNOWN]
            )
        rows, cols = linear_sum_assignment(cost)
        goals: dict[str, int] = {}
        for i, t in sorted(zip(rows, cols, strict=True)):
            if len(goals) >= self.capacity:
                break
            if cost[i, t] < _FORBIDDEN_COST / 2:
                self._assign(goals, robots[i], int(t))
        return goals


class RandomCoordinator(IndependentCoordinator):
    """A uniformly random reachable candidate for each served idle robot.

    Args:
        seed: seed of the coordinator's own ``np.random.Generator``, made again at every
            ``reset(env)`` so an episode is a function of the env's seed and this one; None:
            fresh OS entropy at each reset.
    """

    name = "random"

    def __init__(self, seed: int | None = 0) -> None:
        super().__init__()
        if seed is not None:
            check_number(self.name, "seed", seed, 0, integer=True)
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def _on_reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def _pick(self, agent: str, obs: Mapping[str, np.ndarray], allowed: np.ndarray) -> int | None:
        return int(self.rng.choice(allowed))
