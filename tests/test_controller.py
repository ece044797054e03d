"""Placed's controller as the ahmed2024 profile runs it: its settings, the planner's window and
its refusal of unknown space, and the server's reward with hallucinated loop closures. The node
spacing and the closures themselves are tested by hand in ``test_reward_chain.py`` and
``test_reward_closures.py``.
"""

import math

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env import planning
from acslam_env.config import EnvConfig
from acslam_env.errors import ConfigError
from acslam_env.frontiers import unknown_and_occupied_fractions
from acslam_env.geometry import transform_points
from acslam_env.reward import RewardSpec, hallucinated_graph, path_node_indices
from acslam_env.slam.d_optimality import d_optimality
from acslam_env.slam.occupancy import FREE_BELOW, OCC_ABOVE
from acslam_env.world import OccupancyGrid, cell_to_world
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN
from acslam_env.world.map_loader import save_map
from known_map import give_map, map_cells_world_xy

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
    assert (
        EnvConfig.from_kwargs(
            hallucination_loop_closures=np.bool_(True)
        ).hallucination_loop_closures
        is True
    )


# ------------------------------------------------------- (e) window and unknown, in an env


def corridor_env(tmp_path, free_to_x_m=None, **settings):
    """One robot at (5, 1.5) heading east in a 60 m x 3 m corridor, its map made to know the
    corridor (free inside, walls at its sides) up to x = ``free_to_x_m`` (all of it: None),
    unknown beyond. The planner at the map's resolution, as navfn (the lengths are exact)."""
    settings = {"planner_resolution_m": None, **settings}
    cells = np.full((64, 1204), UNKNOWN, dtype=np.int8)  # outside the building: unknown
    cells[2:-2, 2:-2] = OCCUPIED
    cells[3:-3, 3:-3] = FREE
    yaml = save_map(OccupancyGrid(cells, 0.05, (-0.1, -0.1)), tmp_path / "corridor.yaml")
    env = acslam_env.parallel_env(
        map=str(yaml), num_robots=1, max_time_s=30.0, start_poses=[(5.0, 1.5, 0.0)], **settings
    )
    env.reset(seed=0)
    robot = env.unwrapped.sim.robots[0]
    world = map_cells_world_xy(robot)
    inside = (world[:, 0] > 0) & (world[:, 0] < 60) & (world[:, 1] > 0) & (world[:, 1] < 3)
    wall = inside & ((world[:, 1] < 0.05) | (world[:, 1] > 2.95))
    known = inside & (world[:, 0] <= (60 if free_to_x_m is None else free_to_x_m))
    evidence = np.zeros(len(world), dtype=np.int32)
    evidence[known] = 4 * FREE_BELOW
    evidence[known & wall] = 4 * OCC_ABOVE
    give_map(robot, evidence)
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
    env = acslam_env.parallel_env(
        map="small",
        num_robots=1,
        max_time_s=240.0,
        hallucination_loop_closures=True,
        hallucination_node_spacing_m=0.5,
        planner_resolution_m=None,  # the explicit graphs' paths: at the map's resolution
    )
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
        grown = hallucinated_graph(
            graph, path, u, RewardSpec(node_spacing_m=0.5), occupied_fractions=occ
        )
        assert R[k, 0] == pytest.approx(d_optimality(*grown[:4]), rel=1e-10)
