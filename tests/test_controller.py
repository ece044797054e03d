"""Placed's controller as the ahmed2024 profile runs it: the node spacing, the hallucinated loop
closures, the planner's window and its refusal of unknown space, with values worked out by hand.
"""

import itertools
import math

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env import planning
from acslam_env.config import EnvConfig
from acslam_env.errors import ConfigError
from acslam_env.frontiers import unknown_and_occupied_fractions, unknown_fraction
from acslam_env.geometry import transform_points
from acslam_env.slam.d_optimality import d_optimality, edge_weight
from acslam_env.slam.hallucination import (
    LOOP_CLOSURE_OCCUPIED_SHARE,
    first_edge_information,
    footprint_overlap_area,
    hallucinated_d_optimality,
    hallucinated_graph,
    hallucinated_loop_closures,
    hallucinated_node_indices,
    hallucinated_reward,
    path_node_indices,
)
from acslam_env.slam.occupancy import FREE_BELOW, OCC_ABOVE
from acslam_env.slam.pose_graph import PoseGraph
from acslam_env.world import OccupancyGrid, cell_to_world
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN
from acslam_env.world.map_loader import save_map

# inv(cov) / 2 = diag(1, 8, 27): a hallucinated edge of weight (1 · 8 · 27)^(1/3) = 6 at u = 0.
COV_W6 = np.diag([1 / 2, 1 / 16, 1 / 54])
# The 6 m half-octagon: vertices at 0, a, 90°, 90° + a and 180°, a = 0.785398 (the code's π/4),
# so four triangles of angles a, 90° - a, a, 90° - a: 18 · 2 (sin a + cos a) ≈ 50.9 m².
A45 = 0.785398
FOOTPRINT_AREA_M2 = 36 * (math.sin(A45) + math.cos(A45))


def line(length_m, step_m=0.05, start=(0.0, 0.0)):
    n = round(length_m / step_m)
    return np.column_stack([start[0] + step_m * np.arange(n + 1), np.full(n + 1, start[1])])


# --------------------------------------------------------------------- (a) node spacing


@pytest.mark.parametrize(("length_m", "spacing_m", "intermediate"), [
    (5.0, 1.0, 5), (5.0, 0.5, 10), (5.05, 1.0, 6), (0.3, 1.0, 1), (12.0, 5.0, 3),
])
def test_one_node_per_spacing_of_path_then_one_at_its_end(length_m, spacing_m, intermediate):
    path = line(length_m)
    idx = path_node_indices(path, node_spacing_m=spacing_m)
    assert len(idx) == intermediate + 1
    np.testing.assert_array_equal(idx, hallucinated_node_indices(len(path),
                                                                 num_intermediate=intermediate))
    assert idx[-1] == len(path) - 1


def test_a_5_m_path_at_1_m_gets_nodes_every_metre_by_hand():
    # 101 points 5 cm apart: 5 intermediate nodes at floor(k · 100 / 6), k = 1..5, then the end.
    idx = path_node_indices(line(5.0), node_spacing_m=1.0)
    np.testing.assert_array_equal(idx, [16, 33, 50, 66, 83, 100])
    # Diagonal steps count their length: 10 steps of 5√2 cm = 0.707 m, 2 nodes at 0.5 m.
    diagonal = np.column_stack([0.05 * np.arange(11), 0.05 * np.arange(11)])
    assert len(path_node_indices(diagonal, node_spacing_m=0.5)) == 3
    # No spacing: the public code's ceil(P / 100), unchanged.
    for points in (1, 5, 101, 250):
        np.testing.assert_array_equal(path_node_indices(line(0.05 * (points - 1))),
                                      hallucinated_node_indices(points))


# ----------------------------------------------------------------- (b) the footprints


