"""The RRT frontier detectors of rrt_exploration (a global and a local tree per robot).

H. Umari and S. Mukhopadhyay, "Autonomous robotic exploration based on multiple rapidly-exploring
randomized trees", IROS 2017; the ROS package rrt_exploration (``src/global_rrt_detector.cpp``,
``src/local_rrt_detector.cpp``, ``src/functions.cpp``). Each iteration, as there:

1. Sample a point uniformly (here over the grid's extent; the original over a rectangle the user
   clicks in RViz).
2. ``Nearest``: the tree's vertex closest to it (brute force, as the original).
3. ``Steer``: a new point at most ``eta`` from that vertex, towards the sample.
4. ``ObstacleFree``: walk the segment vertex -> new point on the map. An UNKNOWN cell first ->
   a frontier point there (the original returns -1 and the point where the walk stopped);
   an OCCUPIED cell -> rejected (0); only FREE cells -> the new point joins the tree (1).
5. On a frontier point the *local* detector clears its tree and restarts it at the robot's
   current position, so it keeps looking near the robot; the *global* detector keeps its tree
   (it is not extended to the frontier point either), so it covers the whole map.

Differences from the original, each for a reason:

- The walk visits every cell the segment crosses (the Amanatides & Woo cell walk of
  :mod:`acslam_env.world.raycast`) instead of sampling it every ``resolution`` metres: a point
  sample can slip through the corner where two diagonal wall cells touch, and ragged lidar walls
  are full of those. The vertex's own cell is not checked (the original's first sample is one
  step along, too). The frontier point is the middle of the segment's stretch inside the first
  UNKNOWN cell, so it always lies in an UNKNOWN cell, within ``eta`` of a tree vertex.
- Cells outside the grid block the segment (the original reads out of bounds): a frontier point
  must be a place on the map that a planner can use. Any cell value other than FREE / UNKNOWN
  counts as an obstacle, as in :mod:`acslam_env.frontiers.opencv_detector`.
- Trees are capped at ``max_vertices`` (the original grows without bound and its ``Nearest``
  slows down with it): a tree that is full restarts at the robot's position, which for the local
  detector is what a frontier does anyway, and for the global one regrows it from where the
  robot now is.
- Random numbers come from the ``numpy.random.Generator`` passed in (the original seeds a
  Mersenne Twister with a constant), so a seed reproduces a run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from acslam_env.errors import ConfigError
from acslam_env.world.grid import FREE, UNKNOWN, OccupancyGrid
from acslam_env.world.raycast import next_cell, segment_walk, t_exit

__all__ = ["RRTFrontierDetector"]

# ObstacleFree's outcomes, as the original's return codes.
_BLOCKED = 0
_CLEAR = 1
_FRONTIER = -1

DEFAULT_MAX_VERTICES = 5000  # cap on a tree's size [vertices]; keeps Nearest at a few µs


@njit(cache=True)
def _obstacle_free(cells, resolution_m, origin_x, origin_y, x0, y0, x1, y1, out_xy):
    """Walk the segment (x0, y0) -> (x1, y1) [m] cell by cell (Amanatides & Woo).

    Returns _CLEAR, _BLOCKED or _FRONTIER; on _FRONTIER, ``out_xy`` holds the middle of the
    segment's stretch in the first UNKNOWN cell [m].
    """
    rows, cols = cells.shape
    # t in [0, 1] along the segment, in cell units; the vertex's own cell is not checked.
    walk, remaining = segment_walk(
        (x0 - origin_x) / resolution_m,
        (y0 - origin_y) / resolution_m,
        (x1 - x0) / resolution_m,
        (y1 - y0) / resolution_m,
    )
    while remaining > 0:
        remaining -= 1
        walk, t_enter = next_cell(walk)
        if t_enter > 1.0:  # rounding: the end point lies on the boundary just crossed
            break
        if walk.x < 0 or walk.x >= cols or walk.y < 0 or walk.y >= rows:
            return _BLOCKED
        value = cells[walk.y, walk.x]
        if value == UNKNOWN:
            t_mid = 0.5 * (t_enter + min(t_exit(walk), 1.0))
            out_xy[0] = x0 + t_mid * (x1 - x0)
            out_xy[1] = y0 + t_mid * (y1 - y0)
            return _FRONTIER
        if value != FREE:
            return _BLOCKED
    return _CLEAR


@njit(cache=True)
def _grow(
    vertices,
    parents,
    count,
    samples,
    cells,
    resolution_m,
    origin_x,
    origin_y,
    eta,
    local,
    robot_x,
    robot_y,
    frontiers,
    found_at,
):
    """Run one RRT iteration per sample; returns (vertex count, number of frontier points).

    ``vertices`` (capacity, 2) and ``parents`` (capacity,) are filled in place up to the
    returned count; ``frontiers`` (len(samples), 2) receives the frontier points in order, and
    ``found_at`` (len(samples),) the index of the iteration that found each.
    """
    capacity = vertices.shape[0]
    n_frontiers = 0
    point = np.empty(2)
    for i in range(samples.shape[0]):
        sx = samples[i, 0]
        sy = samples[i, 1]
        # Nearest (brute force; the trees are capped).
        best = 0
        best_d2 = np.inf
        for j in range(count):
            ddx = vertices[j, 0] - sx
            ddy = vertices[j, 1] - sy
            d2 = ddx * ddx + ddy * ddy
            if d2 < best_d2:
                best_d2 = d2
                best = j
        nx = vertices[best, 0]
        ny = vertices[best, 1]
        # Steer.
        dist = np.sqrt(best_d2)
        if dist <= eta:
            qx = sx
            qy = sy
        else:
            qx = nx + eta * (sx - nx) / dist
            qy = ny + eta * (sy - ny) / dist
        outcome = _obstacle_free(cells, resolution_m, origin_x, origin_y, nx, ny, qx, qy, point)
        restart = False
        if outcome == _FRONTIER:
            frontiers[n_frontiers, 0] = point[0]
            frontiers[n_frontiers, 1] = point[1]
            found_at[n_frontiers] = i
            n_frontiers += 1
            restart = local
        elif outcome == _CLEAR:
            if count < capacity:
                vertices[count, 0] = qx
                vertices[count, 1] = qy
                parents[count] = best
                count += 1
            else:
                restart = True
        if restart:
            vertices[0, 0] = robot_x
            vertices[0, 1] = robot_y
            parents[0] = -1
            count = 1
    return count, n_frontiers


class RRTFrontierDetector:
    """One rapidly-exploring random tree that reports frontier points (global or local).

    Each robot owns one global and one local detector, as in rrt_exploration. Points are in the
    frame of the grid passed to :meth:`step` (the robot's map frame), in metres.

    Args:
        eta_m: steering step [m]: the longest edge a new vertex may add (rrt_exploration's
            ``eta``; its launch files use 0.5 to 1.0 m for the local tree and larger values for
            the global one); > 0.
        local: True for the local detector (its tree restarts at the robot after each frontier
            point), False for the global one (its tree keeps growing).
        rng: the generator every sample is drawn from.
        max_vertices: cap on the tree's size; a full tree restarts at the robot's position;
            >= 2.

    A fresh detector has an empty tree; :meth:`reset` roots it, and :meth:`step` roots an empty
    tree at the robot's position.
    """

    def __init__(
        self,
        eta_m: float,
        local: bool,
        rng: np.random.Generator,
        *,
        max_vertices: int = DEFAULT_MAX_VERTICES,
    ) -> None:
        if not (np.isfinite(eta_m) and eta_m > 0.0):
            raise ConfigError(f"eta_m must be a finite number > 0 [m], got {eta_m}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if not (int(max_vertices) == max_vertices and max_vertices >= 2):
            raise ConfigError(f"max_vertices must be an integer >= 2, got {max_vertices}")
        self._eta_m = float(eta_m)
        self._local = bool(local)
        self._rng = rng
        self._vertices = np.zeros((int(max_vertices), 2), np.float64)
        self._parents = np.full(int(max_vertices), -1, np.int64)
        self._count = 0

    @property
    def eta_m(self) -> float:
        """Steering step [m]."""
        return self._eta_m

    @property
    def local(self) -> bool:
        """Whether this is the local detector (restarts at the robot after a frontier)."""
        return self._local

    @property
    def max_vertices(self) -> int:
        """Cap on the tree's size [vertices]."""
        return self._vertices.shape[0]

    @property
    def num_vertices(self) -> int:
        """Vertices in the tree now (0 before the first reset or step)."""
        return self._count

    @property
    def vertices(self) -> np.ndarray:
        """float64 (N, 2) vertex positions (x, y) [m]; vertex 0 is the root. A copy."""
        return self._vertices[: self._count].copy()

    @property
    def parents(self) -> np.ndarray:
        """int64 (N,) index of each vertex's parent; -1 for the root. A copy."""
        return self._parents[: self._count].copy()

    def edges(self) -> np.ndarray:
        """float64 (N - 1, 2, 2) the tree's edges as (parent xy, child xy) [m], for drawing."""
        if self._count < 2:
            return np.zeros((0, 2, 2), np.float64)
        child = np.arange(1, self._count)
        return np.stack([self._vertices[self._parents[child]], self._vertices[child]], axis=1)

    def reset(self, root_xy_m: np.ndarray) -> None:
        """Clear the tree and root it at ``root_xy_m`` (x, y) [m] (the robot's start)."""
        root = np.asarray(root_xy_m, np.float64).reshape(-1)
        if root.shape != (2,) or not np.all(np.isfinite(root)):
            raise ValueError(f"root_xy_m must be a finite (x, y) pair [m], got {root_xy_m!r}")
        self._vertices[0] = root
        self._parents[0] = -1
        self._count = 1

    def step(self, grid: OccupancyGrid, robot_xy_m: np.ndarray, iterations: int) -> np.ndarray:
        """Grow the tree for ``iterations`` samples on ``grid``: the points of
        :meth:`step_found`, without the iterations that found them."""
        return self.step_found(grid, robot_xy_m, iterations)[0]

    def step_found(
        self, grid: OccupancyGrid, robot_xy_m: np.ndarray, iterations: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Grow the tree for ``iterations`` samples on ``grid``.

        Args:
            grid: the robot's current map (its frame is the frame of every point here).
            robot_xy_m: the robot's (x, y) [m] in that frame: where the local tree restarts,
                where a full tree restarts, and the root of an empty tree.
            iterations: number of RRT iterations (samples); >= 0.

        Returns:
            float64 (K, 2) the frontier points (x, y) [m] found in these iterations, in the
            order found (the same region is reported again and again, as in the original; a
            filter such as rrt_exploration's mean-shift clustering reduces them), (0, 2) when
            there is none; and int64 (K,) the iteration (0 .. ``iterations`` - 1) that found
            each, from which a caller can date the points as the detector publishes them.
        """
        if not (int(iterations) == iterations and iterations >= 0):
            raise ConfigError(f"iterations must be an integer >= 0, got {iterations}")
        robot = np.asarray(robot_xy_m, np.float64).reshape(-1)
        if robot.shape != (2,) or not np.all(np.isfinite(robot)):
            raise ValueError(f"robot_xy_m must be a finite (x, y) pair [m], got {robot_xy_m!r}")
        if self._count == 0:
            self.reset(robot)
        iterations = int(iterations)
        width_m, height_m = grid.size_m
        origin = np.asarray(grid.origin_xy_m, np.float64)
        # All samples in one draw: uniform over [origin, origin + size) per axis.
        samples = origin + self._rng.random((iterations, 2)) * np.array([width_m, height_m])
        frontiers = np.empty((iterations, 2), np.float64)
        found_at = np.empty(iterations, np.int64)
        self._count, n_frontiers = _grow(
            self._vertices,
            self._parents,
            self._count,
            samples,
            np.ascontiguousarray(grid.cells),
            float(grid.resolution_m),
            float(origin[0]),
            float(origin[1]),
            self._eta_m,
            self._local,
            float(robot[0]),
            float(robot[1]),
            frontiers,
            found_at,
        )
        return frontiers[:n_frontiers].copy(), found_at[:n_frontiers].copy()
