"""Giving a robot a map it did not scan: the world position of each of its map's cells, and the
evidence written in at once, all of it seen, with the robot's pose estimate at its start."""

from __future__ import annotations

import numpy as np

from acslam_env.geometry import transform_points
from acslam_env.world import cell_to_world


def map_cells_world_xy(robot) -> np.ndarray:
    """(rows * cols, 2) the world position [m] of each cell of ``robot``'s map, row-major."""
    lmap = robot.map
    rows, cols = lmap.evidence.shape
    rc = np.stack(np.mgrid[0:rows, 0:cols], axis=-1).reshape(-1, 2)
    return transform_points(
        robot.world_from_local, cell_to_world(rc, lmap.resolution_m, lmap.origin_xy_m)
    )


def give_map(robot, evidence: np.ndarray) -> None:
    """Set ``robot``'s map to ``evidence`` (rows * cols, row-major, as ``map_cells_world_xy``),
    all of it seen, as a new map version; its pose estimate at its start, exactly."""
    lmap = robot.map
    rows, cols = lmap.evidence.shape
    lmap.evidence[:] = evidence.reshape(rows, cols)
    lmap.seen_box[:] = (0, 0, rows, cols)
    lmap.version += 1
    robot.est_pose = np.zeros(3)
