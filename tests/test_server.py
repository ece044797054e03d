"""The reward-matrix service and the hallucination behind it, with values worked out by hand."""

import math

import numpy as np
import pytest

import acslam_env
from acslam_env import planning
from acslam_env.errors import ActionError, ConfigError
from acslam_env.frontiers import unknown_fraction
from acslam_env.geometry import inverse, transform_points
from acslam_env.slam.d_optimality import d_optimality
from acslam_env.slam.hallucination import (
    ODOM_COV,
    digits_before_decimal,
    entropy_variant_reward,
    hallucinated_d_optimality,
    hallucinated_graph,
    hallucinated_node_indices,
    mean_ray_entropy,
    ray_cells,
)
from acslam_env.slam.pose_graph import PoseGraph
from acslam_env.world import cell_to_world

# inv(cov) / 2 = diag(1, 8, 27): a hallucinated edge of weight (1 · 8 · 27)^(1/3) = 6 at u = 0.
COV_W6 = np.diag([1 / 2, 1 / 16, 1 / 54])


def chain_graph(diagonals):
    """Nodes 0..len(diagonals) on the x axis, edge k-1 -> k of information diag(diagonals[k])."""
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    for k, diag in enumerate(diagonals, start=1):
        g.add_node([float(k), 0.0, 0.0])
        g.add_edge(k - 1, k, [1.0, 0.0, 0.0], np.diag(diag))
    return g


def one_node_graph():
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    return g


def straight_path(num_points):
    return np.column_stack([np.linspace(2.0, 7.0, num_points), np.zeros(num_points)])


# ------------------------------------------------------------------------- (a) by hand


def test_path_graph_plus_hallucination_by_hand():
    # Existing path 0-1-2 with weights (1·8·27)^(1/3) = 6 and (2·4·8)^(1/3) = 4. A path of
    # P = 5 points gets ceil(5/100) + 1 = 2 new nodes, weights 6·(1 + 0) = 6 and 6·(1 + 0.5) = 9.
    # The grown graph is the path 0-1-2-3-4: τ_w = 6 · 4 · 6 · 9 = 1296, n = 5.
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    reward = hallucinated_d_optimality(g, straight_path(5), [0.0, 0.5], odom_cov=COV_W6)
    assert reward == pytest.approx((5 * 1296) ** (1 / 5), rel=1e-12)


def test_pendant_chain_on_a_triangle_by_hand():
    # Triangle 0-1-2, weights 6, 4 and 1 (the loop 0-2 of information I): τ_w = 6·4 + 6·1 + 4·1
    # = 34. The hallucinated chain hangs from node 2 (the last): its edges are bridges, in every
    # tree, so τ_w = 34 · 6 · 9 = 1836 and the reward is (5 · 1836)^(1/5).
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    g.add_edge(0, 2, [2.0, 0.0, 0.0], np.eye(3), "loop")
    path, u = straight_path(5), [0.0, 0.5]
    expected = (5 * 1836) ** (1 / 5)
    assert hallucinated_d_optimality(g, path, u, odom_cov=COV_W6) == pytest.approx(expected,
                                                                                 rel=1e-12)
    grown = hallucinated_graph(g, path, u, odom_cov=COV_W6)
    assert grown.num_nodes == 5
    np.testing.assert_array_equal(grown.edge_i[-2:], [2, 3])  # chained from the last node
    np.testing.assert_array_equal(grown.edge_j[-2:], [3, 4])
    np.testing.assert_allclose(grown.weights, [6, 4, 1, 6, 9], rtol=1e-12)
    assert d_optimality(*grown[:4]) == pytest.approx(expected, rel=1e-12)


