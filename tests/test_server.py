"""The server's services in an env: the reward matrix (the reward itself is tested by hand in
``test_reward_*.py``), the pose graph, path lengths and goal timers."""

import numpy as np
import pytest

import acslam_env
from acslam_env import planning
from acslam_env.errors import ActionError, ConfigError
from acslam_env.frontiers import unknown_fraction
from acslam_env.geometry import inverse, transform_points
from acslam_env.reward import (
    entropy_variant_reward,
    hallucinated_graph,
    hallucinated_node_indices,
    mean_ray_entropy,
)
from acslam_env.slam.d_optimality import d_optimality
from acslam_env.world import cell_to_world

# ---------------------------------------------------------------------- (f) in the env


@pytest.fixture
def small_env():
    env = acslam_env.parallel_env(
        map="small",
        num_robots=2,
        max_time_s=60.0,
        server_time_per_point_s=0.5,
        planner_resolution_m=None,  # the spec's paths: at the map's resolution
    )
    env.reset(seed=0)
    return env


def spec_rewards(env, index, xy, radius_m=1.5):
    """The placed reward, recomputed the spec's way: to_grid() of the robot's whole map."""
    sim = env.sim
    robot = sim.robots[index]
    lmap, plan = robot.map, sim.navigator.plan(robot, xy)
    origin = lmap.crop_origin(*plan.offset_rc)
    grid = lmap.to_grid()
    out, nodes = np.full(len(xy), -np.inf), 0
    for k in np.flatnonzero(np.isfinite(plan.lengths_m)):
        path_rc = planning.extract_path(plan.parent, plan.reached_rc[k], plan.start_rc)
        path = cell_to_world(path_rc, lmap.resolution_m, origin)
        node_xy = path[hallucinated_node_indices(len(path))]
        nodes += len(node_xy)
        u = unknown_fraction(grid, node_xy, radius_m)
        out[k] = d_optimality(*hallucinated_graph(robot.slam.graph, path, u)[:4])
    return out, nodes


def test_reward_matrix_in_a_real_env(small_env):
    env = small_env.unwrapped
    server = env.server
    far = np.array([[-30.0, -30.0]])  # far outside the building: no path on any map
    xy = np.vstack([server.merged_points(), far])
    k = len(xy)
    reachable = np.isfinite(env.sim.navigator.plan(env.sim.robots[0], xy).lengths_m)
    assert reachable.any() and not reachable[-1]
    busy = server.busy_until_s
    expected, nodes = spec_rewards(env, 0, xy)

    R = server.reward_matrix("robot_0", xy)
    assert R.shape == (k, 3)
    np.testing.assert_array_equal(R[:, 1:], xy)
    assert np.isfinite(R[reachable, 0]).all() and (R[reachable, 0] > 0).all()
    assert np.isneginf(R[~reachable, 0]).all()
    np.testing.assert_allclose(R[:, 0], expected, rtol=1e-10)
    assert server.points_evaluated == k
    assert server.reward_calls == 1
    assert server.hallucinated_nodes == nodes > 0
    assert server.reward_wall_s > 0
    assert server.busy_until_s == pytest.approx(busy + 0.5 * k)

    # The entropy variant, term by term, on robot_1's own map from its estimated position.
    E = server.reward_matrix("robot_1", xy, variant="entropy")
    placed = server.reward_matrix("robot_1", xy)
    lmap, own = env.sim.robots[1].map, env.sim.robots[1].est_pose[:2]
    local = transform_points(inverse(env.sim.robots[1].world_from_local), xy)
    for j in np.flatnonzero(np.isfinite(placed[:, 0])):
        h = mean_ray_entropy(lmap.logodds, lmap.resolution_m, lmap.origin_xy_m, own, local[j])
        d = float(np.linalg.norm(local[j] - own))
        assert E[j, 0] == pytest.approx(entropy_variant_reward(placed[j, 0], h, d), rel=1e-12)
    assert np.array_equal(np.isneginf(E[:, 0]), np.isneginf(placed[:, 0]))
    assert server.points_evaluated == 3 * k
    assert server.reward_calls == 3
    assert server.busy_until_s == pytest.approx(busy + 3 * 0.5 * k)

    assert server.reward_matrix("robot_0", np.empty((0, 2))).shape == (0, 3)
    small_env.reset(seed=0)
    assert (
        server.points_evaluated,
        server.reward_calls,
        server.hallucinated_nodes,
        server.reward_wall_s,
    ) == (0, 0, 0, 0.0)


