"""A differential-drive robot: unicycle kinematics, path following, odometry with noise.

The robot steers from its *estimated* pose (what its SLAM believes) while its *true* pose moves
in the ground truth, where a wall stops it. Odometry is the true motion corrupted by the
odometry motion model of Thrun, Burgard & Fox, *Probabilistic Robotics* (2005), sec. 5.4:
the motion between two poses is split into rotation δrot1, translation δtrans, rotation δrot2,
each perturbed with zero-mean Gaussian noise of variance

    σ²(δrot1)  = α1 δrot1² + α2 δtrans²
    σ²(δtrans) = α3 δtrans² + α4 (δrot1² + δrot2²)
    σ²(δrot2)  = α1 δrot2² + α2 δtrans²
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from acslam_env.geometry import compose, relative, wrap_angle

if TYPE_CHECKING:
    from acslam_env.config import EnvConfig
    from acslam_env.frontiers.candidates import FrontierList
    from acslam_env.slam.graph_slam import GraphSLAM
    from acslam_env.slam.occupancy import LogOddsMap

PROGRESS_M = 0.1  # movement that counts as progress towards a goal [m]
LOOKAHEAD_M = 0.5  # pure-pursuit look-ahead of a RosBot-class controller [m]


class GoalOutcome(enum.Enum):
    REACHED = "goal_reached"
    ABORTED = "goal_aborted"  # no progress, the goal became unreachable, or no plan (move_base)
    TIMED_OUT = "goal_timed_out"


class NavState(enum.Enum):
    """Where a robot's goal stands in move_base (``acslam_env.move_base``)."""

    CONTROLLING = "controlling"  # following its path (every goal, without move_base's rules)
    PLANNING = "planning"  # no plan: standing, waiting out the planner's patience
    RECOVERING = "recovering"  # a rotate recovery: turning in place


# What a robot's time goes to, in the order of ``Robot.activity_s``: moving forward; turning
# in place towards its path; no goal, or one the server has not released yet; waiting out
# move_base's planner patience; a recovery behaviour; a goal under way but not moving.
ACTIVITIES = ("driving", "rotating", "waiting_for_server", "planning", "recovering", "stalled")


@dataclass(frozen=True)
class RobotSpec:
    """Physical and control parameters; ``from_config`` takes them from the env's settings.

    Attributes:
        radius_m: footprint radius [m].
        max_speed_mps: forward speed limit [m/s].
        max_turn_rate_radps: turn-rate limit [rad/s].
        max_turn_accel_radps2: turn-acceleration limit [rad/s²] (inf: none).
        lookahead_m: pure-pursuit look-ahead along the path [m].
        goal_tolerance_m: the goal counts as reached within this distance [m].
        odometry_alphas: (α1, α2, α3, α4) of the odometry noise model (see module docstring).
    """

    radius_m: float
    max_speed_mps: float
    max_turn_rate_radps: float
    max_turn_accel_radps2: float
    lookahead_m: float
    goal_tolerance_m: float
    odometry_alphas: tuple[float, float, float, float]

    @classmethod
    def from_config(cls, config: EnvConfig) -> RobotSpec:
        a1, a2, a3, a4 = config.odometry_alphas
        return cls(
            radius_m=config.robot_radius_m,
            max_speed_mps=config.max_speed_mps,
            max_turn_rate_radps=config.max_turn_rate_radps,
            max_turn_accel_radps2=config.max_turn_accel_radps2,
            lookahead_m=LOOKAHEAD_M,
            goal_tolerance_m=config.goal_tolerance_m,
            odometry_alphas=(a1, a2, a3, a4),
        )


