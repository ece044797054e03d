"""The server's clock, with values worked out by hand: the fixed and per-point costs of a
request, one request at a time (async), a sync round costing the maximum over robots, the
merge-points timeout, the controller's overhead, and goal timers starting at the release."""

import numpy as np
import pytest

import acslam_env
from acslam_env.server import Server
from policies.nearest import nearest_candidate

# The ahmed2024 profile's costs: 6.7 s per request, 2.4 s per evaluated point.
PER_REQUEST_S, PER_POINT_S = 6.7, 2.4
COSTS = {"server_time_per_request_s": PER_REQUEST_S, "server_time_per_point_s": PER_POINT_S}


def make_env(num_robots=1, coordination="async", **settings):
    env = acslam_env.parallel_env(
        map="small", num_robots=num_robots, coordination=coordination, max_time_s=120.0, **settings
    )
    obs, _ = env.reset(seed=0)
    return env, obs


def points(server, n):
    """``n`` copies of the table's first candidate (a list of ``n`` points to evaluate)."""
    return np.repeat(server.merged_points()[:1], n, axis=0)


def wait(env):
    return env.unwrapped.wait_action


# ------------------------------------------------------------- fixed + per-point cost


def test_a_request_costs_the_fixed_time_plus_the_time_per_point():
    env, obs = make_env(**COSTS)
    server, robot = env.server, env.sim.robots[0]
    server.reward_matrix("robot_0", points(server, 3))
    # 6.7 + 3 · 2.4 = 13.9 s before the robot is released.
    assert server.busy_until_s == pytest.approx(13.9)
    env.step({"robot_0": nearest_candidate(obs["robot_0"])})
    assert robot.released_s == pytest.approx(13.9)
    assert robot.goal_started_s == pytest.approx(13.9)
    assert server.requests == 1 and server.points_evaluated == 3


def test_one_request_pays_the_fixed_cost_once_however_many_calls_it_makes():
    env, _ = make_env(**COSTS)
    server = env.server
    server.path_lengths_m("robot_0", points(server, 2))
    server.reward_matrix("robot_0", points(server, 3))
    # One request of 2 + 3 points: 6.7 + 5 · 2.4 = 18.7 s, not 2 · 6.7 + 12 = 25.4 s.
    assert server.busy_until_s == pytest.approx(18.7)


def test_a_coordinator_that_calls_no_service_pays_nothing():
    env, obs = make_env(**COSTS, controller_overhead_s=1.5)
    # As `frontier` does: no service called.
    env.step({"robot_0": nearest_candidate(obs["robot_0"])})
    assert env.server.requests == 0
    assert env.sim.robots[0].released_s == 0.0  # no server time, no controller overhead


# ---------------------------------------------------------------- one request at a time


def test_async_serves_one_request_at_a_time_and_a_waiting_robot_is_served_next():
    env, obs = make_env(num_robots=2, **COSTS)
    server, sim = env.server, env.sim
    server.reward_matrix("robot_0", points(server, 3))
    _, _, _, _, infos = env.step(
        {"robot_0": nearest_candidate(obs["robot_0"]), "robot_1": nearest_candidate(obs["robot_1"])}
    )
    # Capacity 1: robot_1's request of the same cycle is deferred; robot_0 leaves at 13.9 s.
    kinds = [e["kind"] for e in infos["robot_1"]["events"]]
    assert "deferred" in kinds
    assert sim.robots[0].released_s == pytest.approx(13.9)
    assert sim.robots[1].idle
    # robot_1 asks at every cycle, but the server is busy until 13.9 s: the next decision is
    # the first cycle after that, 14.0 s; its request then ends at 14.0 + 13.9 = 27.9 s.
    assert sim.time_s == pytest.approx(14.0)
    obs = env.unwrapped._observations()
    server.reward_matrix("robot_1", points(server, 3))
    assert server.busy_until_s == pytest.approx(27.9)
    env.step({a: (nearest_candidate(obs[a]) if a == "robot_1" else wait(env)) for a in env.agents})
    assert sim.robots[1].released_s == pytest.approx(27.9)
    assert sim.time_s >= 28.0 - 1e-9


def test_two_requests_at_one_async_decision_are_served_one_after_the_other():
    env, _ = make_env(num_robots=2, **COSTS)
    server = env.server
    server.reward_matrix("robot_0", points(server, 3))
    server.reward_matrix("robot_1", points(server, 5))
    # One at a time: 13.9 + (6.7 + 5 · 2.4) = 13.9 + 18.7 = 32.6 s.
    assert server.busy_until_s == pytest.approx(32.6)


# -------------------------------------------------------------------- sync round = max


def test_a_sync_round_costs_the_maximum_over_robots():
    env, obs = make_env(num_robots=2, coordination="sync", **COSTS)
    server, sim = env.server, env.sim
    server.reward_matrix("robot_0", points(server, 3))
    server.reward_matrix("robot_1", points(server, 5))
    # In parallel: max(6.7 + 3 · 2.4, 6.7 + 5 · 2.4) = max(13.9, 18.7) = 18.7 s, not 32.6 s.
    assert server.busy_until_s == pytest.approx(18.7)
    env.step({a: nearest_candidate(o) for a, o in obs.items()})
    assert [r.released_s for r in sim.robots] == pytest.approx([18.7, 18.7])
    assert server.requests == 2


# ---------------------------------------------------------------- merge-points timeout


