"""The reward matrix R = [reward, x, y] of one robot and a set of points: the reward's entry point.

References: M. F. Ahmed et al., "Efficient Frontier Management for Collaborative Active SLAM",
MFI 2024 (the matrix, Eq. 1); J. A. Placed, J. A. Castellanos, IROS 2021 (the reward).

On the robot's own map and pose graph: the cell path of its plan to each reached point, in the
robot's frame; the hallucinated nodes along it (``path_node_indices``), each chain edge's
information scaled by 1 + u, u the unknown fraction of the robot's map within
``RewardSpec.info_radius_m`` of the node; with ``RewardSpec.loop_closures``, Placed's
hallucinated loop closures where more than 3 % of that disc is occupied; the reward is the
D-optimality of the grown graph (``acslam_env.reward.chain``). The ``"entropy"`` variant adds
the multi-robot code's ray-entropy and distance terms (``acslam_env.reward.entropy``).

The server (``acslam_env.server``) calls ``reward_matrix`` and charges its clock for it; this
module counts nothing and keeps no state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from acslam_env.frontiers import unknown_and_occupied_fractions, unknown_fraction
from acslam_env.geometry import inverse, transform_points
from acslam_env.reward.chain import graph_cache, hallucinated_reward, path_node_indices
from acslam_env.reward.entropy import entropy_variant_reward, mean_ray_entropy
from acslam_env.reward.spec import RewardSpec
from acslam_env.world import cell_to_world

if TYPE_CHECKING:
    from acslam_env.navigation import Navigator, Plan
    from acslam_env.robot import Robot

__all__ = ["RewardMatrix", "reward_matrix"]


class RewardMatrix(NamedTuple):
    """``reward_matrix``'s answer.

    Attributes:
        matrix: float64 (K, 3): the reward of each point (``-inf`` where the robot's map has no
            path to it), then its x and y [m] as given.
        hallucinated_nodes: the pose-graph nodes hallucinated for the K points, in all.
        hallucinated_closures: the loop closures hallucinated for them, in all.
    """

    matrix: np.ndarray
    hallucinated_nodes: int
    hallucinated_closures: int


def reward_matrix(
    robot: Robot, navigator: Navigator, plan: Plan, xy_m: np.ndarray, spec: RewardSpec
) -> RewardMatrix:
    """R = [reward, x, y]: the robot's reward of each world point (see the module docstring).

    Args:
        robot: the robot, its own map, pose graph and estimated pose.
        navigator: its planner (the paths of ``plan`` and the crop of the map it searched).
        plan: ``navigator.plan(robot, xy_m)``, or the same search for these points.
        xy_m: (K, 2) points in the world frame [m].
        spec: the reward's settings.
    """
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    out = np.empty((len(xy), 3))
    out[:, 0] = -np.inf
    out[:, 1:] = xy
    spann, nodes, closures = _placed_rewards(robot, navigator, plan, len(xy), spec)
    ok = np.isfinite(spann)
    out[ok, 0] = spann[ok]
    if spec.variant == "entropy":
        _add_entropy_terms(robot, xy, out)
    return RewardMatrix(out, nodes, closures)


def _placed_rewards(
    robot: Robot, navigator: Navigator, plan: Plan, num_points: int, spec: RewardSpec
) -> tuple[np.ndarray, int, int]:
    """(K,) D-optimality rewards (-inf: unreachable), the nodes and the closures hallucinated
    in all."""
    lmap = robot.map
    origin = lmap.crop_origin(*plan.offset_rc)
    paths: list[tuple[int, np.ndarray, np.ndarray]] = []
    for k in np.flatnonzero(np.isfinite(plan.lengths_m)).tolist():
        path_rc = navigator.path_rc(plan, k)
        if len(path_rc) == 0:
            continue
        path_xy = cell_to_world(path_rc, lmap.resolution_m, origin)  # the robot's frame
        nodes_xy = path_xy[
            path_node_indices(path_xy, spec.path_points_per_node, spec.node_spacing_m)
        ]
        paths.append((k, path_xy, nodes_xy))
    rewards = np.full(num_points, -np.inf)
    if not paths:
        return rewards, 0, 0
    # The unknown fraction on the seen crop of the robot's map is the one on its whole map
    # (``to_grid()``): every cell outside the seen box has log-odds 0, UNKNOWN, and
    # ``unknown_fraction`` counts cells off the grid as UNKNOWN too (so not as occupied).
    grid = navigator.plan_grid(robot)  # the plan's crop
    nodes = np.concatenate([nodes_xy for _, _, nodes_xy in paths])
    if spec.loop_closures:
        u_all, occ_all = unknown_and_occupied_fractions(grid, nodes, spec.info_radius_m)
    else:
        u_all, occ_all = unknown_fraction(grid, nodes, spec.info_radius_m), None
    graph = robot.slam.graph
    cache = graph_cache(graph, spec.loop_closures)
    start, closures = 0, 0
    for k, path_xy, nodes_xy in paths:
        u = u_all[start : start + len(nodes_xy)]
        occ = None if occ_all is None else occ_all[start : start + len(nodes_xy)]
        start += len(nodes_xy)
        rewards[k], num_closures = hallucinated_reward(
            graph, path_xy, u, spec, occupied_fractions=occ, cache=cache
        )
        closures += num_closures
    return rewards, len(nodes), closures


def _add_entropy_terms(robot: Robot, xy: np.ndarray, out: np.ndarray) -> None:
    """Turn the finite rewards of ``out`` into the entropy variant's, in place."""
    lmap = robot.map
    own = robot.est_pose[:2]
    local = transform_points(inverse(robot.world_from_local), xy)
    for k in np.flatnonzero(np.isfinite(out[:, 0])):
        h = mean_ray_entropy(lmap.logodds, lmap.resolution_m, lmap.origin_xy_m, own, local[k])
        d = float(np.hypot(*(local[k] - own)))
        out[k, 0] = entropy_variant_reward(out[k, 0], h, d)
