"""Retarget points (``retarget_period_s``): busy robots askable every period, WAIT keeps the
goal, a candidate replaces it; explore_lite retargets; the sweep applies a method's settings."""

from types import SimpleNamespace

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env.errors import ActionError
from acslam_env.testing import InvariantChecker
from evaluate import records, report
from evaluate.episode import Job, run_job

# One robot so slow (0.02 m/s, 0.05 rad/s) that it is still travelling at 10 s and takes no
# keyframe by 3 s (0.5 m / 0.5 rad): its map, so the candidate table, is the same at t = 3 as at
# reset.
SLOW = dict(
    map="small",
    num_robots=1,
    max_time_s=10.0,
    retarget_period_s=3.0,
    max_speed_mps=0.02,
    max_turn_rate_radps=0.05,
)


def farthest(obs: dict) -> int:
    """The reachable candidate with the longest path."""
    allowed = np.flatnonzero(obs["action_mask"][:-1])
    return int(allowed[np.argmax(obs["candidates"][allowed, 3])])


def started(**settings):
    """The env after reset and a first goal (the farthest candidate) for robot_0, and the
    observations of the next decision point."""
    env = acslam_env.parallel_env(**{**SLOW, **settings})
    obs, _ = env.reset(seed=0)
    k0 = farthest(obs["robot_0"])
    actions = {a: env.wait_action for a in env.agents} | {"robot_0": k0}
    obs, *_ = env.step(actions)
    return env, obs


def test_setting_is_validated():
    with pytest.raises(ValueError, match="retarget_period_s"):
        acslam_env.parallel_env(map="small", retarget_period_s=-1.0)


@pytest.mark.parametrize(
    ("period_s", "times_s"),
    [
        # dt 0.25 s, server cycles every 1 s: a retarget point at every multiple of 3 s while the
        # robot travels (t = 3, 6, 9), then the end at max_time_s = 10 s: 4 steps.
        (3.0, [3.0, 6.0, 9.0, 10.0]),
        # Off: no robot is ever idle, so no decision comes before the end.
        (0.0, [10.0]),
    ],
)
def test_retarget_points_come_every_period_while_robots_travel(period_s, times_s):
    env = acslam_env.parallel_env(**{**SLOW, "retarget_period_s": period_s})
    obs, _ = env.reset(seed=0)
    obs, _, _, _, infos = env.step({"robot_0": farthest(obs["robot_0"])})
    seen = [infos["robot_0"]["time_s"]]
    while env.agents:
        assert not env.sim.robots[0].idle
        assert env.decision.retarget
        # The busy robot's mask allows the candidates it can reach from where it is.
        plan = env.decision.plans[0]
        np.testing.assert_array_equal(
            obs["robot_0"]["action_mask"][: len(plan.lengths_m)], np.isfinite(plan.lengths_m)
        )
        assert obs["robot_0"]["action_mask"][:-1].any()
        obs, _, _, _, infos = env.step({"robot_0": env.wait_action})
        seen.append(infos["robot_0"]["time_s"])
    assert seen == pytest.approx(times_s)


def test_wait_and_the_same_goal_keep_the_goal_and_its_timers():
    env, _ = started()
    robot = env.sim.robots[0]
    goal = robot.goal_world_xy_m.copy()
    assert env.sim.time_s == pytest.approx(3.0) and env.decision.retarget
    # The map has not changed since reset, so the goal's candidate is still in the table.
    table = env.decision.candidates.xy_m
    same = int(np.flatnonzero(np.all(table == goal, axis=1))[0])
    _, _, _, _, infos = env.step({"robot_0": same})
    assert not [e for e in infos["robot_0"]["events"] if e["kind"] == "goal_retargeted"]
    _, _, _, _, infos = env.step({"robot_0": env.wait_action})
    assert env.sim.time_s == pytest.approx(9.0)
    assert infos["robot_0"]["events"] == []
    np.testing.assert_array_equal(robot.goal_world_xy_m, goal)
    assert robot.goal_started_s == 0.0 and robot.released_s == 0.0


