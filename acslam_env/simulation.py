"""The simulation core: robots, sensing, mapping and the ticks between decisions.

It knows nothing of PettingZoo: the env (``acslam_env.env``) maps agent names to robot indices
and drives it. One tick (``dt_s``):

1. each robot steers along its path from its estimated pose; its true pose moves in the
   ground truth, where a wall stops it; odometry measures the true motion with noise;
2. localization updates each robot's estimated pose in its own frame;
3. each robot that moved enough since its last keyframe (``keyframe_distance_m`` /
   ``keyframe_rotation_rad``, as slam_toolbox's minimum travel) takes a scan: the lidar is cast
   against the ground truth for those robots at once, the scan becomes a keyframe of the robot's
   pose graph and is integrated into its log-odds map at the keyframe's pose; when a loop
   closure corrects the graph, the keyframe scans that moved are moved in the map;
4. goals are checked: reached, aborted (no progress, path blocked and unreachable), timed out.

At a decision point the maps are merged in the world frame and the candidate table is built from
every robot's frontiers (``decision_state``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from acslam_env import metrics, planning
from acslam_env.config import EnvConfig
from acslam_env.frontiers import RRTFrontierDetector, detect_frontiers, still_frontier
from acslam_env.geometry import compose, inverse, transform_points
from acslam_env.robot import GoalOutcome, Robot, RobotSpec, noisy_odometry
from acslam_env.sensors import Lidar, LidarSpec
from acslam_env.slam.feature_merge import estimate_relative_pose
from acslam_env.slam.graph_slam import GraphSLAM, SlamSpec
from acslam_env.slam.merge import merge_logodds
from acslam_env.slam.occupancy import OCC_ABOVE, LogOddsMap, classify
from acslam_env.world import (
    FREE,
    OCCUPIED,
    OccupancyGrid,
    center_free_mask,
    reachable_free_mask,
    sample_start_poses,
    validate_start_poses,
    world_to_cell,
)

REPLAN_CHECK_PERIOD_S = 1.0  # how often a moving robot checks its path against its new map
PLAN_MARGIN_M = 0.05  # hard inflation beyond the robot's radius, for tracking error
PLAN_CLEARANCE_M = 0.3  # soft band beyond that where paths cost more (keeps off walls)
PLAN_CLEARANCE_COST = 4.0
LOCAL_MAP_MARGIN_M = 3.0  # room around the building in each robot's map, for drift
# A corrected keyframe scan is moved in the map when some beam end would move by more than this
# share of a cell; smaller moves would change almost no cell.
MAP_CORRECTION_TOLERANCE_CELLS = 0.5


@dataclass
class Event:
    """Something that happened to a robot: ``kind`` is a GoalOutcome value or an env event."""

    time_s: float
    robot: int
    kind: str
    detail: dict = field(default_factory=dict)


@dataclass
class Plan:
    """One idle robot's shortest paths from its pose, on the crop of its map it has seen."""

    offset_rc: tuple[int, int]  # crop's (row, col) in the robot's full map
    start_rc: tuple[int, int]  # the robot's cell in the crop
    parent: np.ndarray
    lengths_m: np.ndarray  # (K,) to each candidate, inf when unreachable
    reached_rc: np.ndarray  # (K, 2) cell (crop) where each candidate's path ends


@dataclass
class Candidates:
    """The shared candidate table, in the world frame, in its deterministic order."""

    xy_m: np.ndarray  # (K, 2)
    radius_px: np.ndarray  # (K,) enclosing radius of the frontier contour (0: an RRT point)
    seen_by: np.ndarray  # (K, R) bool: robot r's own frontier list has a point merged into it


class ScanOverlap:
    """Whether two true poses of one robot (its frame) see a common area: the simulated scan
    matcher converges when they are within ``max_m`` of each other (half the lidar range) with
    a clear line of sight between them.

    A small object rather than a closure over the simulation: it pickles with the env, and
    holds no reference back to the simulation (a cycle would keep finished episodes alive).
    """

    def __init__(self, world_from_local: np.ndarray, max_m: float, lidar: Lidar) -> None:
        self.world_from_local, self.max_m, self.lidar = world_from_local, max_m, lidar

    def __call__(self, a: np.ndarray, b: np.ndarray) -> bool:
        pa, pb = compose(self.world_from_local, a), compose(self.world_from_local, b)
        if np.hypot(pb[0] - pa[0], pb[1] - pa[1]) > self.max_m:
            return False
        return self.lidar.line_of_sight(pa[:2], pb[:2])


