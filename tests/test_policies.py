"""The coordinators: management, spread and serving order by hand, the registry, every method on
a short episode, and the paper's behaviours (spread, no starvation) in real envs."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import yaml

import acslam_env
import policies
from acslam_env import ConfigError
from acslam_env.frontiers.columns import CandidateColumn
from acslam_env.server import Server
from acslam_env.world import FREE, UNKNOWN, OccupancyGrid
from policies.management import (
    PAPER_MANAGEMENT,
    ManagementParameters,
    adapt_filter,
    filter_points,
    manage_frontiers,
    next_waits,
    serve_cycle,
    serving_order,
    spread_constant,
    spread_update,
    unknown_percent,
)
from policies.nearest import nearest_candidate

SHORT = {"map": "small", "num_robots": 2, "max_time_s": 60.0}
needs_reward = pytest.mark.skipif(
    not hasattr(Server, "reward_matrix"), reason="server.reward_matrix is not there yet"
)


# ------------------------------------------------------------------ PER_UNK / RAD filter
def unknown_grid(shape=(40, 40), resolution_m=0.5) -> np.ndarray:
    return np.full(shape, UNKNOWN, dtype=np.int8)


def centre(rc, resolution_m=0.5):
    return [(rc[1] + 0.5) * resolution_m, (rc[0] + 0.5) * resolution_m]


# At 0.5 m cells, RAD 1.0 m is the 13 cells with dr² + dc² <= 4; RAD 1.25 m the 21 with <= 6.25.
DISC_1_0 = [(dr, dc) for dr in range(-2, 3) for dc in range(-2, 3) if dr * dr + dc * dc <= 4]
RING_5 = [(dr, dc) for dr in range(-3, 4) for dc in range(-3, 4) if dr * dr + dc * dc == 5]


def free_around(cells, rc, offsets):
    for dr, dc in offsets:
        cells[rc[0] + dr, rc[1] + dc] = FREE


def test_disc_sizes_the_hand_values_rely_on():
    assert len(DISC_1_0) == 13 and len(RING_5) == 8
    grid = OccupancyGrid(unknown_grid(), 0.5)
    cells = grid.cells.copy()
    free_around(cells, (10, 10), DISC_1_0)
    grid = OccupancyGrid(cells, 0.5)
    # Every cell of the 13-cell disc is free; the 21-cell disc adds the 8 unknown ring cells.
    np.testing.assert_allclose(unknown_percent(grid, [centre((10, 10))], 1.0), [0.0])
    np.testing.assert_allclose(unknown_percent(grid, [centre((10, 10))], 1.25), [800 / 21])


def test_a_point_70_percent_unknown_is_kept_one_50_percent_dropped():
    cells = unknown_grid()
    p, q = (5, 5), (5, 14)
    free_around(cells, p, [(0, 1), (0, 2), (1, 1), (-1, 1)])  # 4 free: 9/13 = 69.2 % unknown
    free_around(cells, q, [(0, 1), (0, 2), (1, 0), (1, 1), (-1, 1), (-1, 0)])  # 7/13 = 53.8 %
    grid = OccupancyGrid(cells, 0.5)
    xy = [centre(p), centre(q)]
    np.testing.assert_allclose(unknown_percent(grid, xy, 1.0), [900 / 13, 700 / 13])
    np.testing.assert_array_equal(filter_points(grid, xy, 60.0, 1.0), [True, False])
    np.testing.assert_array_equal(filter_points(grid, xy, 50.0, 1.0), [True, True])


def test_exactly_per_unk_is_kept():
    cells = np.full((9, 9), UNKNOWN, dtype=np.int8)
    cells[4, 5] = cells[5, 4] = FREE  # 1 m cells, RAD 1 m: 5 cells, 3 unknown = 60 % exactly
    grid = OccupancyGrid(cells, 1.0)
    np.testing.assert_allclose(unknown_percent(grid, [[4.5, 4.5]], 1.0), [60.0])
    assert filter_points(grid, [[4.5, 4.5]], 60.0, 1.0).tolist() == [True]
    assert filter_points(grid, [[4.5, 4.5]], 60.1, 1.0).tolist() == [False]


def test_fewer_than_min_pts_lowers_per_unk_by_10():
    cells = unknown_grid()
    points = [(5, 5), (5, 14), (5, 23), (5, 32)]
    free_around(cells, points[0], DISC_1_0[:4])  # 9/13 = 69 % unknown
    free_around(cells, points[1], DISC_1_0[:6])  # 7/13 = 54 %
    free_around(cells, points[2], DISC_1_0[:7])  # 6/13 = 46 %
    free_around(cells, points[3], DISC_1_0)  # 0 %
    grid = OccupancyGrid(cells, 0.5)
    xy = [centre(p) for p in points]
    sel = manage_frontiers(
        grid, xy, ManagementParameters(per_unk=60, rad_m=1.0, min_pts=3, max_pts=10)
    )
    assert sel.tried == ((60.0, 1.0), (50.0, 1.0), (40.0, 1.0))
    assert sel.counts == (1, 2, 3)
    assert sel.keep.tolist() == [True, True, True, False]
    assert (sel.per_unk, sel.rad_m, sel.rounds) == (40.0, 1.0, 3)


def test_more_than_max_pts_raises_rad_by_a_quarter_metre():
    cells = unknown_grid()
    far = [(4 + 8 * (i // 4), 4 + 8 * (i % 4)) for i in range(10)]  # unknown all round: 100 %
    special = (36, 36)
    # One free cell at dr²+dc² = 4 (inside RAD 1.0) and the 8 at 5 (inside RAD 1.25 only):
    # RAD 1.0: 12/13 = 92 % unknown, kept; RAD 1.25: 12/21 = 57 %, dropped at 60 %.
    free_around(cells, special, [(2, 0), *RING_5])
    grid = OccupancyGrid(cells, 0.5)
    xy = [centre(p) for p in [*far, special]]
    np.testing.assert_allclose(unknown_percent(grid, xy[-1:], 1.0), [1200 / 13])
    np.testing.assert_allclose(unknown_percent(grid, xy[-1:], 1.25), [1200 / 21])
    sel = manage_frontiers(grid, xy)  # the paper's 60 %, 1 m, 0, 10
    assert sel.tried == ((60.0, 1.0), (60.0, 1.25))
    assert sel.counts == (11, 10)
    assert sel.keep.tolist() == [True] * 10 + [False]


def scripted(table):
    """percent_at for adapt_filter from a {RAD: percentages} table."""
    return lambda rad: np.asarray(table[rad], dtype=float)


def test_rad_then_per_unk_sequence_when_the_larger_circle_empties_the_list():
    table = {1.0: [100.0] * 12, 1.25: [55.0] * 5 + [45.0] * 7}
    sel = adapt_filter(scripted(table))
    assert sel.tried == ((60.0, 1.0), (60.0, 1.25), (50.0, 1.25))
    assert sel.counts == (12, 0, 5)
    assert sel.keep.tolist() == [True] * 5 + [False] * 7
    # As written (MIN_PTS = 0, "fewer than" never fires) the empty list stands.
    literal = adapt_filter(scripted(table), relax_when_empty=False)
    assert literal.tried == ((60.0, 1.0), (60.0, 1.25)) and literal.counts == (12, 0)


def test_adaptation_always_ends():
    # Always more than MAX_PTS: RAD grows each round until the bound on the rounds.
    sel = adapt_filter(lambda rad: np.full(12, 100.0), ManagementParameters(max_rounds=6))
    assert sel.tried == tuple((60.0, 1.0 + 0.25 * i) for i in range(6))
    assert sel.keep.all()
    # Never MIN_PTS points: PER_UNK goes down to 0 (where every point passes) and stops.
    sel = adapt_filter(lambda rad: np.zeros(3), ManagementParameters(min_pts=5, max_pts=10))
    assert [p for p, _ in sel.tried] == [60.0, 50.0, 40.0, 30.0, 20.0, 10.0, 0.0]
    assert sel.keep.all() and sel.per_unk == 0.0
    # No points at all: one round.
    sel = adapt_filter(lambda rad: np.zeros(0))
    assert sel.tried == ((60.0, 1.0),) and sel.keep.size == 0
    # Empty at PER_UNK 0 cannot happen with points; an empty list is relaxed down to it.
    sel = adapt_filter(lambda rad: np.full(4, 5.0))
    assert [p for p, _ in sel.tried][-1] == 0.0 and sel.keep.all()
    with pytest.raises(ValueError, match="max_rounds"):  # a ConfigError
        adapt_filter(lambda rad: np.zeros(1), ManagementParameters(max_rounds=0))


# ----------------------------------------------------------------------------- spread policy
def test_spread_update_by_hand():
    R = np.array([[10.0, 0.0, 0.0], [8.0, 3.0, 0.0], [6.0, 0.0, 4.0]])
    goal = [[1.0, 0.0]]
    # K = 10 / 1; d = 1, 2, sqrt(17): R_new = 10 - 10, 8 - 10/4, 6 - 10/17.
    assert spread_constant(R[:, 0], 1) == 10.0
    new = spread_update(R, goal)
    np.testing.assert_allclose(new[:, 0], [0.0, 5.5, 6.0 - 10.0 / 17.0])
    np.testing.assert_array_equal(new[:, 1:], R[:, 1:])
    assert int(np.argmax(new[:, 0])) == 1  # the spread moves the choice from 0 to 1
    np.testing.assert_array_equal(R[:, 0], [10.0, 8.0, 6.0])  # the input is left alone
    # Two goals: K = 10 / 2; the second goal is point 2 itself, which becomes -inf.
    new = spread_update(R, [[1.0, 0.0], [0.0, 4.0]])
    np.testing.assert_allclose(new[:2, 0], [10 - 5 / 1 - 5 / 16, 8 - 5 / 4 - 5 / 25])
    assert new[2, 0] == -np.inf


def test_spread_keeps_unreachable_points_and_handles_no_goals():
    R = np.array([[-np.inf, 0.0, 0.0], [4.0, 2.0, 0.0]])
    np.testing.assert_array_equal(spread_update(R, np.empty((0, 2))), R)
    new = spread_update(R, [[0.0, 0.0]])
    assert new[0, 0] == -np.inf
    np.testing.assert_allclose(new[1, 0], 4.0 - 4.0 / 4.0)  # K from the finite max, 4
    assert spread_constant(np.array([-np.inf]), 1) == 0.0
    assert spread_constant(np.array([3.0]), 0) == 0.0
    assert spread_constant(np.array([-2.0, -6.0]), 2) == 1.0  # |max| / 2: still a penalty


def test_a_point_equal_to_an_assigned_goal_is_minus_inf():
    R = np.array([[5.0, 1.5, 2.5], [5.0, 1.5 + 2e-6, 2.5]])
    new = spread_update(R, [[1.5, 2.5]])
    assert new[0, 0] == -np.inf and np.isfinite(new[1, 0])


# ----------------------------------------------------------------------- async serving order
def test_serving_order_priorities_and_long_waiters():
    assert serving_order([2, 0, 1], {}) == [0, 1, 2]
    assert serving_order([0, 1, 2], {2: 4}) == [0, 1, 2]  # 4 < GOAL_SKIP_WAIT
    assert serving_order([0, 1, 2], {2: 5}) == [2, 0, 1]
    assert serving_order([0, 1, 2], {1: 5, 2: 7}) == [2, 1, 0]  # longest wait first
    assert serving_order([0, 1, 2], {1: 6, 2: 6}) == [1, 2, 0]  # then priority
    assert next_waits([0, 1, 2], [0], {1: 3, 2: 0, 3: 9}) == {1: 4, 2: 1}


def run_script(requests, goal_skip_wait=5, capacity=1):
    waits, served = {}, []
    for asking in requests:
        got, waits = serve_cycle(asking, waits, capacity, goal_skip_wait)
        served.append(got)
    return served


def test_robot_2_is_served_after_goal_skip_wait_cycles_against_higher_priorities():
    # Robots 0 and 1 take turns asking (each goes busy once served), robot 2 asks every cycle:
    # by priority alone robot 2 never gets the server.
    requests = [[c % 2, 2] for c in range(12)]
    served = run_script(requests)
    assert served[:6] == [[0], [1], [0], [1], [0], [2]]  # waited 5 cycles, served on the 6th
    assert run_script(requests, goal_skip_wait=1000) == [[c % 2] for c in range(12)]


def test_every_robot_asking_every_cycle_is_served_within_the_bound():
    served = [s[0] for s in run_script([[0, 1, 2]] * 40)]
    # Robots 1 and 2 both reach 5 waits at cycle 6: robot 1 first (priority), robot 2 next.
    assert served[:8] == [0, 0, 0, 0, 0, 1, 2, 0]
    longest = {r: 0 for r in range(3)}
    waiting = {r: 0 for r in range(3)}
    for s in served:
        for r in range(3):
            waiting[r] = 0 if r == s else waiting[r] + 1
            longest[r] = max(longest[r], waiting[r])
    assert longest[2] <= 5 + 1  # GOAL_SKIP_WAIT plus the one tied robot ahead of it
    assert all(r in served[i : i + 7] for r in range(3) for i in range(0, 33))


# ------------------------------------------------------------------------------- registry
def test_available_and_make():
    assert policies.available() == (
        "acslam",
        "explore_lite",
        "frontier",
        "hungarian",
        "mags",
        "nearest",
        "random",
        "rl",
        "utility",
    )
    assert policies.scripted() == (
        "acslam",
        "explore_lite",
        "frontier",
        "hungarian",
        "mags",
        "nearest",
        "random",
        "utility",
    )
    with pytest.raises(ConfigError, match="'path'"):
        policies.make("rl")  # a trained model needs its file
    for name in policies.scripted():
        coordinator = policies.make(name)
        assert isinstance(coordinator, policies.Coordinator)
        assert isinstance(coordinator, policies.CoordinatorProtocol)
        assert coordinator.name == name
    acslam = policies.make("acslam")
    assert (
        acslam.per_unk,
        acslam.rad_m,
        acslam.min_pts,
        acslam.max_pts,
        acslam.goal_skip_wait,
    ) == (60.0, 1.0, 0, 10, 5)
    assert policies.make("acslam", per_unk=50, max_pts=4).max_pts == 4


def test_management_parameters_are_the_papers_and_checked_in_one_place():
    import dataclasses
    import inspect

    from evaluate import paper_numbers as usage

    # Ahmed et al. 2024, IV-A and III-A; GOAL_SKIP_WAIT and the bound on rounds are ours.
    assert dataclasses.astuple(PAPER_MANAGEMENT) == (60.0, 1.0, 0, 10, 0.25, 10.0, 5, 20)
    assert ManagementParameters() == PAPER_MANAGEMENT
    with pytest.raises(dataclasses.FrozenInstanceError):
        PAPER_MANAGEMENT.per_unk = 50.0
    p = ManagementParameters(per_unk=np.int64(50), min_pts=np.int32(2), max_pts=4)
    assert (type(p.per_unk), type(p.min_pts), p.per_unk) == (float, int, 50.0)
    for bad, words in [
        ({"per_unk": 101}, ["per_unk", "[0.0, 100.0]"]),
        ({"rad_m": 0.0}, ["rad_m"]),
        ({"min_pts": 1.5}, ["min_pts", "integer"]),
        ({"min_pts": 3, "max_pts": 2}, ["max_pts", "[3, inf]"]),
        ({"per_unk_step": 0.0}, ["per_unk_step"]),
        ({"rad_step_m": float("nan")}, ["rad_step_m", "finite"]),
        ({"goal_skip_wait": 0}, ["goal_skip_wait"]),
        ({"max_rounds": True}, ["max_rounds", "integer"]),
    ]:
        with pytest.raises(ConfigError) as err:
            ManagementParameters(**bad)
        assert all(w in str(err.value) for w in words), str(err.value)
    # Every default of the coordinator and of the functions is the dataclass's.
    acslam = policies.make("acslam")
    assert acslam.management == PAPER_MANAGEMENT
    fields = {f.name for f in dataclasses.fields(ManagementParameters)}
    for fn in (policies.ACSlamCoordinator.__init__, serving_order, serve_cycle):
        defaults = {
            name: q.default
            for name, q in inspect.signature(fn).parameters.items()
            if name in fields
        }
        assert defaults, fn
        assert defaults == {name: getattr(PAPER_MANAGEMENT, name) for name in defaults}, fn
    for fn in (adapt_filter, manage_frontiers):  # they take the dataclass itself
        parameters = inspect.signature(fn).parameters
        assert parameters["params"].default is PAPER_MANAGEMENT and not fields & set(parameters)
    # The report's Table I / II levels start there too.
    levels = inspect.signature(usage.per_unk_usage).parameters
    assert (levels["start"].default, levels["step"].default) == (
        PAPER_MANAGEMENT.per_unk,
        PAPER_MANAGEMENT.per_unk_step,
    )
    levels = inspect.signature(usage.rad_usage).parameters
    assert (levels["start_m"].default, levels["step_m"].default) == (
        PAPER_MANAGEMENT.rad_m,
        PAPER_MANAGEMENT.rad_step_m,
    )


def test_unknown_name_or_parameter_lists_the_valid_ones():
    with pytest.raises(ConfigError) as err:
        policies.make("acslm")
    assert isinstance(err.value, ValueError)
    assert all(name in str(err.value) for name in policies.available())
    assert "'acslam'" in str(err.value)  # did-you-mean
    with pytest.raises(ConfigError) as err:
        policies.make("acslam", perunk=50)
    assert "perunk" in str(err.value)
    assert all(
        p in str(err.value) for p in ("per_unk", "rad_m", "min_pts", "max_pts", "goal_skip_wait")
    )
    with pytest.raises(ConfigError, match="parameters: none"):
        policies.make("frontier", beta=1.0)


@pytest.mark.parametrize(
    ("name", "params", "words"),
    [
        ("acslam", {"per_unk": 150}, ["per_unk", "[0.0, 100.0]"]),
        ("acslam", {"min_pts": 5, "max_pts": 2}, ["max_pts"]),
        ("acslam", {"goal_skip_wait": 0}, ["goal_skip_wait"]),
        ("acslam", {"on_empty": "skip"}, ["on_empty", "relax", "unfiltered", "wait"]),
        ("acslam", {"reward_variant": "gain"}, ["reward_variant", "placed", "entropy"]),
        ("mags", {"reward_variant": "gain"}, ["reward_variant", "placed", "entropy"]),
        ("utility", {"beta": -1.0}, ["beta"]),
        ("hungarian", {"alpha": float("nan")}, ["alpha"]),
        ("random", {"seed": 1.5}, ["seed", "integer"]),
    ],
)
def test_bad_parameter_values_name_the_parameter(name, params, words):
    with pytest.raises(ConfigError) as err:
        policies.make(name, **params)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_act_before_reset_says_so():
    with pytest.raises(policies.NotResetError, match="reset"):
        policies.make("frontier").act({}, {})


# --------------------------------------------------- decisions by hand on a scripted state
class FakeServer:
    """The services a coordinator calls, with rewards given by hand."""

    def __init__(self, rewards, own, grid):
        self.rewards, self.own, self.grid = rewards, own, grid
        self.evaluated = []

    def own_candidates(self, agent):
        return np.asarray(self.own[agent])

    def merged_map(self):
        return self.grid

    def apply_merge_timeout(self, agent, rows):
        return np.asarray(rows)  # never times out

    def reward_matrix(self, agent, xy_m, variant="placed"):
        xy = np.asarray(xy_m).reshape(-1, 2)
        self.evaluated.append((agent, len(xy)))
        table = self.rewards[agent]
        r = [table[tuple(np.round(p, 6))] for p in xy]
        return np.column_stack([r, xy])


class FakeEnv:
    """What coordinators read from the env: config, agents, candidate table and server."""

    def __init__(self, xy, coordination="sync", robots=2, rewards=None, own=None, capacity=1):
        self.config = SimpleNamespace(
            coordination=coordination,
            num_robots=robots,
            server_capacity=capacity,
            lidar_range_m=8.0,
        )
        self.possible_agents = [f"robot_{i}" for i in range(robots)]
        self.decision = SimpleNamespace(candidates=SimpleNamespace(xy_m=np.asarray(xy, float)))
        own = own or {a: list(range(len(xy))) for a in self.possible_agents}
        grid = OccupancyGrid(np.full((10, 10), UNKNOWN, dtype=np.int8), 1.0)  # all unknown
        self.server = FakeServer(rewards or {}, own, grid)

    @property
    def unwrapped(self):
        return self

    def agent_index(self, agent):
        return self.possible_agents.index(agent)


def fake_obs(paths, unknown=None, idle=True, k_max=6):
    """One agent's observation: ``paths`` [m] per candidate (None: unreachable)."""
    table = np.zeros((k_max, 8), np.float32)
    mask = np.zeros(k_max + 1, np.int8)
    mask[-1] = 1
    for k, length in enumerate(paths):
        table[k, CandidateColumn.VALID] = 1.0
        table[k, CandidateColumn.PATH_M] = -1.0 if length is None or not idle else length
        table[k, CandidateColumn.UNKNOWN] = 0.0 if unknown is None else unknown[k]
        mask[k] = int(idle and length is not None)
    own = np.array([float(idle), 0, 0, 1, 0, 0, 0, 0], np.float32)
    return {"candidates": table, "self": own, "action_mask": mask}