def test_a_candidate_replaces_the_goal_and_restarts_its_timers():
    env, obs = started()
    robot = env.sim.robots[0]
    previous = robot.goal_world_xy_m.copy()
    table = env.decision.candidates.xy_m
    allowed = np.flatnonzero(obs["robot_0"]["action_mask"][:-1])
    other = int(next(k for k in allowed if not np.allclose(table[k], previous)))
    new_goal = table[other].copy()
    _, _, _, _, infos = env.step({"robot_0": other})
    (event,) = [e for e in infos["robot_0"]["events"] if e["kind"] == "goal_retargeted"]
    assert event["time_s"] == pytest.approx(3.0)
    assert event["goal_xy_m"] == new_goal.tolist()
    assert event["previous_goal_xy_m"] == previous.tolist()
    np.testing.assert_array_equal(robot.goal_world_xy_m, new_goal)
    # A new goal: its timers start at the retarget (released at once: no server was used).
    assert robot.goal_started_s == robot.released_s == pytest.approx(3.0)
    # The replaced goal did not end: no outcome, not left out of the candidates.
    assert not env.sim.finished_goals_xy_m


def test_masked_and_out_of_range_actions_of_a_busy_robot_are_as_for_idle_ones():
    env, obs = started()
    robot = env.sim.robots[0]
    goal, timer = robot.goal_world_xy_m.copy(), robot.goal_started_s
    masked = int(np.flatnonzero(obs["robot_0"]["action_mask"] == 0)[0])
    _, _, _, _, infos = env.step({"robot_0": masked})
    assert [e["kind"] for e in infos["robot_0"]["events"]] == ["invalid_action"]
    np.testing.assert_array_equal(robot.goal_world_xy_m, goal)
    assert robot.goal_started_s == timer
    with pytest.raises(ActionError, match="out of range"):
        env.step({"robot_0": env.wait_action + 1})


def test_busy_robots_are_not_askable_between_retarget_points():
    # robot_1 WAITs idle, so a decision comes every server cycle (1 s); robot_0 travels.
    env, obs = started(num_robots=2)
    assert env.sim.time_s == pytest.approx(1.0) and not env.decision.retarget
    assert not obs["robot_0"]["action_mask"][:-1].any()
    goal = env.sim.robots[0].goal_world_xy_m.copy()
    allowed = np.flatnonzero(obs["robot_1"]["action_mask"][:-1])
    _, _, _, _, infos = env.step({"robot_0": int(allowed[0]), "robot_1": env.wait_action})
    assert infos["robot_0"]["events"] == []  # ignored, as without retargeting
    np.testing.assert_array_equal(env.sim.robots[0].goal_world_xy_m, goal)


def test_sync_idle_robot_waits_for_the_others_at_a_retarget_point():
    env, obs = started(num_robots=2, coordination="sync")
    assert env.sim.time_s == pytest.approx(3.0) and env.decision.retarget
    assert env.sim.robots[1].idle and not obs["robot_1"]["action_mask"][:-1].any()
    assert obs["robot_0"]["action_mask"][:-1].any()


# ----------------------------------------------------------------------------- explore_lite
class FakeServer:
    def own_candidates(self, agent):
        return np.arange(3)

    def estimated_pose(self, agent):
        return np.zeros(3)


def fake_env(xy, radius_px, retarget):
    return SimpleNamespace(
        config=SimpleNamespace(coordination="async", num_robots=1, server_capacity=1),
        possible_agents=["robot_0"],
        server=FakeServer(),
        decision=SimpleNamespace(
            retarget=retarget,
            candidates=SimpleNamespace(
                xy_m=np.asarray(xy, float), radius_px=np.asarray(radius_px, float)
            ),
        ),
        sim=SimpleNamespace(world=SimpleNamespace(resolution_m=0.05)),
        agent_index=lambda agent: 0,
        unwrapped=None,
    )


def obs_for(allowed, idle):
    mask = np.zeros(7, np.int8)
    mask[-1] = 1
    mask[list(allowed)] = 1
    return {
        "robot_0": {
            "candidates": np.zeros((6, 8), np.float32),
            "self": np.array([float(idle), 0, 0, 1, 0, 0, 0, 0], np.float32),
            "action_mask": mask,
        }
    }