class Simulation:
    """Robots exploring one ground-truth world.

    Attributes:
        tick_listeners: callables run after every tick with the simulation, for measurements
            between decision points (the evaluation samples coverage this way); they must only
            read state. They are kept across resets.
    """

    def __init__(self, config: EnvConfig, world: OccupancyGrid) -> None:
        self.config = config
        self.tick_listeners: list[Callable[[Simulation], None]] = []
        self.world = world
        self.dt_s = config.dt_s
        self.robot_spec = RobotSpec(
            radius_m=config.robot_radius_m,
            max_speed_mps=config.max_speed_mps,
            max_turn_rate_radps=config.max_turn_rate_radps,
            goal_tolerance_m=config.goal_tolerance_m,
            odometry_alphas=tuple(config.odometry_alphas),
        )
        self.lidar = Lidar(
            world,
            LidarSpec(config.lidar_beams, config.lidar_fov_rad, config.lidar_range_m,
                      config.lidar_noise_std_m),
        )
        # Where the robot's centre may be without its disc touching a wall (ground truth).
        self.center_free = center_free_mask(world, config.robot_radius_m)
        self.goal_radius_cells = int(
            np.ceil((config.robot_radius_m + config.goal_tolerance_m) / world.resolution_m)
        )
        self.slam_spec = SlamSpec(
            mode=config.slam,
            keyframe_distance_m=config.keyframe_distance_m,
            keyframe_rotation_rad=config.keyframe_rotation_rad,
            loop_closure_radius_m=config.loop_closure_radius_m,
            loop_closure_min_node_gap=config.loop_closure_min_node_gap,
            loop_closure_probability=config.loop_closure_probability,
            loop_closure_separation=config.loop_closure_separation,
            scan_match_std_xy_m=config.scan_match_std_xy_m,
            scan_match_std_yaw_rad=config.scan_match_std_yaw_rad,
            odometry_alphas=tuple(config.odometry_alphas),
        )
        self.robots: list[Robot] = []

    # ----------------------------------------------------------------------------- reset
    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        cfg = self.config
        if cfg.start_poses is not None:
            starts = np.asarray(cfg.start_poses, dtype=np.float64)
            validate_start_poses(self.world, starts, cfg.robot_radius_m)
        else:
            starts = sample_start_poses(self.world, cfg.num_robots, rng, cfg.robot_radius_m,
                                        spread_m=cfg.start_spread_m)
        self.reachable = reachable_free_mask(self.world, starts[:, :2], cfg.robot_radius_m)
        self.robots = [Robot(i, pose, self.robot_spec) for i, pose in enumerate(starts)]
        self.slam = [GraphSLAM(self.slam_spec, pose) for pose in starts]
        # Known initial poses: each robot's frame in the world is its start pose.
        self.world_from_local = [pose.copy() for pose in starts]
        # The frames the merged map uses: the known ones, or estimated by feature matching
        # against robot_0's map (whose frame anchors the world), None until one is found.
        estimated = cfg.map_merge == "estimated"
        self.merge_from_local: list[np.ndarray | None] = [
            pose.copy() if i == 0 or not estimated else None for i, pose in enumerate(starts)]
        self._next_merge_estimate_s = 0.0
        self.maps = [self._new_local_map(pose) for pose in starts]
        # Per robot, the pose (its frame) each keyframe scan was integrated at.
        self._scan_poses: list[list[np.ndarray]] = [[] for _ in starts]
        self._overlap = [ScanOverlap(frame, 0.5 * cfg.lidar_range_m, self.lidar)
                         for frame in self.world_from_local]
        # Each robot's RRT detectors, and the points they found that are still frontiers.
        detectors = [d for d in cfg.frontier_detectors if d.startswith("rrt")]
        self.rrt = [[RRTFrontierDetector(cfg.rrt_local_eta_m if d == "rrt_local"
                                         else cfg.rrt_global_eta_m, d == "rrt_local", rng)
                     for d in detectors] for _ in starts]
        self.rrt_points = [np.empty((0, 2)) for _ in starts]
        # Each robot's last frontier list, with the map version it was detected on.
        self._frontiers = [(-1, np.empty((0, 2)), np.empty(0)) for _ in starts]
        self._rrt_time_s = 0.0
        self.start_after_s = np.zeros(len(self.robots))
        self._path_checked_version = [-1] * len(self.robots)  # map version a path was checked on
        self._plan_costs: list[tuple | None] = [None] * len(self.robots)  # (key, cells, cost)
        self.time_s = 0.0
        self.next_cycle_s = cfg.server_period_s  # the decision at reset is cycle 0
        self.server_busy_until_s = 0.0
        self.events: list[Event] = []
        self.finished_goals_xy_m: list[np.ndarray] = []
        self._next_replan_check_s = REPLAN_CHECK_PERIOD_S
        self._sense()

    def _new_local_map(self, start_pose: np.ndarray) -> LogOddsMap:
        """A map in the robot's frame, large enough for the whole building seen from its start."""
        w, h = self.world.size_m
        ox, oy = self.world.origin_xy_m
        corners = np.array([[ox, oy], [ox + w, oy], [ox, oy + h], [ox + w, oy + h]])
        local = transform_points(inverse(start_pose), corners)
        lo = local.min(axis=0) - LOCAL_MAP_MARGIN_M
        hi = local.max(axis=0) + LOCAL_MAP_MARGIN_M
        res = self.world.resolution_m
        shape = tuple(np.ceil((hi - lo) / res).astype(int)[::-1])
        return LogOddsMap(shape, res, (float(lo[0]), float(lo[1])))

    # ------------------------------------------------------------------------------ ticks
    def _is_free(self, x: float, y: float) -> bool:
        r, c = self.world.world_to_cell(np.array([x, y]))
        rows, cols = self.center_free.shape
        return 0 <= r < rows and 0 <= c < cols and bool(self.center_free[r, c])

    def _sense(self) -> None:
        """Scan with the robots due for a keyframe; map the scans, and correct the maps."""
        due = [i for i, slam in enumerate(self.slam) if slam.keyframe_due]
        if not due:
            return
        ranges, hits = self.lidar.scan(np.array([self.robots[i].true_pose for i in due]),
                                       self.rng)
        for j, i in enumerate(due):
            robot, slam = self.robots[i], self.slam[i]
            pose = robot.est_pose.copy()  # the keyframe's pose before any correction
            optimised = slam.add_scan(ranges[j], hits[j], self.rng, self._overlap[i])
            # The stored scan (float32 ranges), so that moving it later takes out exactly the
            # cells put in now.
            self.maps[i].integrate(pose, self.lidar.angles_rad, *slam.keyframe_scans[-1])
            self._scan_poses[i].append(pose)
            if optimised:
                self._correct_map(i)
                robot.est_pose = slam.pose

    def _correct_map(self, index: int) -> None:
        """Move the keyframe scans of robot ``index`` to their optimised poses (those that moved
        by more than ``MAP_CORRECTION_TOLERANCE_CELLS`` at the lidar's range)."""
        slam, lmap = self.slam[index], self.maps[index]
        placed = lmap.move_scans(self.lidar.angles_rad, slam.keyframe_scans,
                                 np.array(self._scan_poses[index]), slam.graph.poses,
                                 MAP_CORRECTION_TOLERANCE_CELLS * lmap.resolution_m,
                                 self.config.lidar_range_m)
        self._scan_poses[index] = list(placed)

    def tick(self) -> None:
        cfg = self.config
        for i, robot in enumerate(self.robots):
            if self.time_s >= self.start_after_s[i]:
                v, w = robot.command()
            else:
                v, w = 0.0, 0.0  # the server is still computing this robot's goal
            motion = robot.move(v, w, self.dt_s, self._is_free)
            odometry = noisy_odometry(motion, self.robot_spec.odometry_alphas, self.rng)
            robot.est_pose = self.slam[i].update(odometry, robot.true_pose)
        self.time_s += self.dt_s
        self._sense()
        if self.time_s >= self._next_replan_check_s:
            self._next_replan_check_s += REPLAN_CHECK_PERIOD_S
            for robot in self.robots:
                if not robot.idle and self._path_blocked(robot):
                    self._replan(robot)
        for robot in self.robots:
            outcome = robot.goal_status(self.time_s, cfg.goal_timeout_s, cfg.stuck_timeout_s)
            if outcome is not None:
                self._finish_goal(robot, outcome)
        for listener in self.tick_listeners:
            listener(self)

    def _finish_goal(self, robot: Robot, outcome: GoalOutcome, **detail) -> None:
        self.events.append(Event(self.time_s, robot.index, outcome.value,
                                 {"goal_xy_m": robot.goal_world_xy_m.tolist(), **detail}))
        self.finished_goals_xy_m.append(robot.goal_world_xy_m)
        robot.clear_goal()
        self.slam[robot.index].request_keyframe()

    def decision_due(self) -> bool:
        idle = [robot.idle for robot in self.robots]
        return all(idle) if self.config.coordination == "sync" else any(idle)

    def advance_to_decision(self) -> None:
        """Tick until the next server cycle at which a decision is due, or the time is up."""
        period = self.config.server_period_s
        while self.time_s < self.config.max_time_s - 1e-9:
            self.tick()
            if self.time_s + 1e-9 >= self.next_cycle_s:
                self.next_cycle_s = (np.floor(self.time_s / period + 1e-9) + 1) * period
                if self.time_s + 1e-9 >= self.server_busy_until_s and self.decision_due():
                    return

    def charge_server(self, points: int) -> None:
        """Charge the simulated clock for server work on ``points`` frontier points."""
        cost = points * self.config.server_time_per_point_s
        self.server_busy_until_s = max(self.server_busy_until_s, self.time_s) + cost

    # ---------------------------------------------------------------------- planning
    def crop_box(self, index: int, margin_cells: int = 20) -> tuple[int, int, int, int]:
        """Box (r0, c0, r1, c1) of robot ``index``'s map worth planning on: what it has seen."""
        lmap = self.maps[index]
        r0, c0, r1, c1 = lmap.seen_box
        rows, cols = lmap.evidence.shape
        return (max(r0 - margin_cells, 0), max(c0 - margin_cells, 0),
                min(r1 + margin_cells, rows), min(c1 + margin_cells, cols))

    def plan(self, index: int, goals_world_xy: np.ndarray) -> Plan:
        """Shortest paths on robot ``index``'s map from its estimated pose to world points."""
        cfg, lmap = self.config, self.maps[index]
        r0, c0, r1, c1 = box = self.crop_box(index)
        cached = self._plan_costs[index]
        if cached is not None and cached[0] == (lmap.version, box):
            cells, cost = cached[1], cached[2]  # the same map: the same costs
        else:
            cells = classify(lmap.evidence[r0:r1, c0:c1])
            cost = planning.traversal_cost(cells, cfg.robot_radius_m + PLAN_MARGIN_M,
                                           lmap.resolution_m, cfg.unknown_cost,
                                           PLAN_CLEARANCE_M, PLAN_CLEARANCE_COST)
            self._plan_costs[index] = ((lmap.version, box), cells, cost)
        local_xy = transform_points(inverse(self.world_from_local[index]), goals_world_xy)
        grid = OccupancyGrid(cells, lmap.resolution_m, self.crop_origin(lmap, r0, c0))
        goals_rc = grid.world_to_cell(local_xy).reshape(-1, 2)
        start_rc = grid.world_to_cell(self.robots[index].est_pose[:2])
        start = tuple(int(v) for v in np.clip(start_rc, 0, np.array(cells.shape) - 1))
        inflation_cells = (cfg.robot_radius_m + PLAN_MARGIN_M) / lmap.resolution_m
        cost = planning.escape_start(cost, cells, start, inflation_cells + 1.0,
                                     1.0 + PLAN_CLEARANCE_COST)
        lengths, reached, _, parent = planning.path_lengths_m(
            cost, start, goals_rc, lmap.resolution_m, self.goal_radius_cells)
        return Plan((r0, c0), start, parent, lengths, reached)

    @staticmethod
    def crop_origin(lmap: LogOddsMap, r0: int, c0: int) -> tuple[float, float]:
        return (lmap.origin_xy_m[0] + c0 * lmap.resolution_m,
                lmap.origin_xy_m[1] + r0 * lmap.resolution_m)

    def assign(self, index: int, plan: Plan, k: int, goal_world_xy: np.ndarray) -> bool:
        """Send robot ``index`` along ``plan`` to candidate ``k``; False when unreachable."""
        if not np.isfinite(plan.lengths_m[k]):
            return False
        lmap = self.maps[index]
        path_rc = planning.extract_path(plan.parent, tuple(int(v) for v in plan.reached_rc[k]),
                                        plan.start_rc)
        origin = self.crop_origin(lmap, *plan.offset_rc)
        waypoints = planning.path_to_waypoints_m(path_rc, lmap.resolution_m, origin)
        robot = self.robots[index]
        robot.set_goal(waypoints[-1], goal_world_xy, waypoints, self.time_s)
        self.start_after_s[index] = self.server_busy_until_s
        self._path_checked_version[index] = -1  # a new path: check it on the next round
        return True

    def _path_blocked(self, robot: Robot) -> bool:
        """Whether the rest of the path now passes through (inflated) obstacles of its map.

        The rest of a path that was clear on this version of the map is still clear: only a
        new or moved scan can block it."""
        lmap = self.maps[robot.index]
        if self._path_checked_version[robot.index] == lmap.version:
            return False
        self._path_checked_version[robot.index] = lmap.version
        path_rc = world_to_cell(robot.waypoints, lmap.resolution_m, lmap.origin_xy_m)
        pad = int(np.ceil(self.config.robot_radius_m / lmap.resolution_m)) + 1
        rows, cols = lmap.evidence.shape
        r0, c0 = np.maximum(path_rc.min(axis=0) - pad, 0)
        r1, c1 = np.minimum(path_rc.max(axis=0) + pad + 1, (rows, cols))
        window = lmap.evidence[r0:r1, c0:c1]
        cells = np.where(window > OCC_ABOVE, OCCUPIED, FREE).astype(np.int8)
        cost = planning.traversal_cost(cells, self.config.robot_radius_m, lmap.resolution_m)
        local_rc = path_rc - (r0, c0)
        # The first waypoints sit under the robot, which may brush a wall while turning.
        return planning.path_is_blocked(cost, local_rc[2:])

    def _replan(self, robot: Robot) -> None:
        plan = self.plan(robot.index, robot.goal_world_xy_m[None, :])
        started, progress_s = robot.goal_started_s, robot.last_progress_s
        if not self.assign(robot.index, plan, 0, robot.goal_world_xy_m):
            self._finish_goal(robot, GoalOutcome.ABORTED, reason="unreachable")
            return
        # A replan keeps the goal's clocks: it is the same goal.
        robot.goal_started_s, robot.last_progress_s = started, progress_s
        self.start_after_s[robot.index] = self.time_s

    # ------------------------------------------------------------------ decision state
    def merged_logodds(self) -> np.ndarray:
        """The merged evidence, after re-estimating the frames when that is due."""
        if self.config.map_merge == "estimated" and self.time_s >= self._next_merge_estimate_s:
            self._next_merge_estimate_s = self.time_s + self.config.merge_period_s
            self._estimate_frames()
        return self.merged_logodds_as_placed()

    def merged_logodds_as_placed(self) -> np.ndarray:
        """The merged evidence with the frames as they stand (changes no state)."""
        placed = [i for i, pose in enumerate(self.merge_from_local) if pose is not None]
        return merge_logodds([self.maps[i] for i in placed],
                             [self.merge_from_local[i] for i in placed], self.world.shape,
                             self.world.resolution_m, self.world.origin_xy_m)

    def _seen_grid(self, index: int) -> OccupancyGrid:
        lmap = self.maps[index]
        r0, c0, r1, c1 = self.crop_box(index, margin_cells=2)
        return OccupancyGrid(classify(lmap.evidence[r0:r1, c0:c1]), lmap.resolution_m,
                             self.crop_origin(lmap, r0, c0))

    def _estimate_frames(self) -> None:
        """Place every other robot's map on robot_0's by feature matching; a map whose match
        is not confident enough keeps its last frame (or stays out of the merge)."""
        reference = self._seen_grid(0)
        for i in range(1, len(self.maps)):
            found = estimate_relative_pose(reference, self._seen_grid(i),
                                           confidence_threshold=self.config.merge_confidence)
            if found is not None:
                self.merge_from_local[i] = compose(self.merge_from_local[0], found.pose)

    def merged_grid(self) -> OccupancyGrid:
        return OccupancyGrid(classify(self.merged_logodds()), self.world.resolution_m,
                             self.world.origin_xy_m)

    def candidates(self) -> Candidates:
        """Every robot's frontiers in the world frame, merged, de-duplicated and capped.

        Order: larger frontiers (enclosing radius) first, then by x, then y, so the table is the
        same whatever order the robots are processed in; a point within
        ``candidate_merge_radius_m`` of one already kept is merged into it (its robot joins
        the kept point's ``seen_by``). Points within
        ``blacklist_radius_m`` of a goal that already ended (reached, aborted or timed out) are
        left out, as explore_lite blacklists them: a frontier still there after a robot went to
        it cannot be seen from where robots can go.
        """
        cfg = self.config
        rrt_iterations = round(cfg.rrt_rate_hz * (self.time_s - self._rrt_time_s))
        self._rrt_time_s = self.time_s
        xy, radius, source = [], [], []
        for i in range(len(self.maps)):
            local_xy, rad = self._robot_frontiers(i, rrt_iterations)
            xy.append(transform_points(self.world_from_local[i], local_xy))
            radius.append(rad)
            source.append(np.full(len(local_xy), i))
        xy_all, rad_all, src_all = np.concatenate(xy), np.concatenate(radius), \
            np.concatenate(source)
        robots = len(self.maps)
        if len(xy_all) == 0:
            return Candidates(np.empty((0, 2)), np.empty(0), np.zeros((0, robots), dtype=bool))
        order = np.lexsort((np.round(xy_all[:, 1], 6), np.round(xy_all[:, 0], 6), -rad_all))
        if self.finished_goals_xy_m and self.config.blacklist_radius_m > 0:
            done = np.asarray(self.finished_goals_xy_m)
            d2 = ((xy_all[order, None, :] - done[None]) ** 2).sum(axis=-1).min(axis=1)
            order = order[d2 >= self.config.blacklist_radius_m**2]
        keep: list[int] = []
        seen_by: list[np.ndarray] = []
        min_d2 = self.config.candidate_merge_radius_m ** 2
        for k in order:
            near = (((xy_all[keep] - xy_all[k]) ** 2).sum(axis=1) < min_d2) if keep else []
            if np.any(near):
                seen_by[int(np.argmax(near))][src_all[k]] = True
                continue
            if len(keep) < self.config.max_candidates:
                keep.append(int(k))
                seen_by.append(np.arange(robots) == src_all[k])
        return Candidates(xy_all[keep], rad_all[keep],
                          np.array(seen_by, dtype=bool).reshape(len(keep), robots))

    def _robot_frontiers(self, index: int, rrt_iterations: int) -> tuple[np.ndarray, np.ndarray]:
        """Robot ``index``'s frontier list in its own frame (K, 2) and each point's enclosing
        radius (K,) [px]; RRT points have no contour and get 0, so they rank after the
        OpenCV detector's."""
        cfg = self.config
        version = self.maps[index].version
        if not self.rrt[index] and self._frontiers[index][0] == version:
            return self._frontiers[index][1:]  # the map has not changed since
        grid = self._seen_grid(index)
        points, radius = [np.empty((0, 2))], [np.empty(0)]
        if "opencv" in cfg.frontier_detectors:
            rc, rad = detect_frontiers(grid.cells, cfg.frontier_min_radius_px,
                                       canny_thresholds=(0.0, cfg.frontier_canny_high))
            points.append(grid.cell_to_world(rc).reshape(-1, 2))
            radius.append(rad)
        if self.rrt[index]:
            found = [d.step(grid, self.robots[index].est_pose[:2], rrt_iterations)
                     for d in self.rrt[index]]
            stored = np.concatenate([self.rrt_points[index], *found])
            stored = stored[still_frontier(grid, stored)]
            # The trees report one region again and again: keep one point per cell of the
            # merge radius (rrt_exploration clusters them with mean shift).
            cell = np.floor(stored / max(cfg.candidate_merge_radius_m, 1e-3))
            _, first = np.unique(cell, axis=0, return_index=True)
            self.rrt_points[index] = stored[np.sort(first)]
            points.append(self.rrt_points[index])
            radius.append(np.zeros(len(self.rrt_points[index])))
        self._frontiers[index] = (version, np.concatenate(points), np.concatenate(radius))
        return self._frontiers[index][1:]

    def estimated_world_pose(self, index: int) -> np.ndarray:
        """Robot ``index``'s estimated pose in the world frame (through its known frame)."""
        return compose(self.world_from_local[index], self.robots[index].est_pose)

    def coverage(self, merged: OccupancyGrid) -> float:
        return metrics.coverage(merged.cells, self.reachable)

    def ate_m(self) -> tuple[list[float], float]:
        """Each robot's keyframe ATE [m], and the team's (RMS over all keyframes)."""
        errors = [slam.trajectory_error_m() for slam in self.slam]
        return ([metrics.absolute_trajectory_error_m(e) for e in errors],
                metrics.absolute_trajectory_error_m(np.concatenate(errors)))