def test_utility_reduction_by_hand():
    xy = [[0.0, 0.0], [4.0, 0.0], [20.0, 0.0]]
    obs = {a: fake_obs([2.0, 3.0, 9.0]) for a in ("robot_0", "robot_1")}
    env = FakeEnv(xy)
    coordinator = policies.make("utility")  # β = 1, U scaled by the 8 m lidar range
    coordinator.reset(env)
    # robot_0: 8 - 2, 8 - 3, 8 - 9 -> 0. robot_1: U = 0, 1 - (1 - 4/8), 1 -> 0 - 2, 4 - 3, -1.
    assert coordinator.act(obs, {}) == {"robot_0": 0, "robot_1": 1}
    coordinator = policies.make("utility", beta=0.1)
    coordinator.reset(env)
    # robot_1: 0 - 0.2, 4 - 0.3, 8 - 0.9 -> 2.
    assert coordinator.act(obs, {}) == {"robot_0": 0, "robot_1": 2}


def test_utility_counts_the_goals_of_travelling_robots():
    xy = [[0.0, 0.0], [4.0, 0.0], [20.0, 0.0]]
    env = FakeEnv(xy, coordination="async")
    coordinator = policies.make("utility")
    coordinator.reset(env)
    first = {"robot_0": fake_obs([2.0, 3.0, 9.0]), "robot_1": fake_obs([2.0, 3.0, 9.0])}
    assert coordinator.act(first, {}) == {"robot_0": 0, "robot_1": 6}  # capacity 1
    later = {"robot_0": fake_obs([2.0, 3.0, 9.0], idle=False), "robot_1": fake_obs([2.0, 3.0, 9.0])}
    assert coordinator.act(later, {}) == {"robot_0": 6, "robot_1": 1}


