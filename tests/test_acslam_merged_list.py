"""``acslam`` with ``candidates="merged"``: the request starts from the whole candidate table, as
the paper's server merged every robot's list before any plan; a point the robot cannot reach
takes its place in the list and in the server's charge, and gets -inf."""

from __future__ import annotations

import math

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env.errors import ConfigError
from policies.base import allowed_candidates


def _first_request(candidates: str):
    env = acslam_env.parallel_env(
        map="small",
        num_robots=2,
        max_time_s=60.0,
        unknown_cost=math.inf,
        navfn_goal_tolerance_m=0.0,
        server_time_per_point_s=1.0,
        server_time_per_request_s=0.0,
    )
    obs, infos = env.reset(seed=0)
    coordinator = policies.make("acslam", candidates=candidates, max_pts=1000, per_unk=0.0)
    coordinator.reset(env)
    table = len(env.unwrapped.server.decision.candidates.xy_m)
    reachable = {agent: allowed_candidates(obs[agent]) for agent in obs}
    wait = len(obs["robot_0"]["action_mask"]) - 1
    # The robots given a goal (the others WAIT).
    goals = {a: k for a, k in coordinator.act(obs, infos).items() if k != wait}
    assert goals
    return env, coordinator, table, reachable, goals


def test_the_merged_list_is_the_whole_table_and_unreachable_points_are_charged():
    env, coordinator, table, reachable, actions = _first_request("merged")
    first = coordinator.decisions[0]
    assert len(reachable[first["agent"]]) < table  # the set-up has unreachable points
    assert first["points_before"] == table
    # PER_UNK 0 keeps every point, so the server evaluated (and charged 1 s for) every row.
    assert first["points_after"] == table
    assert env.unwrapped.server.points_evaluated >= table
    # The goal is one the robot can reach.
    for agent, k in actions.items():
        assert k in reachable[agent]


def test_the_reachable_list_is_the_action_mask():
    _, coordinator, table, reachable, actions = _first_request("reachable")
    first = coordinator.decisions[0]
    assert first["points_before"] == len(reachable[first["agent"]]) < table
    with pytest.raises(ConfigError, match="candidates"):
        policies.make("acslam", candidates="own")
    assert np.all([k in reachable[a] for a, k in actions.items()])