def test_footprint_overlap_by_hand():
    a = footprint_overlap_area
    # The same pose: the whole footprint.
    assert a(0, 0, 0, 0, 0, 0)[0] == pytest.approx(FOOTPRINT_AREA_M2, rel=1e-9)
    assert a(1, 2, 0.3, 1, 2, 0.3)[0] == pytest.approx(FOOTPRINT_AREA_M2, rel=1e-9)
    # Opposite headings at one point: the half-octagon on the left of each, so only the line.
    assert a(0, 0, 0, 0, 0, math.pi)[0] == pytest.approx(0.0, abs=1e-9)
    # 1 m apart along the flat edge, and an arbitrary pair: against a dense raster of both.
    xs = np.linspace(-9.0, 9.0, 1801)
    X, Y = np.meshgrid(xs, xs)
    cell = (xs[1] - xs[0]) ** 2
    for pose1, pose2 in [((0, 0, 0), (1.0, 0, 0)), ((0, 0, 0.7), (1.0, 2.0, 1.9)),
                         ((0.5, -1.0, -2.5), (-0.5, 0.3, 2.0))]:
        got = a(*pose1, *pose2)[0]
        both = footprint_raster(X, Y, *pose1) & footprint_raster(X, Y, *pose2)
        assert got == pytest.approx(both.sum() * cell, rel=5e-3, abs=0.05)
    # Turning the whole pair turns nothing else: 1 m along the flat edge at any heading.
    side = a(0, 0, 0, 1.0, 0, 0)[0]
    assert 0 < side < FOOTPRINT_AREA_M2
    assert a(0, 0, math.pi / 2, 0.0, 1.0, math.pi / 2)[0] == pytest.approx(side, rel=1e-9)
    assert a(0, 0, -math.pi / 2, 0.0, -1.0, -math.pi / 2)[0] == pytest.approx(side, rel=1e-9)


def footprint_raster(X, Y, x, y, theta):
    """Points inside the footprint at (x, y, theta): within the octagon's chords, on the left."""
    c, s = math.cos(-theta), math.sin(-theta)
    lx, ly = c * (X - x) - s * (Y - y), s * (X - x) + c * (Y - y)
    verts = [(6.0, 0.0), (6 * math.cos(A45), 6 * math.sin(A45)), (0.0, 6.0),
             (-6 * math.sin(A45), 6 * math.cos(A45)), (-6.0, 0.0)]
    ok = ly >= 0
    for (x0, y0), (x1, y1) in itertools.pairwise(verts):
        ok &= (x1 - x0) * (ly - y0) - (y1 - y0) * (lx - x0) >= 0
    return ok


# ------------------------------------------------------------- (c) closures by hand


def closure_graph():
    """22 nodes: 0 at (0, 0) heading west, 1 at (1, 0) heading east, 2..21 far away along
    y = 10; edge (0, 1) of information diag(10, 20, 30), (20, 21) diag(4, 2, 50), the rest I."""
    g = PoseGraph()
    g.add_node([0.0, 0.0, math.pi])
    g.add_node([1.0, 0.0, 0.0])
    for k in range(2, 21):
        g.add_node([10.0 + k, 10.0, 0.0])
    g.add_node([5.5, 0.0, 0.0])  # node 21, the last: the chain starts here
    for k in range(1, 22):
        info = {1: np.diag([10.0, 20.0, 30.0]), 21: np.diag([4.0, 2.0, 50.0])}.get(k, np.eye(3))
        g.add_edge(k - 1, k, [1.0, 0.0, 0.0], info)
    return g