def test_hungarian_is_optimal_where_greedy_is_not():
    xy = [[0.0, 0.0], [5.0, 0.0]]
    obs = {"robot_0": fake_obs([1.0, 2.0]), "robot_1": fake_obs([1.5, 10.0])}
    coordinator = policies.make("hungarian", alpha=0.0)
    coordinator.reset(FakeEnv(xy))
    assert coordinator.act(obs, {}) == {"robot_0": 1, "robot_1": 0}  # 2 + 1.5 < 1 + 10
    # Information gain, cost = path - 1 · 8 m · unknown: C's 0.5 makes it 4 m cheaper, so
    # robot_1 goes there instead of B: (1 + -1) < (1 + 2.2) < (1.5 + -1).
    xy = [[0.0, 0.0], [5.0, 0.0], [9.0, 0.0]]
    obs = {
        "robot_0": fake_obs([1.0, 2.0, 3.0], [0.0, 0.0, 0.5]),
        "robot_1": fake_obs([1.5, 2.2, 3.0], [0.0, 0.0, 0.5]),
    }
    for alpha, expected in (
        (0.0, {"robot_0": 0, "robot_1": 1}),
        (1.0, {"robot_0": 0, "robot_1": 2}),
    ):
        coordinator = policies.make("hungarian", alpha=alpha)
        coordinator.reset(FakeEnv(xy))
        assert coordinator.act(obs, {}) == expected