def follow_path(
    pose: np.ndarray, waypoints: np.ndarray, spec: RobotSpec, lookahead_m: float
) -> tuple[float, float, int]:
    """Pure-pursuit command towards the path.

    Args:
        pose: (3,) estimated pose in the path's frame.
        waypoints: (M, 2) remaining path [m], M >= 1.
        lookahead_m: distance of the point steered at [m]; a longer one is smoother but cuts
            corners by about lookahead / (2 sqrt 2) on a right-angle turn.

    Returns:
        (v [m/s], w [rad/s], index of the first waypoint still ahead).
    """
    d = np.hypot(waypoints[:, 0] - pose[0], waypoints[:, 1] - pose[1])
    # Drop waypoints already passed: everything before the closest one.
    first = int(np.argmin(d))
    ahead = np.nonzero(d[first:] >= lookahead_m)[0]
    target = waypoints[first + ahead[0]] if ahead.size else waypoints[-1]
    bearing = np.arctan2(target[1] - pose[1], target[0] - pose[0])
    heading_error = float(wrap_angle(bearing - pose[2]))
    w = float(np.clip(2.0 * heading_error, -spec.max_turn_rate_radps, spec.max_turn_rate_radps))
    # Turn in place when facing away; slow down in proportion to the heading error otherwise.
    v = 0.0 if abs(heading_error) > np.pi / 3 else spec.max_speed_mps * np.cos(heading_error)
    v = min(v, float(d[-1]) / 0.5 * spec.max_speed_mps)  # ease into the goal
    return max(v, 0.0), w, first


# rotate_recovery's slowest turn: min_in_place_vel_theta of the paper's trajectory_planner.yaml
# (0.2 rad/s; the ROS default is 0.4), which rotate_recovery reads from the local planner.
ROTATE_RECOVERY_MIN_RATE_RADPS = 0.2


def rotate_recovery_rate(turned_rad: float, spec: RobotSpec) -> float:
    """rotate_recovery's command [rad/s] when it has turned ``turned_rad`` (signed, from its
    start, in (-pi, pi]): sqrt(2 a (pi - turned)), clipped to [min rate, max turn rate], with
    a the turn-acceleration limit (rotate_recovery.cpp; it slows towards the half turn)."""
    if math.isinf(spec.max_turn_accel_radps2):
        return spec.max_turn_rate_radps
    rate = math.sqrt(2.0 * spec.max_turn_accel_radps2 * (math.pi - turned_rad))
    return min(max(rate, ROTATE_RECOVERY_MIN_RATE_RADPS), spec.max_turn_rate_radps)


def unicycle_step(pose: np.ndarray, v_mps: float, w_radps: float, dt_s: float) -> np.ndarray:
    """Exact unicycle motion over dt with constant (v, w): an arc, or a line when w = 0."""
    # Plain floats: math's cos and sin are NumPy's here, bit for bit, without its per-call cost.
    x, y, th = (float(v) for v in pose)
    if abs(w_radps) < 1e-9:
        return np.array([x + v_mps * dt_s * math.cos(th), y + v_mps * dt_s * math.sin(th), th])
    th_new = th + w_radps * dt_s
    r = v_mps / w_radps
    return np.array(
        [
            x + r * (math.sin(th_new) - math.sin(th)),
            y - r * (math.cos(th_new) - math.cos(th)),
            float(wrap_angle(th_new)),
        ]
    )


def noisy_odometry(
    motion: np.ndarray, alphas: tuple[float, float, float, float], rng: np.random.Generator
) -> np.ndarray:
    """Relative motion (3,) in the robot's previous frame -> the same, as odometry measures it."""
    dx, dy, dth = motion
    trans = float(np.hypot(dx, dy))
    rot1 = float(np.arctan2(dy, dx)) if trans > 1e-6 else 0.0
    rot2 = float(wrap_angle(dth - rot1))
    a1, a2, a3, a4 = alphas
    rot1_n = rot1 + rng.normal(0.0, np.sqrt(a1 * rot1**2 + a2 * trans**2))
    trans_n = trans + rng.normal(0.0, np.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2)))
    rot2_n = rot2 + rng.normal(0.0, np.sqrt(a1 * rot2**2 + a2 * trans**2))
    return np.array(
        [trans_n * np.cos(rot1_n), trans_n * np.sin(rot1_n), float(wrap_angle(rot1_n + rot2_n))]
    )