def test_long_merge_requests_time_out_at_the_given_share_evenly():
    # share 0.85: the k-th long request times out when ceil(0.85 k) > ceil(0.85 (k - 1)):
    # k = 1..6 (ceil 1, 2, 3, 4, 5, 6) time out, k = 7 (ceil 5.95 = 6) does not, k = 8 does.
    env, _ = make_env(merge_timeout_share=0.85, merge_timeout_min_points=3)
    server = env.server
    rows = np.arange(3)
    outcomes = [len(server.apply_merge_timeout("robot_0", rows)) == 0 for _ in range(8)]
    assert outcomes == [True] * 6 + [False, True]
    # A short list (2 < 3 points) never times out and is not counted.
    assert len(server.apply_merge_timeout("robot_0", rows[:2])) == 2
    assert (server.merge_requests, server.long_merge_requests, server.merge_timeouts) == (9, 8, 7)
    # 0.8: four of every five.
    env, _ = make_env(merge_timeout_share=0.8, merge_timeout_min_points=3)
    outcomes = [len(env.server.apply_merge_timeout("robot_0", rows)) == 0 for _ in range(10)]
    assert outcomes == [True, True, True, True, False] * 2


def test_a_timed_out_merge_holds_the_server_for_the_timeout_and_the_robot_asks_again():
    env, obs = make_env(merge_timeout_share=0.5, merge_timeout_min_points=1, **COSTS)
    server, sim = env.server, env.sim
    rows = np.flatnonzero(obs["robot_0"]["action_mask"][:-1])
    # share 0.5: the 1st long request times out (ceil 0.5 = 1 > 0), the 2nd does not.
    assert len(server.apply_merge_timeout("robot_0", rows)) == 0
    # A timed-out request evaluates no point and pays no fixed cost: 2.5 s only.
    assert server.busy_until_s == pytest.approx(2.5)
    assert server.points_evaluated == 0
    _, _, _, _, infos = env.step({"robot_0": wait(env)})
    events = infos["robot_0"]["events"]
    assert [e["kind"] for e in events] == ["merge_timeout"]
    assert events[0]["points"] == len(rows)
    # The robot, still idle, asks again at the first cycle after the server is free: 3.0 s.
    assert sim.time_s == pytest.approx(3.0) and sim.robots[0].idle
    assert len(server.apply_merge_timeout("robot_0", rows)) == len(rows)


def test_a_sync_round_has_one_merge():
    env, _ = make_env(
        num_robots=2, coordination="sync", merge_timeout_share=0.5, merge_timeout_min_points=1
    )
    server = env.server
    rows = np.arange(2)
    # Robot_0's merge of the round times out; robot_1 shares the round's merge (and its
    # outcome), which the rule counts once; in parallel the round costs 2.5 s.
    assert len(server.apply_merge_timeout("robot_0", rows)) == 0
    assert len(server.apply_merge_timeout("robot_1", rows)) == 0
    assert (server.long_merge_requests, server.merge_timeouts) == (1, 2)
    assert server.busy_until_s == pytest.approx(2.5)


def test_acslam_records_timed_out_requests_and_gets_no_goal():
    import policies

    env, obs = make_env(merge_timeout_share=1.0, merge_timeout_min_points=1)
    coordinator = policies.make("acslam")
    coordinator.reset(env)
    for _ in range(3):
        actions = coordinator.act(obs, {a: {} for a in obs})
        assert actions["robot_0"] == wait(env)
        obs, *_ = env.step(actions)
    records = coordinator.decisions
    assert len(records) == 3 and all(r["merge_timeout"] for r in records)
    assert all(r["per_unk"] == 0.0 and r["rad_m"] == 0.0 for r in records)
    assert env.server.reward_calls == 0 and env.server.merge_timeouts == 3


def test_default_merge_never_times_out():
    env, _ = make_env()
    rows = np.arange(200)
    assert len(env.server.apply_merge_timeout("robot_0", rows)) == 200
    assert env.server.busy_until_s == 0.0 and env.server.merge_timeouts == 0


# ----------------------------------------------------- controller overhead, goal timers


def test_controller_overhead_delays_the_goal_and_its_timers():
    env, obs = make_env(**COSTS, controller_overhead_s=1.5)
    server, robot = env.server, env.sim.robots[0]
    server.reward_matrix("robot_0", points(server, 3))
    start = robot.true_pose.copy()
    moved_early = []
    env.sim.tick_listeners.append(
        lambda sim: moved_early.append(
            sim.time_s < 15.4 - 1e-9 and not np.array_equal(sim.robots[0].true_pose, start)
        )
    )
    env.step({"robot_0": nearest_candidate(obs["robot_0"])})
    # 13.9 s of server time, then the controller's 1 s sleep and 0.5 s delay: 15.4 s.
    assert robot.released_s == pytest.approx(15.4)
    assert robot.goal_started_s == pytest.approx(15.4)
    assert moved_early and not any(moved_early)


def test_the_ahmed2024_profile_charges_13_9_s_for_three_points():
    env, obs = make_env(profile="ahmed2024")
    server = env.server
    assert isinstance(server, Server)
    server.reward_matrix("robot_0", points(server, 3))
    assert server.busy_until_s == pytest.approx(6.7 + 3 * 2.4)
    env.step({"robot_0": nearest_candidate(obs["robot_0"])})
    # The controller's 1.5 s are ROS time: 1.5 / 0.27 s of the env's clock (real_time_factor).
    assert env.sim.robots[0].released_s == pytest.approx(13.9 + 1.5 / 0.27)