def test_hungarian_turns_a_masked_pair_into_wait():
    xy = [[0.0, 0.0], [5.0, 0.0]]
    obs = {"robot_0": fake_obs([1.0, None]), "robot_1": fake_obs([0.5, None])}
    coordinator = policies.make("hungarian")
    coordinator.reset(FakeEnv(xy))
    assert coordinator.act(obs, {}) == {"robot_0": 6, "robot_1": 0}


def test_frontier_takes_the_nearest_of_its_own_frontiers():
    xy = [[0.0, 0.0], [5.0, 0.0], [9.0, 0.0]]
    env = FakeEnv(xy, own={"robot_0": [1, 2], "robot_1": [0, 2]})
    obs = {"robot_0": fake_obs([1.0, 4.0, 3.0]), "robot_1": fake_obs([1.0, 4.0, None])}
    coordinator = policies.make("frontier")
    coordinator.reset(env)
    assert coordinator.act(obs, {}) == {"robot_0": 2, "robot_1": 0}


def test_nearest_takes_the_nearest_of_the_merged_table_and_evaluates_nothing():
    # The same decision as frontier's above: robot_0's nearest candidate, 0, is not on its own
    # map; nearest takes it (both robots do: no coordination) where frontier takes 2.
    xy = [[0.0, 0.0], [5.0, 0.0], [9.0, 0.0]]
    env = FakeEnv(xy, robots=3)
    obs = {
        "robot_0": fake_obs([1.0, 4.0, 3.0]),
        "robot_1": fake_obs([1.0, 4.0, None]),
        "robot_2": fake_obs([None, None, None]),
    }
    coordinator = policies.make("nearest")
    coordinator.reset(env)
    assert coordinator.act(obs, {}) == {"robot_0": 0, "robot_1": 0, "robot_2": 6}
    assert env.server.evaluated == []
    assert [nearest_candidate(o) for o in obs.values()] == [0, 0, 6]
    # Async, capacity 1: the first robot by priority is served, the others WAIT; a busy one
    # WAITs.
    env = FakeEnv(xy, coordination="async", robots=3)
    coordinator.reset(env)
    obs = {
        "robot_0": fake_obs([1.0, 4.0, 3.0], idle=False),
        "robot_1": fake_obs([5.0, 4.0, 6.0]),
        "robot_2": fake_obs([1.0, 4.0, 3.0]),
    }
    assert coordinator.act(obs, {}) == {"robot_0": 6, "robot_1": 1, "robot_2": 6}