def test_pose_graph_is_the_robots_own_and_charges_nothing(small_env):
    env = small_env.unwrapped
    graph = env.server.pose_graph("robot_1")
    assert graph is env.sim.robots[1].slam.graph and graph.num_nodes >= 1
    # The first node is the robot's start pose: the origin of its own frame.
    np.testing.assert_allclose(graph.poses[0], [0.0, 0.0, 0.0], atol=1e-9)
    assert env.server.points_evaluated == 0
    with pytest.raises(ActionError, match="robot_0, robot_1"):
        env.server.pose_graph("robot_9")


def test_path_lengths_keep_counting_points(small_env):
    server = small_env.unwrapped.server
    xy = server.merged_points()
    server.path_lengths_m("robot_0", xy)
    assert server.points_evaluated == len(xy) and server.reward_calls == 0


# ------------------------------------------------------------------------ (g) bad input


def test_bad_variant_and_agent_are_rejected(small_env):
    server = small_env.unwrapped.server
    xy = server.merged_points()
    with pytest.raises(ValueError, match="placed, entropy") as info:
        server.reward_matrix("robot_0", xy, variant="mags")
    assert isinstance(info.value, ConfigError)
    with pytest.raises(ActionError, match="robot_0, robot_1"):
        server.reward_matrix("robot_9", xy)
    assert server.points_evaluated == 0


def test_reward_matrix_reuses_the_decision_search_for_table_points():
    import acslam_env

    env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=60.0)
    env.reset(seed=0)
    server = env.unwrapped.server
    table = server.merged_points()
    fast = server.reward_matrix("robot_0", table)
    # A point off the table forces a fresh search; the table's rows must score the same.
    extra = np.vstack([table, table[:1] + 0.013])
    slow = server.reward_matrix("robot_0", extra)
    np.testing.assert_allclose(fast, slow[: len(table)])


def test_goal_timers_start_when_the_server_releases_the_robot():
    """20 points at 1 s each hold the robot 20 s, longer than the 15 s stuck timeout: the goal
    must not be aborted while the robot waits for the server, and it must not move before."""
    env = acslam_env.parallel_env(
        map="small",
        num_robots=1,
        max_time_s=120.0,
        server_time_per_point_s=1.0,
        stuck_timeout_s=15.0,
    )
    obs, _ = env.reset(seed=0)
    server, robot = env.server, env.sim.robots[0]
    server.path_lengths_m("robot_0", np.repeat(server.merged_points()[:1], 20, axis=0))
    assert server.busy_until_s == 20.0
    start = robot.true_pose.copy()
    moved_early = []
    env.sim.tick_listeners.append(
        lambda sim: moved_early.append(
            sim.time_s < 20.0 - 1e-9 and not np.array_equal(sim.robots[0].true_pose, start)
        )
    )
    allowed = obs["robot_0"]["action_mask"][:-1].astype(bool)
    k = int(np.argmax(np.where(allowed, obs["robot_0"]["candidates"][:, 3], -1.0)))
    _, _, _, _, infos = env.step({"robot_0": k})
    kinds = [(e["kind"], e["time_s"]) for e in infos["robot_0"]["events"]]
    assert kinds[0] == ("goal_assigned", 0.0)
    assert robot.released_s == 20.0 and robot.goal_started_s == 20.0
    assert kinds[1][0] == "goal_reached" and kinds[1][1] > 20.0
    assert not any(moved_early)