def test_a_hallucinated_closure_by_hand():
    g = closure_graph()
    # P = 3 points: ceil(3 / 100) = 1 intermediate node (index 1) and the end (index 2), so the
    # new nodes are 22 at (0.5, 0) and 23 far away at (30, 30).
    path = np.array([[5.5, 0.0], [0.5, 0.0], [30.0, 30.0]])
    u, occ = np.array([0.0, 0.5]), np.array([0.1, 0.1])
    # Node 22 heads west (from node 21 at (5.5, 0)): its footprint is the half-octagon south of
    # it. Candidates: ids <= 22 - 21 = 1 within 2 m, nodes 0 (heading west, the same south
    # side, 0.5 m away: most of it shared) and 1 (heading east: the north side, only the line
    # y = 0 shared). So one closure, 0 -> 22, with
    # Ω = |diag(10, 20, 30) - diag(4, 2, 50)| · 1.5 · 0.1 · (22 - 0) / (22 + 1).
    li, lj, omega = hallucinated_loop_closures(g, path[1:], u, occ, COV_W6)
    np.testing.assert_array_equal(li, [0])
    np.testing.assert_array_equal(lj, [22])
    scale = 1.5 * 0.1 * 22 / 23
    np.testing.assert_allclose(omega[0], np.diag([6.0, 18.0, 20.0]) * scale, rtol=1e-12)
    w_lc = (6 * 18 * 20) ** (1 / 3) * scale
    assert edge_weight(omega[0]) == pytest.approx(w_lc, rel=1e-12)

    # The grown graph: the cycle 0-1-...-21-22-0 and the pendant 22-23. A cycle's τ_w is the
    # product of its weights times the sum of their inverses; the pendant edge multiplies it.
    a, b = 6000 ** (1 / 3), 400 ** (1 / 3)  # edges (0, 1) and (20, 21); 19 edges of weight 1
    cycle = [a, *[1.0] * 19, b, 6.0, w_lc]  # ..., chain (21, 22) at u = 0, closure (0, 22)
    tau = 9.0 * math.prod(cycle) * sum(1 / w for w in cycle)  # chain (22, 23) at u = 0.5: 9
    expected = (24 * tau) ** (1 / 24)
    grown = hallucinated_graph(g, path, u, COV_W6, occupied_fractions=occ)
    assert grown.num_nodes == 24 and grown.num_closures == 1
    assert d_optimality(*grown[:4]) == pytest.approx(expected, rel=1e-10)
    assert hallucinated_d_optimality(g, path, u, COV_W6, occupied_fractions=occ) == \
        pytest.approx(expected, rel=1e-10)
    assert hallucinated_reward(g, path, u, COV_W6, occupied_fractions=occ)[1] == 1

    # At 3 % occupied or less: no closure, the pendant chain's reward.
    low = np.full(2, LOOP_CLOSURE_OCCUPIED_SHARE)
    assert hallucinated_loop_closures(g, path[1:], u, low, COV_W6)[0].size == 0
    assert hallucinated_d_optimality(g, path, u, COV_W6, occupied_fractions=low) == \
        hallucinated_d_optimality(g, path, u, COV_W6)


def test_the_first_edge_is_the_one_to_the_lowest_neighbour():
    # networkx's copy orders a node's neighbours by index: node 30's first edge is its loop
    # closure from node 5, not its odometry edge from 29; node 0's is its edge to node 1.
    g = PoseGraph()
    for k in range(31):
        g.add_node([0.1 * k, 0.0, 0.0])
    for k in range(1, 31):
        g.add_edge(k - 1, k, [0.1, 0.0, 0.0], np.eye(3) * k)
    g.add_edge(5, 30, [0.0, 0.0, 0.0], np.eye(3) * 99.0, "loop")
    info, has = first_edge_information(g)
    assert has.all()
    np.testing.assert_array_equal(info[0], np.eye(3) * 1)
    np.testing.assert_array_equal(info[7], np.eye(3) * 7)
    np.testing.assert_array_equal(info[30], np.eye(3) * 99.0)
    np.testing.assert_array_equal(info[5], np.eye(3) * 5)  # its own lower neighbour, 4
    assert not first_edge_information(one_node())[1].any()


def one_node():
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    return g


def test_closures_reach_back_only_more_than_20_ids_and_may_join_new_nodes():
    # A path once round a 6 m circle (37.7 m, counter-clockwise) and 7.5 m on: the second
    # lap's nodes, heading as the first lap's did, overlap them and close loops with them.
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    g.add_node([0.5, 0.0, 0.0])
    g.add_edge(0, 1, [0.5, 0.0, 0.0], np.diag([10.0, 20.0, 30.0]))
    t = np.linspace(0.0, 2 * math.pi, 2001)[:-1]
    loop = np.column_stack([0.5 + 6 * np.sin(t), 6 - 6 * np.cos(t)])  # a 37.7 m circle, CCW
    path = np.vstack([loop, loop[:400]])  # once round and on: the second lap meets the first
    idx = path_node_indices(path, node_spacing_m=1.0)
    m = len(idx)
    u, occ = np.zeros(m), np.full(m, 0.2)
    li, lj, _ = hallucinated_loop_closures(g, path[idx], u, occ)
    assert len(li) > 0
    assert (li <= lj - 21).all()  # more than 20 ids back
    assert (li >= 2).any()  # some join new nodes of the first lap
    # A new node j's first edge is its chain edge, (1 + u) ODOM_COV⁻¹ / 2.
    grown = hallucinated_graph(g, path, u, occupied_fractions=occ, node_spacing_m=1.0)
    assert grown.num_closures == len(li)
    fast = hallucinated_d_optimality(g, path, u, occupied_fractions=occ, node_spacing_m=1.0)
    assert fast == pytest.approx(d_optimality(*grown[:4]), rel=1e-10)