def test_mags_takes_the_best_own_reward_and_ignores_the_others():
    xy = [[0.0, 0.0], [1.0, 0.0], [9.0, 0.0]]
    rewards = {
        a: {(0.0, 0.0): 10.0, (1.0, 0.0): 9.0, (9.0, 0.0): 5.0} for a in ("robot_0", "robot_1")
    }
    env = FakeEnv(xy, rewards=rewards, own={"robot_0": [0, 1, 2], "robot_1": [0, 1]})
    obs = {a: fake_obs([1.0, 1.0, 8.0]) for a in ("robot_0", "robot_1")}
    coordinator = policies.make("mags")
    coordinator.reset(env)
    assert coordinator.act(obs, {}) == {"robot_0": 0, "robot_1": 0}  # both pick the same
    assert env.server.evaluated == [("robot_0", 3), ("robot_1", 2)]


def test_mags_as_the_paper_ran_it_scores_the_merged_list():
    xy = [[0.0, 0.0], [1.0, 0.0], [9.0, 0.0]]
    rewards = {
        a: {(0.0, 0.0): 10.0, (1.0, 0.0): 9.0, (9.0, 0.0): 12.0} for a in ("robot_0", "robot_1")
    }
    env = FakeEnv(xy, rewards=rewards, own={"robot_0": [0, 1], "robot_1": [0, 1]})
    obs = {"robot_0": fake_obs([1.0, 1.0, 8.0]), "robot_1": fake_obs([1.0, 1.0, None])}
    coordinator = policies.make("mags", candidates="merged")
    coordinator.reset(env)
    # robot_0 scores all three (its own list has only 0 and 1): point 2's 12 wins; robot_1
    # cannot reach point 2 and takes point 0 (10), the same as no spread would give.
    assert coordinator.act(obs, {}) == {"robot_0": 2, "robot_1": 0}
    assert env.server.evaluated == [("robot_0", 3), ("robot_1", 2)]
    with pytest.raises(ConfigError, match="own, merged"):
        policies.make("mags", candidates="all")