def test_default_odometry_information_by_hand():
    # Ω = inv(ODOM_COV) / 2 has det = 1 / (2³ det ODOM_COV), det ODOM_COV =
    # 0.008 · (0.04² - 0.001²) = 1.2792e-5, so its weight is (1 / 1.02336e-4)^(1/3) ≈ 21.38.
    w = (1.0 / (8 * 0.008 * (0.04**2 - 0.001**2))) ** (1 / 3)
    assert ODOM_COV[0, 1] == 0.001 and ODOM_COV[2, 2] == 0.008
    grown = hallucinated_graph(one_node_graph(), straight_path(3), [0.0, 1.0])
    np.testing.assert_allclose(grown.weights, [w, 2 * w], rtol=1e-12)
    # One old node and a chain of two: τ_w = w · 2w, n = 3.
    reward = hallucinated_d_optimality(one_node_graph(), straight_path(3), [0.0, 1.0])
    assert reward == pytest.approx((3 * 2 * w * w) ** (1 / 3), rel=1e-12)


def test_fast_reward_equals_the_direct_one_on_a_graph_with_loops():
    rng = np.random.default_rng(3)
    g = PoseGraph()
    for k in range(40):
        g.add_node([0.3 * k, 0.0, 0.0])
    for k in range(1, 40):
        a = rng.normal(size=(3, 3))
        g.add_edge(k - 1, k, [0.3, 0.0, 0.0], a @ a.T + np.eye(3) * rng.uniform(1, 100))
    for i, j in [(0, 25), (3, 30), (10, 39), (5, 21)]:
        g.add_edge(i, j, [0.0, 0.0, 0.0], np.diag(rng.uniform(10, 1e4, 3)), "loop")
    path = straight_path(333)
    u = rng.uniform(0, 1, len(hallucinated_node_indices(333)))
    direct = d_optimality(*hallucinated_graph(g, path, u)[:4])
    assert hallucinated_d_optimality(g, path, u) == pytest.approx(direct, rel=1e-10)


# ---------------------------------------------------------------------- (b) node count


@pytest.mark.parametrize(("points", "expected"), [
    (1, [0, 0]), (2, [0, 1]), (5, [2, 4]), (100, [49, 99]), (101, [33, 66, 100]),
    (250, [62, 124, 186, 249]),
])
def test_ceil_p_over_100_nodes_plus_one_at_the_end(points, expected):
    idx = hallucinated_node_indices(points)
    assert len(idx) == math.ceil(points / 100) + 1
    np.testing.assert_array_equal(idx, expected)


def test_a_longer_path_adds_more_nodes_to_the_graph():
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    for points in (5, 150, 250, 1000):
        m = math.ceil(points / 100) + 1
        grown = hallucinated_graph(g, straight_path(points), np.zeros(m))
        assert grown.num_nodes == g.num_nodes + m
        assert len(grown.edge_i) == g.num_edges + m
        path = straight_path(points)
        np.testing.assert_array_equal(grown.nodes_xy_m[-1], path[-1])  # one at the path's end
    with pytest.raises(ValueError, match="3 unknown fractions"):
        hallucinated_d_optimality(g, straight_path(150), np.zeros(2))


# ---------------------------------------------------------------- (c) unknown fraction


def test_more_unknown_space_gives_a_larger_reward():
    g = chain_graph([(1, 8, 27), (2, 4, 8)])
    path = straight_path(250)  # 4 nodes
    low = hallucinated_d_optimality(g, path, np.full(4, 0.2))
    high = hallucinated_d_optimality(g, path, np.full(4, 0.8))
    one_more = hallucinated_d_optimality(g, path, [0.2, 0.2, 0.9, 0.2])
    assert low < one_more < high


# ------------------------------------------------------------------- (d) entropy variant


def test_entropy_variant_by_hand():
    # digits(123.4) = 3, so 10³: 123.4 + (1 - 0.25) · 1000 + exp(-0.6 · 2).
    assert entropy_variant_reward(123.4, 0.25, 2.0) == pytest.approx(
        123.4 + 750.0 + math.exp(-1.2), rel=1e-14)
    assert entropy_variant_reward(0.5, 1.0, 0.0) == pytest.approx(0.5 + 0.0 + 1.0)