def test_the_reward_equals_the_explicit_graph_with_and_without_closures():
    rng = np.random.default_rng(7)
    g = PoseGraph()
    # A robot that went round a 5 m square twice: 80 keyframes, closures between the laps.
    corners = np.array([[0, 0], [5, 0], [5, 5], [0, 5], [0, 0]], dtype=float)
    lap = np.vstack([np.linspace(corners[i], corners[i + 1], 10, endpoint=False)
                     for i in range(4)])
    xy = np.vstack([lap, lap + 0.1])
    heading = np.arctan2(*np.diff(np.vstack([xy, xy[:1]]), axis=0).T[::-1])
    for (x, y), th in zip(xy, heading, strict=True):
        g.add_node([x, y, th])
    for k in range(1, len(xy)):
        a = rng.normal(size=(3, 3))
        g.add_edge(k - 1, k, [0.5, 0.0, 0.0], a @ a.T + np.eye(3) * rng.uniform(1, 100))
    for i in (3, 17, 25):
        g.add_edge(i, i + 40, [0.0, 0.0, 0.0], np.diag(rng.uniform(10, 1e4, 3)), "loop")
    # A path round the square once more, 0.05 m steps, nodes every metre.
    path = np.vstack([np.linspace(corners[i], corners[i + 1], 100, endpoint=False)
                      for i in range(4)]) + 0.05
    m = len(path_node_indices(path, node_spacing_m=1.0))
    u, occ = rng.uniform(0, 1, m), rng.uniform(0.0, 0.2, m)
    grown = hallucinated_graph(g, path, u, occupied_fractions=occ, node_spacing_m=1.0)
    assert grown.num_closures > 0
    assert hallucinated_d_optimality(g, path, u, occupied_fractions=occ, node_spacing_m=1.0) \
        == pytest.approx(d_optimality(*grown[:4]), rel=1e-10)
    plain = hallucinated_graph(g, path, u, node_spacing_m=1.0)
    assert plain.num_closures == 0
    reward = hallucinated_d_optimality(g, path, u, node_spacing_m=1.0)
    assert reward == pytest.approx(d_optimality(*plain[:4]), rel=1e-10)
    # The closures add spanning trees: a larger reward than the pendant chain's.
    assert d_optimality(*grown[:4]) > reward


def test_occupied_share_of_a_disc_by_hand():
    cells = np.full((5, 5), FREE, dtype=np.int8)
    cells[0, :] = OCCUPIED  # the bottom row
    cells[4, :] = UNKNOWN
    grid = OccupancyGrid(cells, 1.0, (0.0, 0.0))
    # A disc of radius 1 cell around the centre cell (2, 2): 5 cells, none occupied; around
    # (1, 2): (0, 2) occupied, 1 of 5.
    u, occ = unknown_and_occupied_fractions(grid, np.array([[2.5, 2.5], [2.5, 1.5]]), 1.0)
    np.testing.assert_allclose(occ, [0.0, 0.2])
    np.testing.assert_allclose(u, unknown_fraction(grid, np.array([[2.5, 2.5], [2.5, 1.5]]),
                                                   1.0))
    # Off the grid counts as unknown, not occupied: around (-1, 0), four cells off the grid
    # and (0, 0), occupied.
    u, occ = unknown_and_occupied_fractions(grid, np.array([[0.5, -0.5]]), 1.0)
    np.testing.assert_allclose(occ, [0.2])
    np.testing.assert_allclose(u, [0.8])


# ------------------------------------------------------------------- (d) the settings