def test_acslam_sync_spreads_the_second_robot_by_hand():
    xy = [[0.0, 0.0], [1.0, 0.0], [0.0, 4.0]]
    rewards = {
        a: {(0.0, 0.0): 10.0, (1.0, 0.0): 8.0, (0.0, 4.0): 7.5} for a in ("robot_0", "robot_1")
    }
    env = FakeEnv(xy, rewards=rewards)
    obs = {a: fake_obs([1.0, 1.0, 4.0]) for a in ("robot_0", "robot_1")}
    coordinator = policies.make("acslam")
    coordinator.reset(env)
    # robot_0: no goal yet, the best is 0 (10). robot_1: point 0 is robot_0's goal (left out);
    # K = 8 / 1: point 1 at d = 1 -> 8 - 8 = 0; point 2 at d = 4 -> 7.5 - 8/16 = 7: point 2.
    assert coordinator.act(obs, {}) == {"robot_0": 0, "robot_1": 2}
    assert env.server.evaluated == [("robot_0", 3), ("robot_1", 2)]
    first, second = coordinator.decisions
    assert (first["points_before"], first["points_after"], first["per_unk"], first["rad_m"]) == (
        3,
        3,
        60.0,
        1.0,
    )
    assert second["already_assigned"] == 1 and second["points_after"] == 2
    mags = policies.make("mags")
    mags.reset(FakeEnv(xy, rewards=rewards))
    assert mags.act(obs, {}) == {"robot_0": 0, "robot_1": 0}


