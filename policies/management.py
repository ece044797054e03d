"""The central server's frontier management, spread policy and serving order, as pure functions.

Reference: M. F. Ahmed, M. Maragliano, V. Frémont, C. T. Recchiuto, A. Sgorbissa, "Efficient
Frontier Management for Collaborative Active SLAM", MFI 2024 (Sections III-A to III-C).

- Frontier management (III-A): keep a point when the percentage of UNKNOWN cells in a
  discretised circle of radius RAD around it, on the merged map, is at least PER_UNK
  (``filter_points``). When more than MAX_PTS points remain, RAD grows by a step and the list is
  filtered again; when fewer than MIN_PTS remain, PER_UNK drops by a step and the list is
  filtered again (``adapt_filter``, ``manage_frontiers``). The paper's values of these
  parameters are ``PAPER_MANAGEMENT``, a ``ManagementParameters``.
- Spread policy (III-B): R_new = R_old - K / d² for every goal assigned so far, with
  K = max reward / number of targets assigned and d the Euclidean distance to that goal
  (``spread_update``).
- Asynchronous serving (III-B, III-C): one request per server cycle, lowest robot index first,
  except that a robot that has waited GOAL_SKIP_WAIT cycles goes first (``serving_order``,
  ``next_waits``, ``serve_cycle``).

Choices where the paper is silent are marked "Choice:" below.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from acslam_env.frontiers import unknown_fraction
from acslam_env.world import OccupancyGrid
from policies.base import check_number

__all__ = [
    "PAPER_MANAGEMENT",
    "SAME_GOAL_DISTANCE_M",
    "FrontierSelection",
    "ManagementParameters",
    "adapt_filter",
    "filter_points",
    "manage_frontiers",
    "next_waits",
    "serve_cycle",
    "serving_order",
    "spread_constant",
    "spread_update",
    "unknown_percent",
]

# A point closer than this to an assigned goal *is* that goal: its reward becomes -inf, so the
# server never chooses an already chosen goal (III-C) [m].
SAME_GOAL_DISTANCE_M = 1e-6
# Percentages are compared with this slack, so 3 unknown cells of 5 count as 60 % exactly.
_PERCENT_EPS = 1e-9


# ------------------------------------------------------------------------------ parameters
@dataclass(frozen=True)
class ManagementParameters:
    """The server's frontier-management and serving parameters (Ahmed et al. 2024).

    The defaults are the paper's: Section IV-A initialises PER_UNK, RAD, MIN_PTS and MAX_PTS
    to 60 %, 1 m, 0 and 10; Section III-A raises RAD by 0.25 m and lowers PER_UNK by 10
    (percentage points) per round. GOAL_SKIP_WAIT (III-B) is "a certain predefined
    threshold" in the paper: 5 is this library's choice, as is ``max_rounds``.

    Built from bad values it raises a ``ConfigError`` naming the parameter and its range; the
    values are stored as float / int.

    Attributes:
        per_unk: PER_UNK, initial percentage of unknown cells a point's circle needs [%],
            in [0, 100].
        rad_m: RAD, initial radius of that circle [m], >= 1e-3.
        min_pts: MIN_PTS, below this many points PER_UNK is lowered, >= 0.
        max_pts: MAX_PTS, above this many points RAD is raised, >= ``min_pts``.
        rad_step_m: RAD increment per round [m], >= 0.
        per_unk_step: PER_UNK decrement per round [percentage points], in (0, 100].
        goal_skip_wait: GOAL_SKIP_WAIT, server cycles a robot may wait before it is served
            first (asynchronous mode), >= 1.
        max_rounds: bound on the filtering rounds per request (not in the paper), >= 1.
    """

    per_unk: float = 60.0
    rad_m: float = 1.0
    min_pts: int = 0
    max_pts: int = 10
    rad_step_m: float = 0.25
    per_unk_step: float = 10.0
    goal_skip_wait: int = 5
    max_rounds: int = 20

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, "per_unk", self.per_unk, 0.0, 100.0)
        check_number(owner, "rad_m", self.rad_m, 1e-3)
        check_number(owner, "min_pts", self.min_pts, 0, integer=True)
        check_number(owner, "max_pts", self.max_pts, self.min_pts, integer=True)
        check_number(owner, "rad_step_m", self.rad_step_m, 0.0)
        check_number(owner, "per_unk_step", self.per_unk_step, 1e-6, 100.0)
        check_number(owner, "goal_skip_wait", self.goal_skip_wait, 1, integer=True)
        check_number(owner, "max_rounds", self.max_rounds, 1, integer=True)
        for name, kind in (
            ("per_unk", float),
            ("rad_m", float),
            ("min_pts", int),
            ("max_pts", int),
            ("rad_step_m", float),
            ("per_unk_step", float),
            ("goal_skip_wait", int),
            ("max_rounds", int),
        ):
            object.__setattr__(self, name, kind(getattr(self, name)))


PAPER_MANAGEMENT = ManagementParameters()
"""The paper's values (the defaults of ``ManagementParameters``)."""


