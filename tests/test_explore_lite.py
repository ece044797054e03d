"""``explore_lite``: cost 3 x distance - size, the minimum frontier size, the blacklist."""

from types import SimpleNamespace

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env.errors import ConfigError

RES_M = 0.05


class FakeServer:
    def __init__(self, own):
        self.own = own

    def own_candidates(self, agent):
        return np.asarray(self.own[agent])

    def estimated_pose(self, agent):
        return np.zeros(3)  # every robot at the origin


class FakeEnv:
    def __init__(self, xy, radius_px, own=None):
        self.config = SimpleNamespace(coordination="async", num_robots=1, server_capacity=1)
        self.possible_agents = ["robot_0"]
        self.decision = SimpleNamespace(
            retarget=False,
            candidates=SimpleNamespace(
                xy_m=np.asarray(xy, float), radius_px=np.asarray(radius_px, float)
            ),
        )
        self.sim = SimpleNamespace(world=SimpleNamespace(resolution_m=RES_M))
        self.server = FakeServer(own or {"robot_0": list(range(len(xy)))})

    @property
    def unwrapped(self):
        return self

    def agent_index(self, agent):
        return self.possible_agents.index(agent)


def obs_for(k_max, allowed):
    mask = np.zeros(k_max + 1, np.int8)
    mask[-1] = 1
    mask[list(allowed)] = 1
    return {
        "robot_0": {
            "candidates": np.zeros((k_max, 8), np.float32),
            "self": np.array([1, 0, 0, 1, 0, 0, 0, 0], np.float32),
            "action_mask": mask,
        }
    }


# A at 1 m, radius 10 px (size 2 · 10 · 0.05 = 1 m): cost 3 · 1 - 1 = 2.
# B at 2 m, radius 60 px (size 6 m): cost 3 · 2 - 6 = 0, the best.
# C at 0.5 m, radius 4 px (size 0.4 m < 0.5 m): left out (its cost, 1.1, would beat A's).
XY = [[1.0, 0.0], [2.0, 0.0], [0.5, 0.0]]
RADIUS_PX = [10.0, 60.0, 4.0]


def test_cost_is_three_times_distance_minus_size_by_hand():
    env = FakeEnv(XY, RADIUS_PX)
    coordinator = policies.make("explore_lite")
    coordinator.reset(env)
    assert coordinator.act(obs_for(6, [0, 1, 2]), {}) == {"robot_0": 1}
    # Without B, A (cost 2) beats nothing smaller: C stays out by its size.
    assert coordinator.act(obs_for(6, [0, 2]), {}) == {"robot_0": 0}
    # Only C: too small, so the robot WAITs.
    assert coordinator.act(obs_for(6, [2]), {}) == {"robot_0": 6}
    # A gain weight of 0: the nearest large-enough frontier, A.
    coordinator = policies.make("explore_lite", gain_scale=0.0)
    coordinator.reset(env)
    assert coordinator.act(obs_for(6, [0, 1, 2]), {}) == {"robot_0": 0}


@pytest.mark.parametrize(
    ("failed_xy", "expected"),
    [
        ((2.1, 0.0), 0),  # within 5 cells (0.25 m) of B: B is blacklisted, A is next
        ((2.3, 0.0), 1),  # 0.3 m away: B is not blacklisted
    ],
)
def test_a_goal_that_ended_unreached_is_blacklisted(failed_xy, expected):
    env = FakeEnv(XY, RADIUS_PX)
    coordinator = policies.make("explore_lite")
    coordinator.reset(env)
    infos = {"robot_0": {"events": [{"kind": "goal_aborted", "goal_xy_m": list(failed_xy)}]}}
    assert coordinator.act(obs_for(6, [0, 1, 2]), infos) == {"robot_0": expected}
    # A goal that was reached is not blacklisted.
    coordinator.reset(env)
    infos = {"robot_0": {"events": [{"kind": "goal_reached", "goal_xy_m": [2.0, 0.0]}]}}
    assert coordinator.act(obs_for(6, [0, 1, 2]), infos) == {"robot_0": 1}


def test_only_its_own_frontiers():
    env = FakeEnv(XY, RADIUS_PX, own={"robot_0": [0, 2]})
    coordinator = policies.make("explore_lite")
    coordinator.reset(env)
    assert coordinator.act(obs_for(6, [0, 1, 2]), {}) == {"robot_0": 0}


def test_bad_parameters_are_rejected():
    with pytest.raises(ConfigError, match="min_frontier_size_m"):
        policies.make("explore_lite", min_frontier_size_m=-1.0)


def test_explore_lite_explores_and_pays_no_server_time():
    env = acslam_env.parallel_env(
        map="small",
        num_robots=2,
        max_time_s=60.0,
        server_time_per_request_s=6.7,
        server_time_per_point_s=2.4,
    )
    obs, infos = env.reset(seed=0)
    coordinator = policies.make("explore_lite")
    coordinator.reset(env)
    start = infos["robot_0"]["explored_m2"]
    while env.agents:
        obs, _, _, _, infos = env.step(coordinator.act(obs, infos))
    assert env.unwrapped.server.requests == 0 and env.unwrapped.server.busy_until_s == 0.0
    assert infos["robot_0"]["explored_m2"] > start