def test_acslam_async_serves_one_robot_per_cycle_with_goal_skip_wait():
    xy = [[float(3 * k), 0.0] for k in range(30)]
    rewards = {f"robot_{i}": {(float(3 * k), 0.0): 100.0 - k for k in range(30)} for i in range(3)}
    env = FakeEnv(xy, coordination="async", robots=3, rewards=rewards)
    coordinator = policies.make("acslam", goal_skip_wait=2, max_pts=40)
    coordinator.reset(env)
    obs = {a: fake_obs([1.0] * 30, k_max=30) for a in env.possible_agents}
    served = []
    for _ in range(6):
        actions = coordinator.act(obs, {})
        goals = [a for a, k in actions.items() if k != 30]
        assert len(goals) == 1
        served.append(goals[0])
    assert served == ["robot_0", "robot_0", "robot_1", "robot_2", "robot_0", "robot_1"]
    # Every goal is a new point: the server never chooses one twice.
    goals = [tuple(g) for g in coordinator.assigned_goals_xy_m]
    assert len(set(goals)) == len(goals) == 6


def test_random_uses_its_own_seeded_generator():
    xy = [[float(k), 0.0] for k in range(6)]
    obs = {"robot_0": fake_obs([1.0] * 6), "robot_1": fake_obs([1.0] * 6)}
    state = np.random.get_state()[1].copy()

    def draws(seed):
        coordinator = policies.make("random", seed=seed)
        coordinator.reset(FakeEnv(xy))
        return [tuple(coordinator.act(obs, {}).values()) for _ in range(10)]

    assert draws(3) == draws(3)
    assert draws(3) != draws(4)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # global state untouched


# ------------------------------------------------------------------- every method, real env
def run_episode(coordinator, **settings):
    env = acslam_env.parallel_env(**settings)
    obs, infos = env.reset(seed=0)
    coordinator.reset(env)
    goals = 0
    while env.agents:
        actions = coordinator.act(obs, infos)
        assert set(actions) == set(env.agents)
        for agent, action in actions.items():
            assert obs[agent]["action_mask"][action] == 1, (agent, action)
            if not obs[agent]["self"][0]:
                assert action == env.wait_action
        chosen = {a for a, k in actions.items() if k != env.wait_action}
        if settings.get("coordination") == "async":
            assert len(chosen) <= env.config.server_capacity
        obs, _, _, _, infos = env.step(actions)
        for agent in infos:
            kinds = [e["kind"] for e in infos[agent]["events"]]
            assert "deferred" not in kinds and "invalid_action" not in kinds
            assert ("goal_assigned" in kinds) == (agent in chosen)
        goals += len(chosen)
    return env, goals


@pytest.mark.parametrize("coordination", ["sync", "async"])
@pytest.mark.parametrize("name", policies.scripted())
def test_every_coordinator_runs_an_episode_with_allowed_actions(name, coordination):
    if name in ("acslam", "mags") and not hasattr(Server, "reward_matrix"):
        pytest.skip("server.reward_matrix is not there yet")
    coordinator = policies.make(name)
    env, goals = run_episode(coordinator, coordination=coordination, **SHORT)
    assert goals >= 2
    if name == "acslam":
        assert coordinator.decisions
        for d in coordinator.decisions:
            assert 0 <= d["points_after"] <= d["points_before"]
            assert d["tried"][0] == (60.0, 1.0) and (d["per_unk"], d["rad_m"]) == d["tried"][-1]
        assert env.unwrapped.server.points_evaluated == sum(
            d["points_after"] for d in coordinator.decisions
        )


# ------------------------------------------------------------------------ paper behaviours
def write_map(directory, size_m, free_boxes, resolution_m=0.05):
    """A map_server yaml + pgm: everything occupied except the free boxes (x0, y0, x1, y1) [m]."""
    w, h = round(size_m[0] / resolution_m), round(size_m[1] / resolution_m)
    image = np.zeros((h, w), np.uint8)
    for x0, y0, x1, y1 in free_boxes:
        c0, c1 = round(x0 / resolution_m), round(x1 / resolution_m)
        r0, r1 = round(y0 / resolution_m), round(y1 / resolution_m)
        image[h - r1 : h - r0, c0:c1] = 254  # image row 0 is the top
    cv2.imwrite(str(directory / "corridor.pgm"), image)
    (directory / "corridor.yaml").write_text(
        yaml.safe_dump(
            {
                "image": "corridor.pgm",
                "resolution": resolution_m,
                "origin": [0.0, 0.0, 0.0],
                "negate": 0,
                "occupied_thresh": 0.65,
                "free_thresh": 0.196,
            }
        )
    )
    return str(directory / "corridor.yaml")


