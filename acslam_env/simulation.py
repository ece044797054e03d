"""The simulation core: robots, sensing, mapping, and the decision points between ticks.

It knows nothing of the server or of PettingZoo: the server (``acslam_env.server``) advances it
from one decision point to the next and assigns goals through ``navigator``; the env maps agent
names to robot indices. One tick (``dt_s``):

1. each robot steers along its path from its estimated pose (once the server has released it);
   its true pose moves in the ground truth, where a wall stops it; odometry measures the true
   motion with noise, and localization updates its estimated pose in its own frame;
2. each robot that moved enough since its last keyframe (``keyframe_distance_m`` /
   ``keyframe_rotation_rad``, as slam_toolbox's minimum travel) takes a scan: the lidar is cast
   against the ground truth for those robots at once, the scan becomes a keyframe of the robot's
   pose graph and is integrated into its log-odds map at the keyframe's pose; when a loop
   closure corrects the graph, the keyframe scans that moved are moved in the map;
3. every ``REPLAN_CHECK_PERIOD_S`` a moving robot's path is checked against its map, and
   replanned when new walls block it;
4. goals are checked: reached, aborted (no progress, path blocked and unreachable), timed out.

At a decision point (``decide``) the maps are merged in the world frame, the candidate table is
built from every robot's frontier list, and each idle robot's paths to the candidates are found
(at a retarget point, ``retarget_period_s``, each busy robot's too, from where it is).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from acslam_env import metrics
from acslam_env.config import EnvConfig
from acslam_env.frontiers import unknown_fraction
from acslam_env.frontiers.candidates import Candidates, FrontierList, candidate_table
from acslam_env.geometry import inverse, transform_points
from acslam_env.move_base import MoveBase
from acslam_env.navigation import REPLAN_CHECK_PERIOD_S, Navigator, Plan
from acslam_env.robot import ACTIVITIES, GoalOutcome, NavState, Robot, RobotSpec, noisy_odometry
from acslam_env.sensors import Lidar, LidarSpec
from acslam_env.slam.graph_slam import GraphSLAM, ScanOverlap, SlamSpec
from acslam_env.slam.merge import MapMerger
from acslam_env.slam.occupancy import LogOddsMap, classify
from acslam_env.world import (
    OccupancyGrid,
    center_free_mask,
    paper_start_poses,
    reachable_free_mask,
    sample_start_poses,
    validate_start_poses,
)

LOCAL_MAP_MARGIN_M = 3.0  # room around the building in each robot's map, for drift
# A corrected keyframe scan is moved in the map when some beam end would move by more than this
# share of a cell; smaller moves would change almost no cell.
MAP_CORRECTION_TOLERANCE_CELLS = 0.5
_DRIVING, _ROTATING, _WAITING, _PLANNING, _RECOVERING, _STALLED = (
    ACTIVITIES.index(name)
    for name in ("driving", "rotating", "waiting_for_server", "planning", "recovering", "stalled")
)


@dataclass
class Event:
    """Something that happened to a robot: ``kind`` is a ``GoalOutcome`` value, or a
    ``RequestOutcome`` value of the server (``acslam_env.server``)."""

    time_s: float
    robot: int
    kind: str
    detail: dict = field(default_factory=dict)


@dataclass
class Decision:
    """What every agent sees at one decision point."""

    merged: OccupancyGrid
    candidates: Candidates
    plans: dict[int, Plan]  # idle robots, and at a retarget point busy ones too
    unknown_fraction: np.ndarray  # (K,) of the merged map within ``info_radius_m``
    explored_m2: float
    coverage: float
    time_s: float  # simulated time it was taken at
    # A retarget point (``retarget_period_s``): busy robots may be given a new goal.
    retarget: bool = False
    # The robots whose goal requests count here: the idle ones (at a retarget point in sync
    # mode only when every robot is), and at a retarget point the busy ones.
    askable: frozenset[int] = frozenset()


class Simulation:
    """Robots exploring one ground-truth world; ``reset`` starts an episode.

    Attributes:
        robots: one record per robot (``acslam_env.robot.Robot``), by priority index.
        merger: the merged map's frames (``acslam_env.slam.merge.MapMerger``).
        navigator: plans and assigns the robots' paths.
        time_s: simulated time [s]; ``events``: what happened since the env last took them.
        reachable: bool (H, W) world cells the robots' discs can reach from their starts.
        tick_listeners: callables run after every tick with the simulation, for measurements
            between decision points (the evaluation samples coverage this way); they must only
            read state. They are kept across resets.
    """

    def __init__(self, config: EnvConfig, world: OccupancyGrid) -> None:
        self.config = config
        self.world = world
        self.dt_s = config.dt_s
        self.ros_dt_s = config.dt_s * config.real_time_factor  # the robots' time per tick
        self.tick_listeners: list[Callable[[Simulation], None]] = []
        self.robot_spec = RobotSpec.from_config(config)
        self.slam_spec = SlamSpec.from_config(config)
        self.lidar = Lidar(
            world,
            LidarSpec(
                config.lidar_beams,
                config.lidar_fov_rad,
                config.lidar_range_m,
                config.lidar_noise_std_m,
            ),
        )
        # Where the robot's centre may be without its disc touching a wall (ground truth).
        self.center_free = center_free_mask(world, config.robot_radius_m)
        self.navigator = Navigator(config, world.resolution_m)
        self.move_base = MoveBase(config, self.navigator)
        self.rng = np.random.default_rng()
        self.robots: list[Robot] = []
        self.merger = MapMerger(config, world, np.zeros((0, 3)))
        self.reachable = np.zeros(world.shape, dtype=bool)
        self.time_s = 0.0
        self.events: list[Event] = []
        self.finished_goals_xy_m: list[np.ndarray] = []
        self._rrt_time_s = 0.0
        self._next_replan_check_s = REPLAN_CHECK_PERIOD_S

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        cfg = self.config
        starts = self._start_poses(rng)
        self.reachable = reachable_free_mask(self.world, starts[:, :2], cfg.robot_radius_m)
        self.robots = [
            Robot(
                i,
                pose,
                self.robot_spec,
                GraphSLAM(self.slam_spec, pose),
                self._new_local_map(pose),
                FrontierList(cfg, rng),
                ScanOverlap(pose.copy(), 0.5 * cfg.lidar_range_m, self.lidar),
            )
            for i, pose in enumerate(starts)
        ]
        self.merger = MapMerger(cfg, self.world, starts)
        self.time_s = 0.0
        self.events = []
        self.finished_goals_xy_m = []
        self._rrt_time_s = 0.0
        self._next_replan_check_s = REPLAN_CHECK_PERIOD_S
        self._sense()

    def _start_poses(self, rng: np.random.Generator) -> np.ndarray:
        """(N, 3) start poses in the world frame: ``start_poses`` when given; else, with
        ``start_layout="paper"``, the paper's on its maps (``paper_start_poses``, by the ``map``
        setting's name); else drawn from ``rng``. Given and paper poses are checked
        (``validate_start_poses``), never moved: one that does not fit is a ``ConfigError``."""
        cfg = self.config
        starts = None
        if cfg.start_poses is not None:
            starts = np.asarray(cfg.start_poses, dtype=np.float64)
        elif cfg.start_layout == "paper":
            starts = paper_start_poses(cfg.map, cfg.num_robots)
        if starts is None:
            return sample_start_poses(
                self.world, cfg.num_robots, rng, cfg.robot_radius_m, spread_m=cfg.start_spread_m
            )
        validate_start_poses(self.world, starts, cfg.robot_radius_m)
        return starts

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
    def tick(self) -> None:
        cfg = self.config
        for robot in self.robots:
            v_mps, w_radps = robot.command(self.time_s)
            robot.activity_s[self._activity(robot, v_mps, w_radps)] += self.dt_s
            motion = robot.move(v_mps, w_radps, self.ros_dt_s, self._is_free)
            odometry = noisy_odometry(motion, self.robot_spec.odometry_alphas, self.rng)
            robot.est_pose = robot.slam.update(odometry, robot.true_pose)
        self.time_s += self.dt_s
        self._sense()
        if self.time_s >= self._next_replan_check_s:
            self._next_replan_check_s += REPLAN_CHECK_PERIOD_S
            for robot in self.robots:
                if (
                    not robot.idle
                    and robot.nav_state is NavState.CONTROLLING
                    and self.navigator.blocked(robot)
                    and not self.navigator.replan(robot, self.time_s)
                ):
                    if self.move_base.enabled:
                        self.move_base.path_failed(robot, self.time_s)
                    else:
                        self._finish_goal(robot, GoalOutcome.ABORTED, reason="unreachable")
        for robot in self.robots:
            if not robot.idle and self.move_base.step(robot, self.time_s) is not None:
                self._finish_goal(robot, GoalOutcome.ABORTED, reason="no_plan")
            outcome = robot.goal_status(
                self.time_s, cfg.env_s(cfg.goal_timeout_s), cfg.env_s(cfg.stuck_timeout_s)
            )
            if outcome is not None:
                self._finish_goal(robot, outcome)
        for listener in self.tick_listeners:
            listener(self)

    def _activity(self, robot: Robot, v_mps: float, w_radps: float) -> int:
        """Index into ``ACTIVITIES`` of what ``robot`` does this tick under command (v, w)."""
        if robot.idle or self.time_s < robot.released_s:
            return _WAITING
        if robot.nav_state is NavState.PLANNING:
            return _PLANNING
        if robot.nav_state is NavState.RECOVERING:
            return _RECOVERING
        if v_mps > 0.0:
            return _DRIVING
        return _ROTATING if w_radps != 0.0 else _STALLED

    def _is_free(self, x: float, y: float) -> bool:
        # world_to_cell's arithmetic on plain floats (once per robot and tick).
        res, (ox, oy) = self.world.resolution_m, self.world.origin_xy_m
        col, row = (float(x) - ox) / res, (float(y) - oy) / res
        if not (math.isfinite(row) and math.isfinite(col)):
            return False
        r, c = math.floor(row), math.floor(col)
        rows, cols = self.center_free.shape
        return 0 <= r < rows and 0 <= c < cols and bool(self.center_free[r, c])

    def _sense(self) -> None:
        """Scan with the robots due for a keyframe; map the scans, and correct the maps."""
        due = [robot for robot in self.robots if robot.slam.keyframe_due]
        if not due:
            return
        ranges, hits, true_ranges = self.lidar.scan_with_truth(
            np.array([robot.true_pose for robot in due]), self.rng
        )
        for j, robot in enumerate(due):
            optimised = robot.slam.add_scan(
                ranges[j], hits[j], self.rng, robot.scan_overlap, true_ranges[j]
            )
            pose = robot.slam.keyframe_pose.copy()  # the keyframe's pose before any correction
            # The stored scan (float32 ranges), so that moving it later takes out exactly the
            # cells put in now.
            robot.map.integrate(pose, self.lidar.angles_rad, *robot.slam.keyframe_scans[-1])
            robot.scan_poses.append(pose)
            if optimised:
                self.correct_map(robot)
            # A scan-matched keyframe, or an optimisation, moves the estimate.
            robot.est_pose = robot.slam.pose

    def correct_map(self, robot: Robot) -> None:
        """Move ``robot``'s keyframe scans to their optimised poses (those that moved by more
        than ``MAP_CORRECTION_TOLERANCE_CELLS`` at the lidar's range)."""
        placed = robot.map.move_scans(
            self.lidar.angles_rad,
            robot.slam.keyframe_scans,
            np.array(robot.scan_poses),
            robot.slam.graph.poses,
            MAP_CORRECTION_TOLERANCE_CELLS * robot.map.resolution_m,
            self.config.lidar_range_m,
            complete=True,
        )
        robot.scan_poses = list(placed)

    def _finish_goal(self, robot: Robot, outcome: GoalOutcome, **detail) -> None:
        goal_xy_m = robot.goal_world_xy_m
        assert goal_xy_m is not None  # only a robot with a goal finishes one
        self.events.append(
            Event(
                self.time_s, robot.index, outcome.value, {"goal_xy_m": goal_xy_m.tolist(), **detail}
            )
        )
        self.finished_goals_xy_m.append(goal_xy_m)
        robot.clear_goal()
        robot.slam.request_keyframe()

    def decision_due(self) -> bool:
        """Whether robots ask for goals: any idle one (async) or all idle (sync)."""
        idle = [robot.idle for robot in self.robots]
        return all(idle) if self.config.coordination == "sync" else any(idle)

    # ---------------------------------------------------------------------- decisions
    def decide(self, retarget: bool = False) -> Decision:
        """The decision point now: merged map, candidate table, the idle robots' paths; at a
        retarget point (``retarget``) the busy robots' paths from where they are too.

        The askable robots: the idle ones (at a retarget point in sync mode only when every
        robot is idle: a sync robot waits for the others), and at a retarget point every busy
        one."""
        merged = OccupancyGrid(
            classify(self.merged_logodds()), self.world.resolution_m, self.world.origin_xy_m
        )
        candidates = self.candidates()
        plans = {
            r.index: self.navigator.plan(r, candidates.xy_m)
            for r in self.robots
            if r.idle or retarget
        }
        ask_idle = not retarget or self.decision_due()
        askable = frozenset(r.index for r in self.robots if (ask_idle if r.idle else retarget))
        return Decision(
            merged=merged,
            candidates=candidates,
            plans=plans,
            unknown_fraction=unknown_fraction(merged, candidates.xy_m, self.config.info_radius_m),
            explored_m2=metrics.explored_area_m2(merged.cells, merged.resolution_m),
            coverage=metrics.coverage(merged.cells, self.reachable),
            time_s=self.time_s,
            retarget=retarget,
            askable=askable,
        )

    def merged_logodds(self) -> np.ndarray:
        """The merged evidence, after re-estimating the frames when that is due."""
        return self.merger.merged_logodds([robot.map for robot in self.robots], self.time_s)

    def merged_logodds_in_current_frames(self) -> np.ndarray:
        """The merged evidence with the frames as they stand (reads state only: for probes)."""
        return self.merger.merged_logodds_in_current_frames([robot.map for robot in self.robots])

    def candidates(self) -> Candidates:
        """Every robot's frontier list in the world frame, merged (``candidate_table``)."""
        rrt_iterations = round(
            self.config.rrt_rate_hz
            * self.config.real_time_factor
            * (self.time_s - self._rrt_time_s)
        )
        self._rrt_time_s = self.time_s
        xy, radius = [], []
        for robot in self.robots:
            local_xy, rad = robot.frontiers.update(
                robot.map, robot.est_pose[:2], rrt_iterations, self.time_s
            )
            xy.append(transform_points(robot.world_from_local, local_xy))
            radius.append(rad)
        return candidate_table(xy, radius, self.finished_goals_xy_m, self.config)

    def ate_m(self) -> tuple[list[float], float]:
        """Each robot's keyframe ATE [m], and the team's (RMS over all keyframes)."""
        errors = [robot.slam.trajectory_error_m() for robot in self.robots]
        return (
            [metrics.absolute_trajectory_error_m(e) for e in errors],
            metrics.absolute_trajectory_error_m(np.concatenate(errors)),
        )