# ------------------------------------------------------------------------ frontier management
def unknown_percent(grid: OccupancyGrid, xy_m: np.ndarray, rad_m: float) -> np.ndarray:
    """(K,) percentage [0, 100] of UNKNOWN cells in the discretised circle of radius ``rad_m``
    [m] around each world point (K, 2) [m] (``acslam_env.frontiers.unknown_fraction``)."""
    xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    if len(xy_m) == 0:
        return np.zeros(0)
    return 100.0 * unknown_fraction(grid, xy_m, rad_m)


def filter_points(
    grid: OccupancyGrid, xy_m: np.ndarray, per_unk: float, rad_m: float
) -> np.ndarray:
    """(K,) bool: the points whose circle of radius ``rad_m`` [m] on ``grid`` is at least
    ``per_unk`` [%] unknown (the paper's border points; the others are dropped)."""
    return unknown_percent(grid, xy_m, rad_m) >= per_unk - _PERCENT_EPS


@dataclass(frozen=True)
class FrontierSelection:
    """The outcome of frontier management on one list of points.

    Attributes:
        keep: (K,) bool, the points kept.
        per_unk: PER_UNK [%] of the final round.
        rad_m: RAD [m] of the final round.
        tried: (PER_UNK [%], RAD [m]) of every round, in order.
        counts: points kept in every round, in order.
    """

    keep: np.ndarray
    per_unk: float
    rad_m: float
    tried: tuple[tuple[float, float], ...]
    counts: tuple[int, ...]

    @property
    def rounds(self) -> int:
        return len(self.tried)


def adapt_filter(
    percent_at: Callable[[float], np.ndarray],
    params: ManagementParameters = PAPER_MANAGEMENT,
    relax_when_empty: bool = True,
) -> FrontierSelection:
    """The MIN_PTS / MAX_PTS adaptation of PER_UNK and RAD (Ahmed et al. 2024, III-A).

    Each round keeps the points with ``percent_at(RAD) >= PER_UNK``; then

    1. more than MAX_PTS kept: RAD += the RAD step and filter again;
    2. else fewer than MIN_PTS kept: PER_UNK -= the PER_UNK step and filter again;
    3. else done.

    Choice (the paper is silent): with ``relax_when_empty``, an *empty* list also lowers
    PER_UNK (rule 2 with "fewer than max(MIN_PTS, 1)"). With the paper's MIN_PTS = 0, rule 2 as
    written never fires, yet its Table I reports PER_UNK at 50 % and <= 40 % for a large share of
    the decisions: only an empty list lowering PER_UNK explains that. At PER_UNK = 0 every point
    is kept, so this ends at worst with the unfiltered list; a robot with candidates always gets
    some.

    Termination: at most ``params.max_rounds`` rounds; PER_UNK never goes below 0; RAD is not
    raised once PER_UNK is 0 (every point passes, a larger circle changes nothing). When the
    rounds run out, the last round's list stands, even if it holds more than MAX_PTS points.

    Args:
        percent_at: RAD [m] -> (K,) unknown percentage [0, 100] of each point within RAD.
        params: PER_UNK, RAD, MIN_PTS, MAX_PTS, their steps and the bound on the rounds
            (``goal_skip_wait`` is not used here); the paper's by default.
        relax_when_empty: whether an empty list lowers PER_UNK (see above).

    Returns:
        The kept points, the final PER_UNK and RAD and every round's (PER_UNK, RAD) and count.
    """
    cache: dict[float, np.ndarray] = {}
    tried: list[tuple[float, float]] = []
    counts: list[int] = []
    per_unk, rad_m = params.per_unk, params.rad_m
    keep = np.zeros(0, dtype=bool)
    for _ in range(params.max_rounds):
        if rad_m not in cache:
            cache[rad_m] = np.asarray(percent_at(rad_m), dtype=np.float64)
        keep = cache[rad_m] >= per_unk - _PERCENT_EPS
        count = int(keep.sum())
        tried.append((per_unk, rad_m))
        counts.append(count)
        too_few = count < params.min_pts or (relax_when_empty and count == 0 and len(keep) > 0)
        if count > params.max_pts and per_unk > 0:
            rad_m += params.rad_step_m
        elif too_few and per_unk > 0:
            per_unk = max(per_unk - params.per_unk_step, 0.0)
        else:
            break
    # The last round's values: when the rounds run out, a pending change was never applied.
    return FrontierSelection(keep, tried[-1][0], tried[-1][1], tuple(tried), tuple(counts))