@pytest.mark.parametrize(("x", "digits"), [
    (123.4, 3), (0.5, 1), (9.99, 1), (10.0, 2), (-12.5, 3), (1e16, 5), (1.5e16, 1),
])
def test_digits_as_the_public_code_counts_them(x, digits):
    assert digits_before_decimal(x) == digits


# -------------------------------------------------------------------- (e) ray entropy


def binary_entropy(p):
    return -(p * math.log2(p) + (1 - p) * math.log2(1 - p))


def test_ray_entropy_on_a_hand_made_strip():
    res = 0.05
    strip = np.zeros((3, 20), dtype=np.float32)  # row 1 is the ray's row
    a, b = (0.5 * res, 1.5 * res), (9.5 * res, 1.5 * res)  # cells (1, 0) .. (1, 9): 10 cells
    assert mean_ray_entropy(strip, res, (0.0, 0.0), a, b) == pytest.approx(1.0)
    known = binary_entropy(1 / (1 + math.exp(-5)))  # ≈ 0.058 bits at log-odds ±5
    strip[1, :10] = [5, -5] * 5
    assert mean_ray_entropy(strip, res, (0.0, 0.0), a, b) == pytest.approx(known, rel=1e-6)
    strip[1, 5:10] = 0.0  # half the ray unknown again
    assert mean_ray_entropy(strip, res, (0.0, 0.0), a, b) == pytest.approx(
        (5 * known + 5 * 1.0) / 10, rel=1e-6)
    # The public code's cell model: known cells p = 0.45, unknown p = 0.1.
    assert mean_ray_entropy(strip, res, (0.0, 0.0), a, b, cell_model="public_code") == \
        pytest.approx((5 * binary_entropy(0.45) + 5 * binary_entropy(0.1)) / 10, rel=1e-12)
    # Cells off the grid count as unknown: 10 cells inside (5 known), 10 outside.
    off = (19.5 * res, 1.5 * res)
    strip[1, 10:] = 0.0
    assert mean_ray_entropy(strip[:, :10], res, (0.0, 0.0), a, off) == pytest.approx(
        (5 * known + 15 * 1.0) / 20, rel=1e-6)


def test_ray_cells_walk_4_connected_from_end_to_end():
    cells = ray_cells((0, 0), (2, 5))
    assert len(cells) == 1 + 2 + 5
    np.testing.assert_array_equal(cells[0], [0, 0])
    np.testing.assert_array_equal(cells[-1], [2, 5])
    assert (np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1).all()


# ---------------------------------------------------------------------- (f) in the env


@pytest.fixture
def small_env():
    env = acslam_env.parallel_env(map="small", num_robots=2, max_time_s=60.0,
                                  server_time_per_point_s=0.5)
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
    assert (server.points_evaluated, server.reward_calls, server.hallucinated_nodes,
            server.reward_wall_s) == (0, 0, 0, 0.0)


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
    env = acslam_env.parallel_env(map="small", num_robots=1, max_time_s=120.0,
                                  server_time_per_point_s=1.0, stuck_timeout_s=15.0)
    obs, _ = env.reset(seed=0)
    server, robot = env.server, env.sim.robots[0]
    server.path_lengths_m("robot_0", np.repeat(server.merged_points()[:1], 20, axis=0))
    assert server.busy_until_s == 20.0
    start = robot.true_pose.copy()
    moved_early = []
    env.sim.tick_listeners.append(lambda sim: moved_early.append(
        sim.time_s < 20.0 - 1e-9 and not np.array_equal(sim.robots[0].true_pose, start)))
    allowed = obs["robot_0"]["action_mask"][:-1].astype(bool)
    k = int(np.argmax(np.where(allowed, obs["robot_0"]["candidates"][:, 3], -1.0)))
    _, _, _, _, infos = env.step({"robot_0": k})
    kinds = [(e["kind"], e["time_s"]) for e in infos["robot_0"]["events"]]
    assert kinds[0] == ("goal_assigned", 0.0)
    assert robot.released_s == 20.0 and robot.goal_started_s == 20.0
    assert kinds[1][0] == "goal_reached" and kinds[1][1] > 20.0
    assert not any(moved_early)