def test_the_settings_and_their_ranges():
    config = EnvConfig.from_kwargs(profile="ahmed2024")
    assert config.unknown_cost == math.inf and config.planner_window_m == 45.0
    assert config.hallucination_node_spacing_m == 0.5 and config.hallucination_loop_closures
    default = EnvConfig.from_kwargs()
    assert default.unknown_cost == 2.0 and default.planner_window_m is None
    assert default.hallucination_node_spacing_m is None
    assert default.hallucination_loop_closures is False
    assert EnvConfig.from_kwargs(unknown_cost=float("inf")).unknown_cost == math.inf
    for bad in (-math.inf, math.nan, 0.5, 2000.0):
        with pytest.raises(ConfigError, match=r"unknown_cost"):
            EnvConfig.from_kwargs(unknown_cost=bad)
    with pytest.raises(ConfigError, match=r"\[1.0, 1000.0\] or inf"):
        EnvConfig.from_kwargs(unknown_cost=0.5)
    with pytest.raises(ConfigError, match="True or False"):
        EnvConfig.from_kwargs(hallucination_loop_closures=1)
    with pytest.raises(ConfigError, match="planner_window_m"):
        EnvConfig.from_kwargs(planner_window_m=0.0)
    with pytest.raises(ConfigError, match="hallucination_node_spacing_m"):
        EnvConfig.from_kwargs(hallucination_node_spacing_m=-1.0)
    assert EnvConfig.from_kwargs(hallucination_loop_closures=np.bool_(True)) \
        .hallucination_loop_closures is True


# ------------------------------------------------------- (e) window and unknown, in an env


def corridor_env(tmp_path, free_to_x_m=None, **settings):
    """One robot at (5, 1.5) heading east in a 60 m x 3 m corridor, its map made to know the
    corridor (free inside, walls at its sides) up to x = ``free_to_x_m`` (all of it: None),
    unknown beyond."""
    cells = np.full((64, 1204), UNKNOWN, dtype=np.int8)  # outside the building: unknown
    cells[2:-2, 2:-2] = OCCUPIED
    cells[3:-3, 3:-3] = FREE
    yaml = save_map(OccupancyGrid(cells, 0.05, (-0.1, -0.1)), tmp_path / "corridor.yaml")
    env = acslam_env.parallel_env(map=str(yaml), num_robots=1, max_time_s=30.0,
                                  start_poses=[(5.0, 1.5, 0.0)], **settings)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    robot = sim.robots[0]
    lmap = robot.map
    rows, cols = lmap.evidence.shape
    rc = np.stack(np.mgrid[0:rows, 0:cols], axis=-1).reshape(-1, 2)
    world = transform_points(robot.world_from_local,
                             cell_to_world(rc, lmap.resolution_m, lmap.origin_xy_m))
    inside = ((world[:, 0] > 0) & (world[:, 0] < 60) & (world[:, 1] > 0) & (world[:, 1] < 3))
    wall = inside & ((world[:, 1] < 0.05) | (world[:, 1] > 2.95))
    known = inside & (world[:, 0] <= (60 if free_to_x_m is None else free_to_x_m))
    evidence = np.zeros(rows * cols, dtype=np.int32)
    evidence[known] = 4 * FREE_BELOW
    evidence[known & wall] = 4 * OCC_ABOVE
    lmap.evidence[:] = evidence.reshape(rows, cols)
    lmap.seen_box[:] = (0, 0, rows, cols)
    lmap.version += 1
    robot.est_pose = np.zeros(3)  # at its start, exactly
    return env


def test_points_outside_the_45_m_window_are_unreachable_and_get_minus_inf(tmp_path):
    # The robot at x = 5: x = 27 is 22 m ahead (inside), x = 28 is 23 m (outside the 22.5 m).
    xy = np.array([[27.0, 1.5], [28.0, 1.5], [5.0, 1.5 + 0.0]])
    env = corridor_env(tmp_path, planner_window_m=45.0)
    sim, server = env.unwrapped.sim, env.unwrapped.server
    plan = sim.navigator.plan(sim.robots[0], xy)
    assert np.isfinite(plan.lengths_m[0]) and np.isinf(plan.lengths_m[1])
    assert plan.lengths_m[0] == pytest.approx(22.0, abs=0.5)
    # The path stays in the window: every cell within 22.5 m of the robot along x and y.
    robot = sim.robots[0]
    path = sim.navigator.path_rc(plan, 0)
    lmap = robot.map
    cells_xy = cell_to_world(path, lmap.resolution_m, lmap.crop_origin(*plan.offset_rc))
    assert (np.abs(cells_xy - robot.est_pose[:2]) <= 22.5).all()
    R = server.reward_matrix("robot_0", xy)
    assert np.isfinite(R[0, 0]) and np.isneginf(R[1, 0])
    # Without the window, both are reachable.
    env = corridor_env(tmp_path)
    plan = env.unwrapped.sim.navigator.plan(env.unwrapped.sim.robots[0], xy)
    assert np.isfinite(plan.lengths_m).all()
    # Every point outside: an empty search.
    env = corridor_env(tmp_path, planner_window_m=10.0)
    plan = env.unwrapped.sim.navigator.plan(env.unwrapped.sim.robots[0], xy[:2])
    assert np.isinf(plan.lengths_m).all() and (plan.reached_rc == -1).all()