def manage_frontiers(
    grid: OccupancyGrid,
    xy_m: np.ndarray,
    params: ManagementParameters = PAPER_MANAGEMENT,
    relax_when_empty: bool = True,
) -> FrontierSelection:
    """Frontier management of the points ``xy_m`` (K, 2) [m] on the merged map ``grid``:
    ``adapt_filter`` with the unknown percentage of the map. Arguments as ``adapt_filter``."""
    xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    return adapt_filter(lambda r: unknown_percent(grid, xy_m, r), params, relax_when_empty)


# ----------------------------------------------------------------------------- spread policy
def spread_constant(rewards: np.ndarray, num_assigned: int) -> float:
    """K = max reward / number of targets assigned (Ahmed et al. 2024, eq. 5).

    The max is over the finite rewards of this matrix. Choice (the paper's rewards are
    positive, it is silent otherwise): the absolute value of the max is taken, so k = K / d²
    always lowers rewards near assigned goals. 0.0 when nothing is assigned or no reward is
    finite.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    finite = rewards[np.isfinite(rewards)]
    if num_assigned <= 0 or finite.size == 0:
        return 0.0
    return abs(float(finite.max())) / num_assigned


def spread_update(
    reward_matrix: np.ndarray,
    assigned_xy_m: np.ndarray | Sequence,
    same_goal_m: float = SAME_GOAL_DISTANCE_M,
) -> np.ndarray:
    """The spread policy: R_new = R_old - Σ_g K / d_g² (Ahmed et al. 2024, eqs. 3-5).

    Args:
        reward_matrix: R, (K, 3) rows [reward, x [m], y [m]] (eq. 1); -inf rewards stay -inf.
        assigned_xy_m: (G, 2) [m] every goal assigned so far (all robots), G = the number of
            targets assigned in K = max reward / G.
        same_goal_m: a point closer than this [m] to an assigned goal gets -inf (the server
            never chooses a goal twice).

    Returns:
        (K, 3) a new matrix with the updated rewards and the same x, y.
    """
    R = np.array(reward_matrix, dtype=np.float64).reshape(-1, 3)
    goals = np.asarray(assigned_xy_m, dtype=np.float64).reshape(-1, 2)
    if len(goals) == 0 or len(R) == 0:
        return R
    K = spread_constant(R[:, 0], len(goals))
    d2 = ((R[:, None, 1:3] - goals[None]) ** 2).sum(axis=-1)  # (K, G)
    same = (d2 < same_goal_m**2).any(axis=1)
    with np.errstate(divide="ignore"):
        penalty = (K / np.where(same[:, None], 1.0, d2)).sum(axis=1)
    R[:, 0] = np.where(same, -np.inf, R[:, 0] - penalty)
    return R


# -------------------------------------------------------------------------- async serving
def serving_order(
    requesting: Iterable[int],
    waits: Mapping[int, int],
    goal_skip_wait: int = PAPER_MANAGEMENT.goal_skip_wait,
) -> list[int]:
    """The order in which the server answers this cycle's requests (Ahmed et al. 2024, III-B).

    Robots that have waited at least ``goal_skip_wait`` cycles come first, the longest-waiting
    first; then the others by priority (lower index first). Ties among the long waiters go to
    the lower index. Choice: "waited GOAL_SKIP_WAIT cycles" counts the cycles in which the robot
    asked and was not served (the paper: "the number of requests not related to each agent");
    the paper does not order several long waiters, the longest wait first is the fair order.

    Args:
        requesting: robot indices asking for a goal this cycle.
        waits: robot index -> cycles it has waited (missing: 0).
        goal_skip_wait: GOAL_SKIP_WAIT (>= 1; default ``PAPER_MANAGEMENT``'s).
    """
    robots = sorted(set(requesting))
    starved = sorted(
        (r for r in robots if waits.get(r, 0) >= goal_skip_wait),
        key=lambda r: (-waits.get(r, 0), r),
    )
    return starved + [r for r in robots if r not in starved]


def next_waits(
    requesting: Iterable[int], served: Iterable[int], waits: Mapping[int, int]
) -> dict[int, int]:
    """Wait counters after a cycle: a robot that asked and was not served waits one cycle more;
    a served robot, or one that did not ask, is not waiting (left out, i.e. 0)."""
    served = set(served)
    return {r: waits.get(r, 0) + 1 for r in sorted(set(requesting)) if r not in served}


def serve_cycle(
    requesting: Iterable[int],
    waits: Mapping[int, int],
    capacity: int = 1,
    goal_skip_wait: int = PAPER_MANAGEMENT.goal_skip_wait,
) -> tuple[list[int], dict[int, int]]:
    """One server cycle in which every robot served gets a goal: the first ``capacity`` robots
    of ``serving_order`` and the wait counters after the cycle."""
    requesting = list(requesting)
    served = serving_order(requesting, waits, goal_skip_wait)[:capacity]
    return served, next_waits(requesting, served, waits)