START_X_M = 5.0


@pytest.fixture
def corridor(tmp_path):
    """Two robots side by side in a corridor closed at x = 0.5 m; it turns up at its left end
    (a frontier cluster round the corner, ~4 m away) and runs on to the right past the lidar's
    8 m (a cluster ~6 m away). Perfect localization and noiseless lidar: the first decision is
    the same in every run."""
    path = write_map(tmp_path, (24.0, 8.0), [(0.5, 4.0, 23.5, 5.4), (0.5, 5.4, 1.9, 7.5)])
    return {
        "map": path,
        "num_robots": 2,
        "slam": "perfect",
        "lidar_noise_std_m": 0.0,
        "start_poses": ((START_X_M, 4.4, 0.0), (START_X_M, 5.0, 0.0)),
        "max_time_s": 60.0,
    }


def first_goals(name, settings, coordination):
    env = acslam_env.parallel_env(coordination=coordination, **settings)
    obs, infos = env.reset(seed=0)
    coordinator = policies.make(name)
    coordinator.reset(env)
    goals = {}
    while len(goals) < 2 and env.agents:
        actions = coordinator.act(obs, infos)
        xy = env.decision.candidates.xy_m
        goals.update({a: xy[k] for a, k in actions.items() if k != env.wait_action})
        obs, _, _, _, infos = env.step(actions)
    sides = {a: "left" if g[0] < START_X_M else "right" for a, g in goals.items()}
    return sides, env


@needs_reward
@pytest.mark.parametrize("coordination", ["sync", "async"])
def test_acslam_spreads_robots_where_mags_sends_both_to_one_cluster(corridor, coordination):
    env = acslam_env.parallel_env(**corridor)
    env.reset(seed=0)
    xy = env.decision.candidates.xy_m
    assert (xy[:, 0] < START_X_M).any() and (xy[:, 0] > START_X_M).any()  # two clusters
    mags, _ = first_goals("mags", corridor, coordination)
    acslam, _ = first_goals("acslam", corridor, coordination)
    assert len(mags) == len(acslam) == 2
    assert mags["robot_0"] == mags["robot_1"], mags
    assert sorted(acslam.values()) == ["left", "right"], acslam


def test_spread_on_the_corridor_with_a_nearest_first_reward(corridor, monkeypatch):
    """The same situation with a reward that prefers the nearer points, so the coordination
    logic is checked whatever the D-optimality reward prefers."""

    def nearest_first(self, agent, xy_m, variant="placed"):
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        lengths = self.path_lengths_m(agent, xy)
        return np.column_stack([np.where(np.isfinite(lengths), 10 / (1 + lengths), -np.inf), xy])

    monkeypatch.setattr(Server, "reward_matrix", nearest_first, raising=False)
    mags, _ = first_goals("mags", corridor, "sync")
    acslam, _ = first_goals("acslam", corridor, "sync")
    assert mags == {"robot_0": "left", "robot_1": "left"}
    # The PER_UNK filter may keep another cluster for robot_0; the spread parts them anyway.
    assert sorted(acslam.values()) == ["left", "right"], acslam


@needs_reward
def test_a_starved_robot_is_served_within_goal_skip_wait_cycles():
    # Goals time out after 1 s, so robot_0 asks again at every server cycle and, by priority
    # alone, robot_1 would never be served while robot_0 has a point to go to.
    settings = {
        "map": "small",
        "num_robots": 2,
        "coordination": "async",
        "max_time_s": 25.0,
        "goal_timeout_s": 1.0,
        "blacklist_radius_m": 0.0,
    }

    def longest_wait(goal_skip_wait):
        env = acslam_env.parallel_env(**settings)
        obs, infos = env.reset(seed=0)
        coordinator = policies.make("acslam", goal_skip_wait=goal_skip_wait)
        coordinator.reset(env)
        waited = {a: 0 for a in env.possible_agents}
        longest = dict(waited)
        while env.agents:
            asking = [a for a in env.agents if obs[a]["self"][0]]
            obs, _, _, _, infos = env.step(coordinator.act(obs, infos))
            for agent in asking:
                served = any(e["kind"] == "goal_assigned" for e in infos[agent]["events"])
                waited[agent] = 0 if served else waited[agent] + 1
                longest[agent] = max(longest[agent], waited[agent])
        return longest

    # Served on the cycle after its GOAL_SKIP_WAIT-th wait (the paper's 5), every time.
    assert longest_wait(5)["robot_1"] == 5
    assert longest_wait(3)["robot_1"] == 3
    assert longest_wait(1000)["robot_1"] > 5  # the situation does starve robot_1