def test_unknown_space_refused_with_an_infinite_unknown_cost(tmp_path):
    # The map knows the corridor up to x = 15; x = 20 lies 5 m into unknown space, x = 15.3
    # on its edge (a frontier), within the goal tolerance of a free cell.
    xy = np.array([[20.0, 1.5], [15.3, 1.5], [10.0, 1.5]])
    open_env = corridor_env(tmp_path, free_to_x_m=15.0)
    plan = open_env.unwrapped.sim.navigator.plan(open_env.unwrapped.sim.robots[0], xy)
    assert np.isfinite(plan.lengths_m).all()
    env = corridor_env(tmp_path, free_to_x_m=15.0, unknown_cost=math.inf)
    sim, server = env.unwrapped.sim, env.unwrapped.server
    plan = sim.navigator.plan(sim.robots[0], xy)
    assert np.isinf(plan.lengths_m[0]) and np.isfinite(plan.lengths_m[1:]).all()
    R = server.reward_matrix("robot_0", xy)
    assert np.isneginf(R[0, 0]) and np.isfinite(R[1:, 0]).all()
    # The path to the frontier crosses no unknown cell (no window: the plan's crop is the
    # planning grid's).
    path = sim.navigator.path_rc(plan, 1)
    grid = sim.navigator.plan_grid(sim.robots[0])
    assert (grid.cells[path[:, 0], path[:, 1]] != UNKNOWN).all()


# --------------------------------------------------------------- (f) the server's reward


def test_the_servers_reward_with_closures_is_the_explicit_graphs():
    env = acslam_env.parallel_env(map="small", num_robots=1, max_time_s=240.0,
                                  hallucination_loop_closures=True,
                                  hallucination_node_spacing_m=0.5)
    obs, infos = env.reset(seed=0)
    coordinator = policies.make("frontier")
    coordinator.reset(env)
    sim, server = env.unwrapped.sim, env.unwrapped.server
    while env.agents and sim.robots[0].slam.graph.num_nodes < 60:
        obs, _, _, _, infos = env.step(coordinator.act(obs, infos))
    robot = sim.robots[0]
    graph = robot.slam.graph
    assert graph.num_nodes >= 30
    # Points: the candidates and the robot's own older keyframes (paths back through mapped,
    # walled space, where closures are hallucinated).
    keyframes = transform_points(robot.world_from_local, graph.poses[: graph.num_nodes - 25, :2])
    xy = np.vstack([server.merged_points(), keyframes[::5]])
    R = server.reward_matrix("robot_0", xy)
    assert server.hallucinated_closures > 0
    lmap = robot.map
    plan = sim.navigator.plan(robot, xy)
    grid = lmap.to_grid()
    origin = lmap.crop_origin(*plan.offset_rc)
    for k in range(len(xy)):
        if not np.isfinite(plan.lengths_m[k]):
            assert np.isneginf(R[k, 0])
            continue
        path_rc = planning.extract_path(plan.parent, plan.reached_rc[k], plan.start_rc)
        path = cell_to_world(path_rc, lmap.resolution_m, origin)
        nodes = path[path_node_indices(path, node_spacing_m=0.5)]
        u, occ = unknown_and_occupied_fractions(grid, nodes, 1.5)
        grown = hallucinated_graph(graph, path, u, occupied_fractions=occ, node_spacing_m=0.5)
        assert R[k, 0] == pytest.approx(d_optimality(*grown[:4]), rel=1e-10)
