"""Frames of the merged map with the robots on it, drawn with OpenCV.

Colours: free white, unknown grey, occupied black; each robot has its colour: a filled disc at
its true pose with a heading tick, a ring at its estimated pose, its trajectory, its planned
path (thin) and its goal (a cross), its pose graph (keyframes joined by odometry edges in its
colour, loop-closure edges in red); candidates are small orange dots.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from acslam_env.geometry import transform_points
from acslam_env.world import FREE, OCCUPIED, OccupancyGrid

if TYPE_CHECKING:
    from acslam_env.robot import Robot
    from acslam_env.simulation import Simulation

ROBOT_COLOURS = [  # RGB, colour-blind friendly (Okabe & Ito)
    (0, 114, 178),
    (213, 94, 0),
    (0, 158, 115),
    (204, 121, 167),
    (86, 180, 233),
    (230, 159, 0),
    (240, 228, 66),
    (0, 0, 0),
]
CANDIDATE_COLOUR = (255, 140, 0)
LOOP_EDGE_COLOUR = (220, 0, 0)
MIN_FRAME_SIDE_PX = 480


def map_image(cells: np.ndarray) -> np.ndarray:
    """int8 cells -> uint8 image: free 255, unknown 128, occupied 0 (same row order)."""
    image = np.full(cells.shape, 128, dtype=np.uint8)
    image[cells == FREE] = 255
    image[cells == OCCUPIED] = 0
    return image


def _canvas(grid: OccupancyGrid):
    """An RGB image of a grid, upscaled, and the world -> pixel map for drawing on it."""
    grey = map_image(grid.cells)
    grey[grey == 128] = 200
    scale = max(1, int(np.ceil(MIN_FRAME_SIDE_PX / min(grey.shape))))
    frame = cv2.resize(
        cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB),
        None,
        fx=scale,
        fy=scale,
        interpolation=cv2.INTER_NEAREST,
    )

    def px(xy: np.ndarray) -> np.ndarray:
        """Points (N, 2) of the grid's frame -> pixel (x, y), before the final flip."""
        cells = (np.asarray(xy).reshape(-1, 2) - grid.origin_xy_m) / grid.resolution_m
        return np.round(cells * scale).astype(np.int32)

    return frame, px, scale


def _draw_graph(frame: np.ndarray, px, robot: Robot, to_frame: np.ndarray, colour) -> None:
    graph = robot.slam.graph
    nodes = px(transform_points(to_frame, graph.poses[:, :2]))
    loops = graph.edge_is_loop
    for i, j in zip(graph.edge_i[loops], graph.edge_j[loops], strict=True):
        cv2.line(frame, tuple(map(int, nodes[i])), tuple(map(int, nodes[j])), LOOP_EDGE_COLOUR, 1)
    cv2.polylines(frame, [nodes], False, colour, 1)
    for p in nodes:
        cv2.circle(frame, (int(p[0]), int(p[1])), 1, colour, -1)


def draw_robot_map(sim: Simulation, index: int, margin_cells: int = 20) -> np.ndarray:
    """Robot ``index``'s own map in its own frame, cropped to what it has seen, with its pose
    graph and estimated pose."""
    robot = sim.robots[index]
    lmap = robot.map
    frame, px, scale = _canvas(lmap.crop_grid(lmap.crop_box(margin_cells)))
    colour = ROBOT_COLOURS[index % len(ROBOT_COLOURS)]
    _draw_graph(frame, px, robot, np.zeros(3), colour)
    est = robot.est_pose
    radius_px = max(2, round(sim.config.robot_radius_m / lmap.resolution_m * scale))
    cv2.circle(frame, tuple(int(v) for v in px(est[:2])[0]), radius_px, colour, -1)
    return np.ascontiguousarray(frame[::-1])


def draw_frame(sim: Simulation, merged: OccupancyGrid, candidates_xy_m: np.ndarray) -> np.ndarray:
    """An (H, W, 3) uint8 RGB frame of the merged map, north up."""
    frame, px, scale = _canvas(merged)

    radius_px = max(2, round(sim.config.robot_radius_m / merged.resolution_m * scale))
    for robot in sim.robots:
        colour = ROBOT_COLOURS[robot.index % len(ROBOT_COLOURS)]
        if len(robot.trajectory) > 1:
            cv2.polylines(frame, [px(np.array(robot.trajectory))], False, colour, 1)
        frame_pose = robot.world_from_local
        _draw_graph(frame, px, robot, frame_pose, colour)
        if len(robot.waypoints):
            path = transform_points(frame_pose, robot.waypoints)
            cv2.polylines(frame, [px(path)], False, colour, 1, lineType=cv2.LINE_AA)
        if robot.goal_world_xy_m is not None:
            g = tuple(int(v) for v in px(robot.goal_world_xy_m)[0])
            cv2.drawMarker(frame, g, colour, cv2.MARKER_TILTED_CROSS, 4 * radius_px, 2)
        true = robot.true_pose
        centre = tuple(int(v) for v in px(true[:2])[0])
        cv2.circle(frame, centre, radius_px, colour, -1, lineType=cv2.LINE_AA)
        tip = true[:2] + 2.0 * sim.config.robot_radius_m * np.array(
            [np.cos(true[2]), np.sin(true[2])]
        )
        cv2.line(frame, centre, tuple(int(v) for v in px(tip)[0]), colour, 2)
        est = robot.est_world_pose
        cv2.circle(
            frame,
            tuple(int(v) for v in px(est[:2])[0]),
            radius_px + 2,
            colour,
            1,
            lineType=cv2.LINE_AA,
        )
    for p in px(candidates_xy_m):
        cv2.circle(frame, (int(p[0]), int(p[1])), max(2, scale), CANDIDATE_COLOUR, -1)
    return np.ascontiguousarray(frame[::-1])
