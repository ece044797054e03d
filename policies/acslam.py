"""``acslam``: efficient frontier management and spread for collaborative active SLAM.

M. F. Ahmed, M. Maragliano, V. Frémont, C. T. Recchiuto, A. Sgorbissa, "Efficient Frontier
Management for Collaborative Active SLAM", MFI 2024, over the reward of J. A. Placed,
J. A. Castellanos, "Fast Autonomous Robotic Exploration Using the Underlying Graph Structure",
IROS 2021.

For each request the central server

1. takes the merged list: every candidate of the shared table the requesting robot can reach
   (its action mask); with ``candidates="merged"``, as the paper's server ran it, every row of
   the table, reachable or not: the server merges all robots' lists and manages them before any
   plan, and the controller's reward of a point it cannot plan is -inf (still charged);
2. frontier management (III-A, ``management.manage_frontiers``): keeps the points whose circle
   of radius RAD on the merged map is at least PER_UNK % unknown; RAD grows by ``rad_step_m``
   while more than MAX_PTS remain, PER_UNK drops by ``per_unk_step`` while fewer than MIN_PTS
   remain (the paper's values: ``management.PAPER_MANAGEMENT``);
3. computes the robot's reward matrix R = [reward, x, y] on the kept points
   (``server.reward_matrix``, which counts the points and charges server time);
4. spread policy (III-B, ``management.spread_update``): R_new = R_old - K / d² for every goal
   assigned so far in the episode (all robots), K = max reward / number of targets assigned, d
   the distance to that goal; a point equal to an assigned goal gets -inf;
5. sends the robot to the best finite reward.

Synchronous mode (III-C): every robot is idle; they are served in priority order robot_0,
robot_1, ..., each goal entering the spread of the next robot's matrix. Asynchronous mode: the
server answers ``server_capacity`` requests per cycle (1 by default), lowest index first, except
that a robot that has waited ``goal_skip_wait`` cycles goes first
(``management.serving_order``); the other robots WAIT and their counters grow.

Choices where the paper is silent:

- Zero points left after filtering (with MIN_PTS = 0 the "fewer than MIN_PTS" rule never fires):
  ``on_empty="relax"`` (default) lowers PER_UNK by a step again, as the MIN_PTS rule does, until
  points pass (at PER_UNK = 0 all do, i.e. the unfiltered list). The paper's Table I reports
  PER_UNK at 50 % and <= 40 % in up to 64 % of the decisions with MIN_PTS = 0, which only an
  empty list lowering PER_UNK explains. ``"unfiltered"`` takes the whole list at once,
  ``"wait"`` leaves the robot idle until the next cycle.
- PER_UNK and RAD start from their configured values at every request (the paper: "the a-priori
  fixed given percentage"); the adaptation does not carry over between requests.
- The rounds are bounded (``max_rounds``); when they run out the last list stands.
- A served robot that gets no goal (nothing reachable, no finite reward) does not use a server
  slot: the next robot in the serving order is tried; its wait counter keeps growing.
- Points of the merged list that are goals assigned before leave it before management (the
  spread would give them -inf anyway); otherwise, in sync mode, a kept list holding only the
  previous robot's goal would leave the next robot without a goal for a whole round.
- The goals of the spread are those this coordinator assigned in the episode, including goals
  that were reached since (the paper: "all the goals set so far").
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from acslam_env.errors import ConfigError
from acslam_env.reward import REWARD_VARIANTS
from policies.base import (
    Coordinator,
    Infos,
    Observations,
    allowed_candidates,
    check_choice,
)
from policies.mags import best_finite
from policies.management import (
    PAPER_MANAGEMENT,
    SAME_GOAL_DISTANCE_M,
    ManagementParameters,
    manage_frontiers,
    next_waits,
    serving_order,
    spread_update,
)

__all__ = ["ACSlamCoordinator"]


class ACSlamCoordinator(Coordinator):
    """The paper's coordinator: frontier management, reward matrices, spread, priorities.

    Args:
        per_unk, rad_m, min_pts, max_pts, rad_step_m, per_unk_step, max_rounds,
        goal_skip_wait: the fields of ``management.ManagementParameters`` (PER_UNK [%], RAD
            [m], MIN_PTS, MAX_PTS, RAD step [m], PER_UNK step [percentage points], the bound
            on the filtering rounds, GOAL_SKIP_WAIT), which checks them; the defaults are the
            paper's (``management.PAPER_MANAGEMENT``).
        on_empty: what an empty filtered list does: "relax", "unfiltered" or "wait" (see the
            module docstring).
        reward_variant: the ``variant`` passed to ``server.reward_matrix`` ("placed").
        candidates: the merged list a request starts from: "reachable" (the candidates the
            robot can reach) or "merged" (every candidate of the table, as the paper's server
            held it: the merge-points call, its timeout and the management see the whole list,
            and the reward is computed, and charged, for every kept point; see the module
            docstring).

    Attributes:
        decisions: one dict per request the server processed: ``time_s``, ``agent``,
            ``points_before`` (the merged list), ``already_assigned`` (points of it that are
            goals assigned before, left out), ``points_after``, ``per_unk`` and ``rad_m`` (the
            values used), ``rounds``, ``tried`` ([(PER_UNK, RAD), ...]), ``action`` (None:
            WAIT), ``goal_xy_m`` and ``merge_timeout`` (the merge-points call timed out:
            ``server.apply_merge_timeout``; then PER_UNK = RAD = 0, as the public runs log it); for
            the paper's Tables I and II (with and without the timed-out requests) and Fig. 5.
        management: the ``ManagementParameters`` built from the arguments above (each is also
            an attribute: ``per_unk``, ``rad_m``, ...).
        waits: robot index -> server cycles it has waited (async mode).
    """

    name = "acslam"
    ON_EMPTY: ClassVar[tuple[str, ...]] = ("relax", "unfiltered", "wait")
    CANDIDATES: ClassVar[tuple[str, ...]] = ("reachable", "merged")

    def __init__(
        self,
        per_unk: float = PAPER_MANAGEMENT.per_unk,
        rad_m: float = PAPER_MANAGEMENT.rad_m,
        min_pts: int = PAPER_MANAGEMENT.min_pts,
        max_pts: int = PAPER_MANAGEMENT.max_pts,
        rad_step_m: float = PAPER_MANAGEMENT.rad_step_m,
        per_unk_step: float = PAPER_MANAGEMENT.per_unk_step,
        max_rounds: int = PAPER_MANAGEMENT.max_rounds,
        goal_skip_wait: int = PAPER_MANAGEMENT.goal_skip_wait,
        on_empty: str = "relax",
        reward_variant: str = "placed",
        candidates: str = "reachable",
    ) -> None:
        super().__init__()
        try:
            self.management = ManagementParameters(
                per_unk=per_unk,
                rad_m=rad_m,
                min_pts=min_pts,
                max_pts=max_pts,
                rad_step_m=rad_step_m,
                per_unk_step=per_unk_step,
                goal_skip_wait=goal_skip_wait,
                max_rounds=max_rounds,
            )
        except ConfigError as err:
            raise ConfigError(f"{self.name}: {err}") from None
        check_choice(self.name, "on_empty", on_empty, self.ON_EMPTY)
        check_choice(self.name, "reward_variant", reward_variant, REWARD_VARIANTS)
        check_choice(self.name, "candidates", candidates, self.CANDIDATES)
        self.candidates = candidates
        self.on_empty = on_empty
        self.reward_variant = reward_variant
        self.decisions: list[dict[str, Any]] = []
        self.waits: dict[int, int] = {}

    # The management parameters, read-only (``management`` is frozen).
    per_unk = property(lambda self: self.management.per_unk)
    rad_m = property(lambda self: self.management.rad_m)
    min_pts = property(lambda self: self.management.min_pts)
    max_pts = property(lambda self: self.management.max_pts)
    rad_step_m = property(lambda self: self.management.rad_step_m)
    per_unk_step = property(lambda self: self.management.per_unk_step)
    max_rounds = property(lambda self: self.management.max_rounds)
    goal_skip_wait = property(lambda self: self.management.goal_skip_wait)

    def _on_reset(self) -> None:
        self.decisions = []
        self.waits = {}

    def _choose(self, idle: list[str], observations: Observations, infos: Infos) -> dict[str, int]:
        env = self.env
        if self.sync:
            order = idle
        else:
            ranked = serving_order(
                [env.agent_index(a) for a in idle], self.waits, self.goal_skip_wait
            )
            order = [env.possible_agents[i] for i in ranked]
        goals: dict[str, int] = {}
        for agent in order:
            if len(goals) >= self.capacity:
                break
            k = self._serve(agent, observations[agent], infos.get(agent, {}))
            if k is not None:
                self._assign(goals, agent, k)
        if not self.sync:
            self.waits = next_waits(
                [env.agent_index(a) for a in idle], [env.agent_index(a) for a in goals], self.waits
            )
        return goals

    def _serve(self, agent: str, obs: Any, info: Any) -> int | None:
        """One request: the merged list, management, reward matrix, spread, best point."""
        server = self.env.server
        reachable = allowed_candidates(obs)
        allowed = (
            np.arange(len(self.candidates_xy_m())) if self.candidates == "merged" else reachable
        )
        record: dict[str, Any] = {
            "time_s": info.get("time_s"),
            "agent": agent,
            "points_before": len(allowed),
            "points_after": 0,
            "per_unk": self.per_unk,
            "rad_m": self.rad_m,
            "rounds": 0,
            "tried": [],
            "action": None,
            "goal_xy_m": None,
            "merge_timeout": False,
        }
        self.decisions.append(record)
        # The merge-points call: on a long list it may time out and return nothing (logged,
        # as the public runs log it, with PER_UNK = RAD = 0); the robot asks again next cycle.
        if len(allowed) and len(server.apply_merge_timeout(agent, allowed)) == 0:
            record.update(merge_timeout=True, per_unk=0.0, rad_m=0.0)
            return None
        # Goals already assigned can never be chosen again (their reward is -inf): they leave
        # the list before management, so they take no place among the MAX_PTS points.
        if self.assigned_goals_xy_m and len(allowed):
            goals = np.asarray(self.assigned_goals_xy_m)
            d2 = ((self.candidates_xy_m()[allowed, None, :] - goals[None]) ** 2).sum(axis=-1)
            allowed = allowed[(d2 >= SAME_GOAL_DISTANCE_M**2).all(axis=1)]
        record["already_assigned"] = record["points_before"] - len(allowed)
        if len(allowed) == 0:
            return None
        xy = self.candidates_xy_m()[allowed]
        selection = manage_frontiers(
            server.merged_map(), xy, self.management, relax_when_empty=self.on_empty == "relax"
        )
        kept = allowed[selection.keep]
        if len(kept) == 0 and self.on_empty == "unfiltered":
            kept = allowed
        record.update(
            points_after=len(kept),
            per_unk=selection.per_unk,
            rad_m=selection.rad_m,
            rounds=selection.rounds,
            tried=list(selection.tried),
        )
        if len(kept) == 0:
            return None
        R = server.reward_matrix(agent, self.candidates_xy_m()[kept], variant=self.reward_variant)
        R = spread_update(R, self.assigned_goals_xy_m)
        # The action mask has the last word: a point the env does not let it take is -inf.
        best = best_finite(np.where(np.isin(kept, reachable), R[:, 0], -np.inf))
        if best is None:
            return None
        k = int(kept[best])
        record.update(action=k, goal_xy_m=self.candidates_xy_m()[k].tolist())
        return k
