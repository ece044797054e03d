"""Navigation on each robot's own map: shortest paths to candidates, goals, replanning.

A robot plans on what *its* map has seen (the seen box plus a margin), with the inflated
obstacles and a soft clearance band of ``planning.traversal_cost`` (updated from the robot's
previous plan where its map changed, ``planning.updated_traversal_cost``); one Dijkstra search
from its estimated pose gives the path to every candidate at once (``plan``). A goal is the path
to one candidate (``assign``). While it travels, its path is checked against its growing map every
``REPLAN_CHECK_PERIOD_S``; a path that new walls block is replanned to the same goal, and a goal
that became unreachable is aborted (``Navigator.blocked``, ``Navigator.replan``).

With ``planner_resolution_m`` set, a plan to several points ranks them on a coarse grid
(``planning.pool_cost``: the costs pooled onto blocks of that side, see
:mod:`acslam_env.planning.coarse` for the rule and why), with one search that stops when every
point is reached, and the assigned goal's path alone is planned at the map's resolution (an A*
search, in ``assign``). The lengths are the coarse paths' [m]; a path for the server's rewards
is the coarse path drawn on the fine grid (``path_rc``). A goal the coarse search reaches but
the fine one does not is sent with no path, and the next path check aborts it as unreachable,
as a goal that new walls cut off (so it is also blacklisted, ``blacklist_radius_m``). A plan to
one point (a replan, a one-point service call) is searched at the map's resolution.

As move_base's global planner, optionally (the ``ahmed2024`` profile): the search sees only a
square window of ``planner_window_m`` centred on the robot (its rolling global costmap), and
``unknown_cost=inf`` makes unknown cells impassable (navfn's ``allow_unknown: false``); the
robots' goals and the server's rewards use the same plans, so a point the planner cannot reach
is neither assignable nor rewarded. A goal is reached at the cheapest cell within
``goal_tolerance_m`` plus ``robot_radius_m`` of it, which for a point on the edge of the known
space is a free cell; with ``navfn_goal_tolerance_m`` set (``ahmed2024``: 0), navfn's rule
comes first: a point whose own cell (or every cell within that tolerance) is impassable is
unreachable (``navfn_accepts``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from acslam_env import planning
from acslam_env.config import EnvConfig
from acslam_env.geometry import inverse, transform_points
from acslam_env.robot import Robot
from acslam_env.slam.occupancy import OCC_ABOVE
from acslam_env.world import OccupancyGrid, world_to_cell

REPLAN_CHECK_PERIOD_S = 1.0  # how often a moving robot checks its path against its new map
PLAN_MARGIN_M = 0.05  # hard inflation beyond the robot's radius, for tracking error
PLAN_CLEARANCE_M = 0.3  # soft band beyond that where paths cost more (keeps off walls)
PLAN_CLEARANCE_COST = 4.0
PLAN_CROP_MARGIN_CELLS = 20  # unknown room around the seen box that paths may cross
_FAR_CELLS = 1 << 40  # a goal this far off the grid has no cell of its disc on it


@dataclass(frozen=True)
class FineGrid:
    """What a plan ranked on the coarse grid keeps to plan the assigned goal's path at the map's
    resolution: the fine costs it pooled, the robot's fine cell, the candidates' fine cells."""

    cost: np.ndarray  # float32 (H, W) the costs of the crop (or window) searched
    start_rc: tuple[int, int]  # the robot's cell in it
    goals_rc: np.ndarray  # (K, 2) int64 each candidate's cell in it
    factor: int  # fine cells per coarse cell side


@dataclass
class Plan:
    """One robot's shortest paths from its pose, on the crop of its map it has seen.

    ``start_rc``, ``parent`` and ``reached_rc`` are cells of the grid searched: the crop's (or
    its window's), or, when ``fine`` is set (``planner_resolution_m``), its coarse grid's."""

    offset_rc: tuple[int, int]  # crop's (row, col) in the robot's full map [fine cells]
    start_rc: tuple[int, int]  # the robot's cell in the grid searched
    parent: np.ndarray
    lengths_m: np.ndarray  # (K,) to each candidate, inf when unreachable
    reached_rc: np.ndarray  # (K, 2) cell (grid searched) where each candidate's path ends
    fine: FineGrid | None = None  # set when the candidates were ranked on the coarse grid

    def rows(self, rows: np.ndarray) -> Plan:
        """The same search, for the candidates ``rows`` only."""
        fine = None if self.fine is None else replace(self.fine, goals_rc=self.fine.goals_rc[rows])
        return Plan(
            self.offset_rc,
            self.start_rc,
            self.parent,
            self.lengths_m[rows],
            self.reached_rc[rows],
            fine,
        )


class Navigator:
    """Plans, assigns and replans robots' paths with one env's settings; holds no state (each
    robot's record keeps its own cache and timers)."""

    def __init__(self, config: EnvConfig, resolution_m: float) -> None:
        self.config = config
        self.inflation_m = config.robot_radius_m + PLAN_MARGIN_M
        self.goal_radius_cells = int(
            np.ceil((config.robot_radius_m + config.goal_tolerance_m) / resolution_m)
        )
        self.coarse_factor = _coarse_factor(config.planner_resolution_m, resolution_m)

    def plan(self, robot: Robot, goals_world_xy: np.ndarray) -> Plan:
        """Shortest paths on ``robot``'s map from its estimated pose to world points; with
        ``navfn_goal_tolerance_m`` set, a point whose cell navfn refuses (``navfn_accepts``)
        is unreachable, as the paper's controller plans each point through navfn's
        make_plan service (tolerance 0)."""
        plan = self._search(robot, goals_world_xy)
        tolerance_m = self.config.navfn_goal_tolerance_m
        if tolerance_m is None or len(plan.lengths_m) == 0:
            return plan
        cached = robot.traversal_cache
        assert cached is not None  # the search cached this map version's costs
        grid, cost = cached[1], cached[2]
        local_xy = transform_points(inverse(robot.world_from_local), goals_world_xy)
        accepted = navfn_accepts(
            cost, grid.world_to_cell(local_xy).reshape(-1, 2), tolerance_m / grid.resolution_m
        )
        plan.lengths_m = np.where(accepted, plan.lengths_m, np.inf)
        return plan

    def _search(self, robot: Robot, goals_world_xy: np.ndarray) -> Plan:
        """``plan`` without navfn's rule for the goal cells."""
        lmap = robot.map
        box = lmap.crop_box(PLAN_CROP_MARGIN_CELLS)
        cached = robot.traversal_cache
        if cached is not None and cached[0] == (lmap.version, box):
            grid, cost = cached[1], cached[2]  # the same map: the same costs
        else:
            grid = lmap.crop_grid(box)
            cost = self._traversal_cost(grid.cells, box, cached, lmap.resolution_m)
            robot.traversal_cache = ((lmap.version, box), grid, cost)
        local_xy = transform_points(inverse(robot.world_from_local), goals_world_xy)
        goals_rc = grid.world_to_cell(local_xy).reshape(-1, 2)
        start_rc = grid.world_to_cell(robot.est_pose[:2])
        start_r, start_c = (int(v) for v in np.clip(start_rc, 0, np.array(grid.cells.shape) - 1))
        start = (start_r, start_c)
        cells = grid.cells
        offset = (box[0], box[1])
        if self.config.planner_window_m is not None:
            cost, cells, offset, start, goals_rc = self._window(
                robot, grid, cost, offset, start, local_xy, goals_rc
            )
            if len(goals_rc) and (goals_rc == -_FAR_CELLS).all():  # every goal outside
                return Plan(
                    offset,
                    start,
                    np.full(cost.shape, -1, np.int32),
                    np.full(len(goals_rc), np.inf),
                    np.full((len(goals_rc), 2), -1),
                )
        if self.coarse_factor is not None and len(goals_rc) >= 2:
            cost = self._escape_start(cost, cells, start, lmap.resolution_m)
            return self._coarse_plan(cost, offset, start, goals_rc, lmap.resolution_m)
        key = (lmap.version, box, offset, cost.shape, start)
        cached = robot.search_cache
        if cached is not None and cached[0] == key and cached[1] is not None:
            lengths, reached, _, parent = planning.path_lengths_from_tree(
                cached[1], goals_rc, lmap.resolution_m, self.goal_radius_cells
            )
            return Plan(offset, start, parent, lengths, reached)
        cost = self._escape_start(cost, cells, start, lmap.resolution_m)
        if len(goals_rc) >= 2 and cached is not None and cached[0] == key:
            # The robot asks again from where it stood on the same map (it waits for the
            # server): search the whole map once, and read the next answers from that search.
            robot.search_cache = (key, planning.search_tree(cost, start))
            lengths, reached, _, parent = planning.path_lengths_from_tree(
                robot.search_cache[1], goals_rc, lmap.resolution_m, self.goal_radius_cells
            )
            return Plan(offset, start, parent, lengths, reached)
        # One goal (an A* search), or the first ask from here: a search that stops when every
        # goal is reached.
        lengths, reached, _, parent = planning.path_lengths_m(
            cost, start, goals_rc, lmap.resolution_m, self.goal_radius_cells
        )
        if len(goals_rc) >= 2:
            robot.search_cache = (key, None)
        return Plan(offset, start, parent, lengths, reached)

    def _escape_start(
        self, cost: np.ndarray, cells: np.ndarray, start: tuple[int, int], resolution_m: float
    ) -> np.ndarray:
        """``planning.escape_start`` with this navigator's inflation radius: a way out of the
        inflation for a robot whose map puts it there, at the clearance cost per cell."""
        return planning.escape_start(
            cost, cells, start, self.inflation_m / resolution_m + 1.0, 1.0 + PLAN_CLEARANCE_COST
        )

    def _coarse_plan(
        self,
        cost: np.ndarray,
        offset: tuple[int, int],
        start: tuple[int, int],
        goals_rc: np.ndarray,
        resolution_m: float,
    ) -> Plan:
        """The candidates ranked on the coarse grid of ``cost`` (the crop's or window's, the
        start escaped): one search that stops when every goal is reached (or the reachable
        space is exhausted; goals in other regions are left out beforehand)."""
        f = self.coarse_factor
        assert f is not None  # called only with planner_resolution_m set
        goals = np.asarray(goals_rc, dtype=np.int64).reshape(-1, 2)
        coarse_start = (start[0] // f, start[1] // f)
        lengths, reached, _, parent = planning.path_lengths_m(
            planning.pool_cost(cost, f),
            coarse_start,
            planning.coarse_cells(goals, f),
            f * resolution_m,
            -(-self.goal_radius_cells // f),
        )
        return Plan(offset, coarse_start, parent, lengths, reached, FineGrid(cost, start, goals, f))

    def _window(
        self,
        robot: Robot,
        grid: OccupancyGrid,
        cost: np.ndarray,
        offset: tuple[int, int],
        start: tuple[int, int],
        local_xy: np.ndarray,
        goals_rc: np.ndarray,
    ) -> tuple:
        """The crop's costs cut to the planner's window (``planner_window_m``): the cells whose
        centres lie within half its side of the robot's estimated position along x and along y
        (the crop's axes, its map's), as move_base's rolling window centred on the robot. Goals
        outside the window are moved far off the grid, so the search reaches none of them.

        Returns (cost, cells, offset, start, goals_rc) of the window, the offset and cells in
        the robot's full map and the window."""
        res = grid.resolution_m
        window_m = self.config.planner_window_m
        assert window_m is not None  # plan() cuts a window only when one is set
        half_cells = 0.5 * window_m / res
        # The robot's position in the crop's cell units; cell (r, c) has its centre at
        # (c + 0.5, r + 0.5).
        p = (np.asarray(robot.est_pose[:2], dtype=np.float64) - grid.origin_xy_m) / res
        rows, cols = grid.cells.shape
        c0 = max(int(np.ceil(p[0] - 0.5 - half_cells)), 0)
        c1 = min(int(np.floor(p[0] - 0.5 + half_cells)) + 1, cols)
        r0 = max(int(np.ceil(p[1] - 0.5 - half_cells)), 0)
        r1 = min(int(np.floor(p[1] - 0.5 + half_cells)) + 1, rows)
        # The start stays in the window (it is, unless the pose lies off its own crop).
        r0, c0 = min(r0, start[0]), min(c0, start[1])
        r1, c1 = max(r1, start[0] + 1), max(c1, start[1] + 1)
        outside = np.any(
            np.abs(local_xy.reshape(-1, 2) - robot.est_pose[:2]) > 0.5 * window_m, axis=1
        )
        goals = goals_rc - (r0, c0)
        goals[outside] = -_FAR_CELLS
        return (
            cost[r0:r1, c0:c1],
            grid.cells[r0:r1, c0:c1],
            (offset[0] + r0, offset[1] + c0),
            (start[0] - r0, start[1] - c0),
            goals,
        )

    def plan_grid(self, robot: Robot) -> OccupancyGrid:
        """The classified crop of ``robot``'s map that ``plan`` searches now: the one cached with
        its costs when the map has not changed since the last plan (read only)."""
        lmap = robot.map
        box = lmap.crop_box(PLAN_CROP_MARGIN_CELLS)
        cached = robot.traversal_cache
        if cached is not None and cached[0] == (lmap.version, box):
            return cached[1]
        return lmap.crop_grid(box)

    def _traversal_cost(
        self,
        cells: np.ndarray,
        box: tuple[int, int, int, int],
        cached: tuple | None,
        resolution_m: float,
    ) -> np.ndarray:
        """``planning.traversal_cost`` of the crop ``cells`` at ``box``, updated from the
        robot's cached costs of an earlier version when that crop lies inside this one (the
        same costs, bit for bit: ``planning.updated_traversal_cost``)."""
        settings = (
            self.inflation_m,
            resolution_m,
            self.config.unknown_cost,
            PLAN_CLEARANCE_M,
            PLAN_CLEARANCE_COST,
        )
        if cached is not None:
            (_, (r0, c0, r1, c1)), old_grid, old_cost = cached
            if box[0] <= r0 and box[1] <= c0 and r1 <= box[2] and c1 <= box[3]:
                return planning.updated_traversal_cost(
                    cells,
                    old_grid.cells,
                    old_cost,
                    *settings,
                    previous_offset_rc=(r0 - box[0], c0 - box[1]),
                )
        return planning.traversal_cost(cells, *settings)

    def path_rc(self, plan: Plan, k: int) -> np.ndarray:
        """(P, 2) cells (of the plan's crop) of the path to candidate ``k``, start first; for a
        plan ranked on the coarse grid, its coarse path drawn on the fine grid
        (``planning.refine_path``)."""
        path = planning.extract_path(plan.parent, _cell(plan.reached_rc[k]), plan.start_rc)
        if plan.fine is None:
            return path
        return planning.refine_path(
            path, plan.fine.factor, plan.fine.start_rc, plan.fine.cost.shape
        )

    def assign(
        self, robot: Robot, plan: Plan, k: int, goal_world_xy: np.ndarray, released_s: float
    ) -> bool:
        """Send ``robot`` along ``plan`` to candidate ``k`` from ``released_s`` on; False when
        the candidate is unreachable.

        A plan ranked on the coarse grid: the path is an A* search at the map's resolution to
        that candidate alone; when that finds none, the robot is sent with no path (it stands),
        and its next path check (``blocked``) has it replanned and aborted as unreachable."""
        if not np.isfinite(plan.lengths_m[k]):
            return False
        lmap = robot.map
        robot.search_cache = None  # it leaves the cell the search started from
        if plan.fine is None:
            path_rc = self.path_rc(plan, k)
        else:
            fine = plan.fine
            _, reached, _, parent = planning.path_lengths_m(
                fine.cost,
                fine.start_rc,
                fine.goals_rc[k : k + 1],
                lmap.resolution_m,
                self.goal_radius_cells,
            )
            path_rc = planning.extract_path(parent, _cell(reached[0]), fine.start_rc)
            if len(path_rc) == 0:
                local = transform_points(
                    inverse(robot.world_from_local),
                    np.asarray(goal_world_xy, dtype=np.float64)[None],
                )
                robot.set_goal(local[0], goal_world_xy, np.zeros((0, 2)), released_s)
                return True
        waypoints = planning.path_to_waypoints_m(
            path_rc, lmap.resolution_m, lmap.crop_origin(*plan.offset_rc)
        )
        robot.set_goal(waypoints[-1], goal_world_xy, waypoints, released_s)
        return True

    def blocked(self, robot: Robot) -> bool:
        """Whether the rest of ``robot``'s path now passes through (inflated) obstacles of its
        map. The rest of a path that was clear on this version of the map is still clear: only
        a new or moved scan can block it. A goal with no path (``assign``) is blocked."""
        if len(robot.waypoints) == 0:
            return True
        lmap = robot.map
        if robot.path_checked_version == lmap.version:
            return False
        robot.path_checked_version = lmap.version
        path_rc = world_to_cell(robot.waypoints, lmap.resolution_m, lmap.origin_xy_m)
        pad = int(np.ceil(self.config.robot_radius_m / lmap.resolution_m)) + 1
        rows, cols = lmap.evidence.shape
        r0, c0 = np.maximum(path_rc.min(axis=0) - pad, 0)
        r1, c1 = np.minimum(path_rc.max(axis=0) + pad + 1, (rows, cols))
        obstacle = lmap.evidence[r0:r1, c0:c1] > OCC_ABOVE
        # The first waypoints sit under the robot, which may brush a wall while turning.
        return planning.path_meets_inflation(
            obstacle, (path_rc - (r0, c0))[2:], self.config.robot_radius_m, lmap.resolution_m
        )

    def replan(self, robot: Robot, now_s: float) -> bool:
        """A new path to ``robot``'s goal, keeping the goal's clocks (it is the same goal);
        False when the goal is no longer reachable."""
        goal_xy_m = robot.goal_world_xy_m
        assert goal_xy_m is not None  # only a robot with a goal replans
        plan = self.plan(robot, goal_xy_m[None, :])
        started, progress_s = robot.goal_started_s, robot.last_progress_s
        # A robot the server has not released yet stays held until then.
        if not self.assign(robot, plan, 0, goal_xy_m, max(now_s, robot.released_s)):
            return False
        robot.goal_started_s, robot.last_progress_s = started, progress_s
        return True


def navfn_accepts(cost: np.ndarray, goals_rc: np.ndarray, tolerance_cells: float) -> np.ndarray:
    """(K,) bool: navfn plans to each goal cell of the cost grid ``cost`` (inf: impassable):
    some cell within the square of half-side ``tolerance_cells`` around it is passable (0: the
    goal's own cell). navfn (navfn.cpp, setCostmap) makes inscribed, lethal and, with
    allow_unknown false, unknown cells impassable, and with its default_tolerance of 0 a plan
    must end on the goal's cell (navfn_ros.cpp); cells off the grid are refused."""
    half = math.floor(tolerance_cells + 1e-9)
    rows, cols = cost.shape
    accepted = np.zeros(len(goals_rc), dtype=bool)
    for dr in range(-half, half + 1):
        for dc in range(-half, half + 1):
            r, c = goals_rc[:, 0] + dr, goals_rc[:, 1] + dc
            on = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
            accepted[on] |= np.isfinite(cost[r[on], c[on]])
    return accepted


def _coarse_factor(planner_resolution_m: float | None, resolution_m: float) -> int | None:
    """Fine cells per coarse cell side for ``planner_resolution_m`` on a map of
    ``resolution_m``: the most whole cells whose side is not above it, at least one; None when
    it is None."""
    if planner_resolution_m is None:
        return None
    # The tolerance keeps 0.2 / 0.05 at 4 whatever the float rounding of the quotient.
    return max(1, math.floor(planner_resolution_m / resolution_m + 1e-6))


def _cell(rc: np.ndarray) -> tuple[int, int]:
    """A (row, col) array as a pair of ints."""
    return int(rc[0]), int(rc[1])
