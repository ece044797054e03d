"""Every setting of the env, its unit, its default and its allowed range, in one dataclass.

``EnvConfig.from_kwargs(**settings)`` rejects unknown names and out-of-range values with a
``ConfigError`` (also a ``ValueError``) that names the setting and what is allowed. A
``profile`` (``acslam_env.profiles``) gives its values as defaults: ``from_kwargs`` applies the
profile first, then every explicit setting over it (constructing ``EnvConfig(...)`` directly
records the name only).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import MISSING, dataclass, fields
from typing import Any

from acslam_env.config_fields import check_setting, plain_value, setting
from acslam_env.errors import ConfigError
from acslam_env.profiles import profile_names, profile_settings
from acslam_env.world.catalog import MAP_STYLES
from acslam_env.world.floorplan import AREA_RANGE_M2

# α1..α4 of the odometry noise model (acslam_env.robot): wheel odometry with IMU-aided heading
# (rotation 3% of itself, 0.01 rad per √m of travel; translation 4.5% of itself).
DEFAULT_ODOMETRY_ALPHAS = (0.001, 0.0001, 0.002, 0.0001)


@dataclass(frozen=True)
class EnvConfig:
    """Settings of ``acslam_env.parallel_env``; see each field's ``metadata['doc']``."""

    profile: str = setting(
        "default",
        "named set of defaults (acslam_env.profiles()): default, the ideal fast "
        "system; ahmed2024, the paper's ROS system; explicit settings override it",
        choices=profile_names(),
    )
    map: str = setting("hospital", "preset name (see acslam_env.presets()) or a map_server yaml")
    map_seed: int | None = setting(
        None,
        "seed of a fresh procedural layout for a preset; None: the preset's own layout",
        optional=True,
        lo=0,
    )
    map_area_m2: float | None = setting(
        None,
        "free floor area of a procedural preset's layout (generate_floorplan's area_m2): "
        "a building of the preset's kind of this size; None: the preset's own size; an error "
        "for a shipped map or a yaml",
        "m²",
        lo=AREA_RANGE_M2[0],
        hi=AREA_RANGE_M2[1],
        optional=True,
    )
    map_style: str = setting(
        "plan",
        "plan: the ground truth as drawn; slam: made ragged like a SLAM-made map "
        "(acslam_env.world.slam_style: walls grown 0-2 cells cell by cell, unknown speckle, "
        "read as walls) with a seed derived from map_seed (0 when it is None). Allowed for every "
        "map: on a shipped SLAM-made map it adds more of the same raggedness, and one rule for "
        "all maps keeps a map list and a style independent",
        choices=MAP_STYLES,
    )
    num_robots: int = setting(3, "number of robots", lo=1, hi=32)
    coordination: str = setting(
        "async",
        "async: decide when any robot is idle; sync: when all are",
        choices=("async", "sync"),
    )
    slam: str = setting(
        "pose_graph",
        "localization: pose_graph (with loop closures), odometry (no loop "
        "closures: dead reckoning, or the scan matcher's drift with keyframe_edges=scan_match) "
        "or perfect (the true pose)",
        choices=("pose_graph", "odometry", "perfect"),
    )
    map_merge: str = setting(
        "known",
        "frames of the merged map: known (from the start poses) or estimated (feature "
        "matching of the maps, as multirobot_map_merge without initial poses)",
        choices=("known", "estimated"),
    )
    merge_confidence: float = setting(
        1.0,
        "estimated merging leaves a map out until a match reaches this confidence (then "
        "keeps its last confident frame)",
        lo=0.0,
        hi=100.0,
    )
    merge_period_s: float = setting(
        10.0, "how often estimated frames are re-estimated", "s", lo=0.1
    )
    max_time_s: float = setting(1200.0, "episode length (truncation)", "s", lo=1.0)
    dt_s: float = setting(0.25, "simulation tick", "s", lo=0.01, hi=1.0)
    real_time_factor: float = setting(
        1.0,
        "simulated seconds per second of the env's clock, as Gazebo's real-time factor while "
        "the logs count wall-clock seconds: the robots move, and their ROS timers run "
        "(goal_timeout_s, stuck_timeout_s, planner_patience_s, controller_overhead_s, "
        "server_period_s, retarget_period_s, rrt_rate_hz) this much slower than the env's "
        "clock, on which the server's time per request and per point is counted",
        lo=0.01,
        hi=1.0,
    )
    max_candidates: int = setting(32, "size of the candidate table", lo=1, hi=1024)
    server_period_s: float = setting(1.0, "period of the server cycle", "s", lo=0.01)
    retarget_period_s: float = setting(
        0.0,
        "busy robots may also be given a new goal at a decision point every this long "
        "(at the first server cycle at or after each multiple of it from reset at which the "
        "server is free), as explore_lite's periodic re-planning; 0: never (a decision comes "
        "only when robots are idle)",
        "s",
        lo=0.0,
    )
    server_capacity: int = setting(
        1, "goal requests served per server cycle in async mode", lo=1, hi=64
    )
    server_time_per_point_s: float = setting(
        0.0, "simulated server time charged per evaluated frontier point", "s", lo=0.0
    )
    server_time_per_request_s: float = setting(
        0.0,
        "simulated server time charged once per robot request that uses the server "
        "(sync: a round costs the maximum over robots, async: the sum)",
        "s",
        lo=0.0,
    )
    controller_overhead_s: float = setting(
        0.0,
        "a robot whose request used the server starts its goal (and its timers) this long "
        "after the server releases it: the controller loop's overheads",
        "s",
        lo=0.0,
    )
    merge_timeout_share: float = setting(
        0.0,
        "share of the merge-points requests on long lists (merge_timeout_min_points) "
        "that time out and return no points, spread evenly; 0: none",
        lo=0.0,
        hi=1.0,
    )
    merge_timeout_min_points: int = setting(
        50, "a merge-points request on at least this many points is a long one", lo=1
    )
    merge_timeout_s: float = setting(
        2.5, "a timed-out merge-points request holds the server this long", "s", lo=0.0
    )
    lidar_beams: int = setting(360, "beams per scan", lo=1, hi=4096)
    lidar_fov_rad: float = setting(
        2 * math.pi, "lidar field of view", "rad", lo=0.01, hi=2 * math.pi
    )
    lidar_range_m: float = setting(8.0, "lidar maximum range", "m", lo=0.1, hi=100.0)
    lidar_noise_std_m: float = setting(0.01, "lidar range noise (std)", "m", lo=0.0, hi=1.0)
    robot_radius_m: float = setting(0.2, "robot footprint radius", "m", lo=0.01, hi=2.0)
    max_speed_mps: float = setting(0.5, "robot speed limit", "m/s", lo=0.01, hi=10.0)
    max_turn_rate_radps: float = setting(1.5, "robot turn-rate limit", "rad/s", lo=0.01, hi=20.0)
    max_turn_accel_radps2: float = setting(
        math.inf,
        "robot turn acceleration limit (TrajectoryPlannerROS's acc_lim_theta): the turn rate "
        "changes by at most this much per second; inf: none",
        "rad/s²",
        lo=0.01,
        inf_ok=True,
    )
    odometry_alphas: tuple[float, float, float, float] = setting(
        DEFAULT_ODOMETRY_ALPHAS,
        "α1..α4 of the odometry noise model (Probabilistic Robotics, 5.4)",
        lo=0.0,
        hi=1.0,
    )
    keyframe_distance_m: float = setting(
        0.5, "a keyframe is added after this much travel", "m", lo=0.01, hi=10.0
    )
    keyframe_rotation_rad: float = setting(
        0.5, "... or after this much rotation", "rad", lo=0.01, hi=2 * math.pi
    )
    keyframe_edges: str = setting(
        "odometry",
        "measurement of the edge between consecutive keyframes: odometry (dead "
        "reckoning, the odometry since the last keyframe and its covariance) or scan_match (Open "
        "Karto's sequential scan matcher: the true relative pose plus noise whose information "
        "is the odometry's plus the scan's point-to-line ICP information, so a corridor leaves "
        "its axis to the odometry)",
        choices=("odometry", "scan_match"),
    )
    loop_closure_radius_m: float = setting(
        2.0, "loop closures are sought among keyframes this close (estimated)", "m", lo=0.0, hi=50.0
    )
    loop_closure_min_node_gap: int = setting(
        20, "... and more than this many keyframes back", lo=1, hi=100000
    )
    loop_closure_probability: float = setting(
        1.0, "probability that the scan matcher finds a valid closure", lo=0.0, hi=1.0
    )
    loop_closure_separation: int = setting(
        3, "keyframes between two loop closures of one robot", lo=1, hi=100000
    )
    scan_match_std_xy_m: float = setting(
        0.02, "noise (std) of a loop closure's measured translation", "m", lo=1e-6, hi=1.0
    )
    scan_match_std_yaw_rad: float = setting(
        0.005, "noise (std) of a loop closure's measured rotation", "rad", lo=1e-7, hi=1.0
    )
    pose_graph_solver: str = setting(
        "ldlt",
        "linear solver of the pose graph's Levenberg-Marquardt steps "
        "(acslam_env.slam.linear_solvers): superlu (SciPy's SuperLU, ordered and factorised "
        "afresh at every step) or ldlt (a compiled sparse LDLᵀ, its ordering and "
        "symbolic analysis once per optimisation: the same χ² to 1e-9 relative, not "
        "the same bits)",
        choices=("superlu", "ldlt"),
    )
    goal_tolerance_m: float = setting(
        0.3, "a goal is reached within this distance", "m", lo=0.01, hi=5.0
    )
    goal_timeout_s: float = setting(120.0, "a goal not reached by then is given up", "s", lo=1.0)
    stuck_timeout_s: float = setting(
        15.0, "a goal is aborted after this long without moving 0.1 m", "s", lo=1.0
    )
    navfn_goal_tolerance_m: float | None = setting(
        None,
        "move_base's global planner for a robot's goal, as navfn's default_tolerance: the plan "
        "ends at a passable cell within this square half-side of the goal (0: the goal's own "
        "cell must be passable, not unknown with unknown_cost inf, nor within the inflation of "
        "an obstacle); a goal it cannot plan waits out planner_patience_s and the recovery "
        "behaviours, then is aborted; None: the goal is planned like a reward's path, to the "
        "cheapest cell within goal_tolerance_m plus robot_radius_m",
        "m",
        lo=0.0,
        hi=10.0,
        optional=True,
    )
    planner_patience_s: float = setting(
        5.0,
        "move_base's planner_patience: how long a robot with no plan to its goal keeps trying "
        "before its first recovery behaviour (only with navfn_goal_tolerance_m set)",
        "s",
        lo=0.0,
        hi=600.0,
    )
    recovery_behaviors: tuple[str, ...] = setting(
        (),
        "move_base's recovery behaviours, in order, run one by one while a goal has no plan "
        "after planner_patience_s (re-planning after each; the goal is aborted after the "
        "last): 'clear' (clear_costmap_recovery: the map a robot plans on is its SLAM map, "
        "which a reset leaves as it is, so it takes no time and changes no plan) and 'rotate' "
        "(rotate_recovery: a full turn in place, scanning as it turns); move_base's defaults "
        "are ('clear', 'rotate', 'clear', 'rotate'); (): none",
        choices_each=("clear", "rotate"),
        empty_ok=True,
    )
    unknown_cost: float = setting(
        2.0,
        "path cost of an unknown cell relative to a free one; inf: unknown space is "
        "impassable, as navfn with allow_unknown false (goals are still reached at a free cell "
        "within goal_tolerance_m plus robot_radius_m of them, unless navfn_goal_tolerance_m "
        "asks for the goal's own cell)",
        lo=1.0,
        hi=1000.0,
        inf_ok=True,
    )
    planner_window_m: float | None = setting(
        None,
        "side of the square window, centred on the robot and aligned with its map, that "
        "its planner sees, as move_base's rolling global costmap: paths stay inside it and "
        "points outside it are unreachable (for goals and rewards alike); None: no window",
        "m",
        lo=1.0,
        hi=10000.0,
        optional=True,
    )
    planner_resolution_m: float | None = setting(
        0.2,
        "cell side of the coarse grid on which a robot's planner ranks its candidates "
        "(the cost map max-pooled onto it: a coarse cell is passable when any of its cells is, "
        "at the cost of its dearest passable one); only the assigned goal's path is then "
        "planned at the map's resolution (an A* search), and a goal that search cannot reach "
        "is aborted as unreachable; the coarse side is the largest whole multiple of the map's "
        "resolution not above this (at least one cell: 0.2 m on a 0.05 m map, 0.18 m on a "
        "0.03 m one); None: rank at the map's resolution",
        "m",
        lo=0.001,
        hi=10.0,
        optional=True,
    )
    hallucination_node_spacing_m: float | None = setting(
        None,
        "the D-optimality reward hallucinates one pose-graph node per this much of the "
        "planned path (ceil(length / spacing) nodes, plus one at its end); None: one per 100 "
        "path points of the map's grid, Placed's PLAN_POINT_TH_ counted on this grid (5 m at "
        "0.05 m)",
        "m",
        lo=0.01,
        hi=1000.0,
        optional=True,
    )
    hallucination_loop_closures: bool = setting(
        False,
        "the D-optimality reward also hallucinates loop closures from each new node to "
        "the old nodes it overlaps where the map around it is more than 3 % occupied, as "
        "Placed's controller (acslam_env.reward); False: the chain alone",
    )
    frontier_min_radius_px: float = setting(
        5.0, "frontier contours whose enclosing radius is not above this are dropped", "px", lo=0.0
    )
    frontier_detectors: tuple[str, ...] = setting(
        ("opencv",),
        "frontier detectors whose points make each robot's frontier list; Placed's system "
        "runs all three: ('opencv', 'rrt_global', 'rrt_local')",
        choices_each=("opencv", "rrt_global", "rrt_local"),
    )
    frontier_memory_s: float = setting(
        0.0,
        "each robot's filter keeps every point its detectors published in the last this many "
        "seconds and clusters and checks all of them at every update, as Placed's filter node "
        "(filter.py: a point stays 5 s after it was last published, whether or not it is "
        "found again); 0: the list is made afresh from the current OpenCV points and the RRT "
        "points whose cell is still a frontier",
        "s",
        lo=0.0,
        hi=1e6,
    )
    rrt_global_eta_m: float = setting(
        15.0, "steer step of the global RRT detector", "m", lo=0.05, hi=100.0
    )
    rrt_local_eta_m: float = setting(
        1.0, "steer step of the local RRT detector", "m", lo=0.05, hi=100.0
    )
    rrt_rate_hz: float = setting(
        100.0, "RRT iterations per simulated second, per detector", "1/s", lo=0.0, hi=1e5
    )
    frontier_canny_high: float = setting(
        100.0,
        "Canny high threshold of the frontier detector. Placed's code has 255, which "
        "keeps a free/unknown boundary only where it touches a wall (their system found the "
        "rest with RRT detectors); 100 keeps every one",
        lo=1.0,
        hi=1000.0,
    )
    frontier_cluster_bandwidth_m: float = setting(
        0.0,
        "each robot's frontier list is clustered by mean shift with this bandwidth and "
        "replaced by the cluster centres, as Placed's filter node (1.5 m); 0: no clustering",
        "m",
        lo=0.0,
        hi=20.0,
    )
    frontier_min_unknown_m2: float = setting(
        0.0,
        "points of a robot's list with less unknown area than this within "
        "frontier_unknown_radius_m on its map are dropped, as Placed's filter (0.45 m²); "
        "0: none",
        "m²",
        lo=0.0,
        hi=1000.0,
    )
    frontier_unknown_radius_m: float = setting(
        1.0, "radius of the disc of frontier_min_unknown_m2", "m", lo=0.05, hi=20.0
    )
    frontier_costmap_threshold: int = setting(
        0,
        "points of a robot's list on a cell of its costmap at or above this are dropped, as "
        "Placed's filter (70); the costmap is 100 on obstacles, 99 within robot_radius_m of "
        "one, 0 elsewhere; 0: none",
        lo=0,
        hi=100,
    )
    candidate_merge: str = setting(
        "radius",
        "how the server merges the robots' lists: radius (points within "
        "candidate_merge_radius_m become one) or exact (concatenate, drop exact duplicates "
        "only, as Placed's server)",
        choices=("radius", "exact"),
    )
    candidate_merge_radius_m: float = setting(
        0.5,
        "candidates closer than this are merged into one (candidate_merge radius)",
        "m",
        lo=0.0,
        hi=10.0,
    )
    blacklist_radius_m: float = setting(
        0.5,
        "candidates this close to a goal that already ended are left out; 0: never",
        "m",
        lo=0.0,
        hi=10.0,
    )
    info_radius_m: float = setting(
        1.0, "radius of the unknown-fraction feature around a candidate", "m", lo=0.05, hi=10.0
    )
    done_coverage: float = setting(
        0.99, "terminate once this share of the reachable free area is explored", lo=0.0, hi=1.0
    )
    start_poses: tuple | None = setting(
        None,
        "explicit start poses ((x, y, yaw), ...) in the world frame; None: by start_layout",
        "m, m, rad",
        optional=True,
    )
    start_layout: str = setting(
        "seeded",
        "start poses when start_poses is None: seeded (drawn close together from the "
        "reset seed) or paper (the paper's start poses on willow_garage and aws_hospital, from "
        "its launch files: acslam_env.world.PAPER_START_POSES, up to 3 robots; seeded on any "
        "other map or for more robots)",
        choices=("seeded", "paper"),
    )
    start_spread_m: float = setting(
        1.0, "seeded start poses lie within this of each other", "m", lo=0.0, hi=50.0
    )
    reward_travel_weight: float = setting(
        0.0,
        "reward term: minus this times the metres the team travelled in the step",
        "1/m",
        lo=0.0,
    )
    reward_uncertainty_weight: float = setting(
        0.0,
        "reward term: this times the step's change of the sum over robots of log "
        "D-optimality of their pose graphs (rises with loop closures)",
        lo=0.0,
    )
    obs_map_crop_px: int = setting(
        0, "side of the egocentric merged-map crop in the observation; 0: none", "px", lo=0, hi=512
    )
    obs_map_crop_m: float = setting(16.0, "side of that crop", "m", lo=0.5, hi=200.0)
    state_map_px: int = setting(
        64, "side of the downsampled merged map in the global state (state())", "px", lo=4, hi=512
    )
    render_mode: str | None = setting(
        None, "rgb_array, human or None", choices=("rgb_array", "human"), optional=True
    )

    def env_s(self, ros_s: float) -> float:
        """A duration of the robots' ROS clock [s] on the env's clock [s]
        (``real_time_factor``)."""
        return ros_s / self.real_time_factor

    @classmethod
    def from_kwargs(cls, **settings: Any) -> EnvConfig:
        known = {f.name for f in fields(cls)}
        for name in settings:
            if name not in known:
                close = difflib.get_close_matches(name, known, n=3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise ConfigError(
                    f"unknown setting {name!r}{hint}. Valid settings: {', '.join(sorted(known))}"
                )
        defaults = {f.name: f.default for f in fields(cls)}
        profile = plain_value(settings.get("profile", "default"), "")
        if not isinstance(profile, str) or profile not in profile_names():
            raise ConfigError(
                f"setting 'profile' is {profile!r}; valid profiles: "
                f"{', '.join(profile_names())} (see acslam_env.profiles())"
            )
        # The profile's values first, then every explicit setting over them.
        merged = {**profile_settings(profile), **settings}
        config = cls(**{name: plain_value(value, defaults[name]) for name, value in merged.items()})
        config.validate()
        return config

    def validate(self) -> None:
        for f in fields(self):
            check_setting(f.name, getattr(self, f.name), f.default, f.metadata)
        if self.start_poses is not None and len(self.start_poses) != self.num_robots:
            raise ConfigError(
                f"start_poses has {len(self.start_poses)} poses; num_robots is {self.num_robots}"
            )

    @classmethod
    def table(cls) -> list[tuple[str, str, Any, str]]:
        """(name, unit, default, meaning) of every setting, for documentation."""
        return [
            (
                f.name,
                f.metadata["unit"],
                f.default if f.default is not MISSING else None,
                f.metadata["doc"],
            )
            for f in fields(cls)
        ]