class Robot:
    """One robot's record: its motion, its SLAM and map, its frontier list, its goal and timers.

    Every attribute is set at construction; the simulation builds one per robot at reset.

    Attributes:
        index: priority index (robot_0 first).
        true_pose: (3,) ground-truth pose in the world frame.
        est_pose: (3,) pose its localization believes, in its own frame (its start pose).
        world_from_local: (3,) its frame in the world: its start pose (known initial poses).
        slam: its pose-graph SLAM front end.
        map: its log-odds map, in its own frame.
        scan_poses: per keyframe, the pose (its frame) the scan was integrated at.
        frontiers: its own frontier list and detectors.
        waypoints: (M, 2) remaining path in its own frame, empty when idle.
        goal_xy_m: goal in its own frame, or None when idle; ``goal_world_xy_m`` the same in
            the world frame.
        released_s: when the server released it onto its goal [s]; it waits until then.
        goal_started_s, last_progress_s: the goal's timers [s] (from the release).
        path_checked_version: map version its path was last checked on (-1: not yet).
        traversal_cache: ((map version, crop box), cells, cost) of its last plan, or None; the
            next plan on a newer version updates that cost where the cells changed.
        search_cache: ((map version, crop box, window, start cell), ``planning.SearchTree`` or
            None) of its last plan to several goals, or None: a second plan from the same cell on
            the same map searches the whole map once (the tree), later ones read the tree.
        distance_m: total true distance travelled [m].
    """

    def __init__(
        self,
        index: int,
        true_pose: np.ndarray,
        spec: RobotSpec,
        slam: GraphSLAM,
        local_map: LogOddsMap,
        frontiers: FrontierList,
        scan_overlap: Callable[[np.ndarray, np.ndarray], bool],
    ) -> None:
        self.index = index
        self.spec = spec
        self.true_pose = np.asarray(true_pose, dtype=np.float64).copy()
        self.world_from_local = self.true_pose.copy()
        self.est_pose = np.zeros(3)
        self.slam = slam
        self.map = local_map
        self.scan_poses: list[np.ndarray] = []
        self.scan_overlap = scan_overlap
        self.frontiers = frontiers
        self.waypoints = np.empty((0, 2))
        self.goal_xy_m: np.ndarray | None = None
        self.goal_world_xy_m: np.ndarray | None = None
        self.released_s = 0.0
        self.goal_started_s = 0.0
        self.progress_xy_m = self.est_pose[:2].copy()  # where it last made progress
        self.last_progress_s = 0.0
        self.path_checked_version = -1
        self.traversal_cache: tuple | None = None
        self.search_cache: tuple | None = None
        self.distance_m = 0.0
        self.blocked = False  # a wall stopped the last translation
        self.turn_rate_radps = 0.0  # the last tick's turn rate [rad/s]
        self.nav_state = NavState.CONTROLLING
        self.nav_until_s = 0.0  # PLANNING: when the planner's patience runs out
        self.recovery_index = 0  # the next recovery behaviour of this goal
        self.recovery_start_yaw = 0.0  # RECOVERING: its estimated yaw when the turn began
        self.recovery_past_half = False  # RECOVERING: the turn passed 180 degrees
        self.activity_s = np.zeros(len(ACTIVITIES))  # seconds spent on each of ACTIVITIES
        self.trajectory: list[np.ndarray] = [self.true_pose[:2].copy()]

    @property
    def idle(self) -> bool:
        return self.goal_xy_m is None

    @property
    def est_world_pose(self) -> np.ndarray:
        """(3,) its estimated pose in the world frame (through its known frame)."""
        return compose(self.world_from_local, self.est_pose)

    def set_goal(
        self,
        goal_xy_m: np.ndarray,
        goal_world_xy_m: np.ndarray,
        waypoints: np.ndarray,
        released_s: float,
    ) -> None:
        """Start a goal: ``goal_xy_m`` and ``waypoints`` in the robot's frame; the robot moves,
        and the goal's timers run, from ``released_s`` on (when the server answers)."""
        self.goal_xy_m = np.asarray(goal_xy_m, dtype=np.float64)
        self.goal_world_xy_m = np.asarray(goal_world_xy_m, dtype=np.float64)
        self.waypoints = waypoints
        self.released_s = released_s
        self.goal_started_s = released_s
        self.last_progress_s = released_s
        self.progress_xy_m = self.est_pose[:2].copy()
        self.path_checked_version = -1  # a new path: check it on the next round
        self.nav_state = NavState.CONTROLLING
        self.recovery_index = 0

    def clear_goal(self) -> None:
        self.goal_xy_m = None
        self.goal_world_xy_m = None
        self.waypoints = np.empty((0, 2))

    def command(self, now_s: float) -> tuple[float, float]:
        """(v, w) towards the current path; (0, 0) when idle or not yet released."""
        if self.idle or now_s < self.released_s:
            return 0.0, 0.0
        if self.nav_state is NavState.RECOVERING:
            return 0.0, rotate_recovery_rate(
                float(wrap_angle(self.est_pose[2] - self.recovery_start_yaw)), self.spec
            )
        if self.nav_state is NavState.PLANNING or len(self.waypoints) == 0:
            return 0.0, 0.0
        # After a wall stopped it, the robot steers at the next waypoint only, which pivots it
        # back onto the (collision-free) path instead of pushing on along the cut corner.
        lookahead = 0.0 if self.blocked else self.spec.lookahead_m
        v, w, first = follow_path(self.est_pose, self.waypoints, self.spec, lookahead)
        self.waypoints = self.waypoints[first:]
        return v, w

    def move(
        self, v_mps: float, w_radps: float, dt_s: float, is_free: Callable[[float, float], bool]
    ) -> np.ndarray:
        """Move the true pose; a wall stops the translation. Returns the true relative motion.
        The turn rate reaches ``w_radps`` within the turn-acceleration limit."""
        step = self.spec.max_turn_accel_radps2 * dt_s
        if step < math.inf:
            w_radps = min(max(w_radps, self.turn_rate_radps - step), self.turn_rate_radps + step)
        self.turn_rate_radps = w_radps
        new_pose = unicycle_step(self.true_pose, v_mps, w_radps, dt_s)
        self.blocked = v_mps > 0 and not is_free(new_pose[0], new_pose[1])
        if self.blocked:
            new_pose = np.array([self.true_pose[0], self.true_pose[1], new_pose[2]])
        motion = relative(self.true_pose, new_pose)
        self.distance_m += float(np.hypot(motion[0], motion[1]))
        self.true_pose = new_pose
        self.trajectory.append(new_pose[:2].copy())
        return motion

    def goal_status(
        self, now_s: float, goal_timeout_s: float, stuck_timeout_s: float
    ) -> GoalOutcome | None:
        """The outcome of the current goal at ``now_s``, or None while it is still under way.
        While move_base plans or recovers (``nav_state``) only the goal timeout runs."""
        if self.goal_xy_m is None:  # idle
            return None
        if self.nav_state is not NavState.CONTROLLING:
            if now_s - self.goal_started_s >= goal_timeout_s:
                return GoalOutcome.TIMED_OUT
            self.last_progress_s = now_s  # move_base has no progress timer while it plans
            return None
        if float(np.hypot(*(self.goal_xy_m - self.est_pose[:2]))) <= self.spec.goal_tolerance_m:
            return GoalOutcome.REACHED
        # Progress is movement, as move_base checks it: distance to the goal may grow while
        # the robot goes round a wall or the path is replanned through newly seen space.
        if np.hypot(*(self.est_pose[:2] - self.progress_xy_m)) >= PROGRESS_M:
            self.progress_xy_m = self.est_pose[:2].copy()
            self.last_progress_s = now_s
        if now_s - self.goal_started_s >= goal_timeout_s:
            return GoalOutcome.TIMED_OUT
        if now_s - self.last_progress_s >= stuck_timeout_s:
            return GoalOutcome.ABORTED
        return None