def test_explore_lite_keeps_its_frontier_and_switches_when_it_disappears():
    # A at 1 m, size 1 m: cost 3 - 1 = 2; B at 2 m, size 6 m: cost 0, the best.
    xy, radius_px = [[1.0, 0.0], [2.0, 0.0], [0.5, 0.0]], [10.0, 60.0, 4.0]
    env = fake_env(xy, radius_px, retarget=True)
    env.unwrapped = env
    coordinator = policies.make("explore_lite")
    coordinator.reset(env)
    assert coordinator.act(obs_for([0, 1, 2], idle=True), {}) == {"robot_0": 1}
    # Travelling to B, B still the best: WAIT (keep going) ...
    assert coordinator.act(obs_for([0, 1, 2], idle=False), {}) == {"robot_0": 6}
    # ... also when B's point moved by less than 5 cells (0.25 m): the same frontier.
    env.decision.candidates.xy_m = np.array([[1.0, 0.0], [2.2, 0.1], [0.5, 0.0]])
    assert coordinator.act(obs_for([0, 1, 2], idle=False), {}) == {"robot_0": 6}
    # B was explored on the way (gone from the table): A, cost 2.
    assert coordinator.act(obs_for([0, 2], idle=False), {}) == {"robot_0": 0}
    np.testing.assert_array_equal(coordinator.current_goals["robot_0"], [1.0, 0.0])
    # Outside retarget points a busy robot only WAITs.
    env.decision.retarget = False
    assert coordinator.act(obs_for([2], idle=False), {}) == {"robot_0": 6}


def test_explore_lite_declares_its_retarget_period():
    assert policies.env_settings("explore_lite") == {"retarget_period_s": 3.0}
    assert policies.env_settings("acslam") == {}


def test_explore_lite_retargets_on_the_hospital_for_free():
    # ahmed2024's server costs: explore_lite calls no service, so it never pays.
    env = acslam_env.parallel_env(
        map="aws_hospital",
        num_robots=3,
        max_time_s=120.0,
        retarget_period_s=3.0,
        server_time_per_request_s=6.7,
        server_time_per_point_s=2.4,
        controller_overhead_s=1.5,
    )
    events = []
    checker = InvariantChecker(env, "explore_lite retargeting")
    policies.run_episode(
        env,
        policies.make("explore_lite"),
        seed=0,
        listeners=[
            checker,
            lambda t: events.extend(e for info in t.infos.values() for e in info["events"]),
        ],
    )
    retargets = [e for e in events if e["kind"] == "goal_retargeted"]
    assert retargets
    assert env.server.requests == 0 and env.server.busy_until_s == 0.0
    assert all(e["time_s"] % 3.0 == pytest.approx(0.0) for e in retargets)


# --------------------------------------------------------------------------------- the sweep
def job(method, **env):
    return Job(
        map="small",
        map_label="small",
        robots=2,
        coordination="async",
        method=method,
        seed=0,
        time_s=15.0,
        env=env,
    )


def test_job_keys_of_methods_without_settings_are_unchanged():
    old = (
        '{"coordination":"async","env":{},"map":"small","method":"acslam","robots":2,'
        '"seed":0,"time_s":15.0}'
    )
    assert job("acslam").key == old
    assert '"env":{"retarget_period_s":3.0}' in job("explore_lite").key
    # Explicit settings win.
    assert job("explore_lite", retarget_period_s=0.0).env_settings == {"retarget_period_s": 0.0}


def test_the_sweep_applies_and_records_the_methods_settings():
    record, _ = run_job(job("explore_lite"))
    assert record["status"] == "ok", record.get("traceback")
    assert record["settings"]["env"]["retarget_period_s"] == 3.0
    assert record["settings"]["method_env"] == {"retarget_period_s": 3.0}
    explicit, _ = run_job(job("explore_lite", retarget_period_s=0.0))
    assert explicit["settings"]["env"]["retarget_period_s"] == 0.0
    assert explicit["settings"]["method_env"] == {}
    # The report keeps explore_lite in the same setting as a method run without it.
    other = {
        **record,
        "job": {**record["job"], "method": "frontier"},
        "settings": {
            **record["settings"],
            "method_env": {},
            "env": {**record["settings"]["env"], "retarget_period_s": 0.0},
        },
    }
    keys = list(records.group([record, other]))
    assert {k[3] for k in keys} == {""}
    assert any(
        "explore_lite `retarget_period_s=3.0`" in line
        for line in report.what_ran({}, [record, other], records.group([record]))
    )
