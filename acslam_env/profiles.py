"""Named profiles: sets of settings that make the env behave like one system.

``parallel_env(profile="ahmed2024")`` takes the profile's values as its defaults; any setting
given explicitly overrides them (``EnvConfig.from_kwargs`` applies the profile first, then the
explicit settings, and records ``profile`` in the config). ``acslam_env.profiles()`` returns
every profile as {name: {setting: (value, source)}}; printed, it is a table.

- ``default``: this env's own defaults, an *ideal, fast* system: an instant server (no time per
  request or per point, no merge timeouts), robots at 0.5 m/s that start a goal the moment the
  server answers, an 8 m / 360-beam lidar. What every setting is when no profile is named.
- ``ahmed2024``: the paper's ROS system (Ahmed et al., MFI 2024) as its public code runs it
  (MF-Ahmed/ACSLAM_Karto over JulioPlaced/active_graph_slam): a server that serves one request
  at a time and takes seconds per request and per evaluated point, a merge-points call that
  times out on long lists, robots capped at 0.35 m/s with a 90 s goal wait, a 12 m / 720-beam
  lidar. Every value cites the line of ``docs/reference/ahmed2024-real-system.md`` (which names the
  file of the public code) or the section of the paper it comes from.

Placed's candidate pipeline is in ``ahmed2024`` as his launch file, filter node and server run
it: the OpenCV and the global and local RRT detectors, each robot's points clustered by mean
shift (1.5 m), centres with less than 0.45 m² of unknown within 1 m or on costmap cells >= 70
dropped, the lists concatenated with exact duplicates removed. So is his controller's reward
and planner: move_base's navfn refusing unknown space within a 45 m rolling window, for the
robots' goals and for the reward's paths alike, one hallucinated node per 0.5 m of path (100
navfn points) and the hallucinated loop closures (``acslam_env.reward``). So are
the paper's start poses (``start_layout="paper"``): on ``willow_garage`` and ``aws_hospital``
robot i starts at the i-th pose of the launch files (``acslam_env.world.PAPER_START_POSES``,
Gazebo world frame, yaw 0; the hospital's third is moved off furniture, see there), for up to
three robots; on any other map, or with more robots, the poses are drawn from the seed as by
default. An explicit ``start_poses`` overrides it. Open Karto's sequential scan matcher is in
``ahmed2024`` as ``keyframe_edges="scan_match"``: each keyframe edge is a scan match whose error
follows the scan's geometry (``acslam_env.slam.scan_matching``). move_base is in ``ahmed2024``
as its code runs with the paper's launch files (``acslam_env.move_base``): navfn's goal rule,
the planner's patience, the default recovery behaviours and the abort, with
TrajectoryPlannerROS's turn limits from the paper's ``trajectory_planner.yaml``; so is
Placed's 5 s filter store (``frontier_memory_s``), and Gazebo's real-time factor, fitted to the
public runs' pace (``docs/results/calibration.md``). Not (yet) in ``ahmed2024``, though the
reference describes them: Karto's loop matcher (loop closures stay the simulated
ones of ``acslam_env.slam.graph_slam``) and its keyframe spacing; their settings keep the
default values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["PROFILES", "Profiles", "profile_names", "profile_settings", "profiles"]

_REF = "docs/reference/ahmed2024-real-system.md"

# name -> {setting: (value, source)}. The default profile's values are EnvConfig's field
# defaults for the settings ahmed2024 sets (a test checks that they agree).
PROFILES: dict[str, dict[str, tuple[Any, str]]] = {
    "default": {
        "server_time_per_request_s": (0.0, "acslam_env default: an instant server"),
        "server_time_per_point_s": (0.0, "acslam_env default: an instant server"),
        "server_capacity": (1, "acslam_env default: one goal per server cycle (async)"),
        "server_period_s": (1.0, "acslam_env default: a 1 s server cycle"),
        "controller_overhead_s": (0.0, "acslam_env default: a goal starts when the server answers"),
        "merge_timeout_share": (0.0, "acslam_env default: merge-points never times out"),
        "merge_timeout_min_points": (50, "acslam_env default (inactive: share 0)"),
        "merge_timeout_s": (2.5, "acslam_env default (inactive: share 0)"),
        "max_candidates": (32, "acslam_env default: a 32-row candidate table"),
        "max_speed_mps": (0.5, "acslam_env default: an ideal, fast robot"),
        "goal_timeout_s": (120.0, "acslam_env default"),
        "goal_tolerance_m": (0.3, "acslam_env default"),
        "lidar_range_m": (8.0, "acslam_env default"),
        "lidar_beams": (360, "acslam_env default: one beam per degree"),
        "frontier_cluster_bandwidth_m": (0.0, "acslam_env default: no clustering"),
        "frontier_min_unknown_m2": (0.0, "acslam_env default: no information-gain filter"),
        "frontier_unknown_radius_m": (1.0, "acslam_env default (inactive: 0 m² minimum)"),
        "frontier_costmap_threshold": (0, "acslam_env default: no costmap filter"),
        "candidate_merge": (
            "radius",
            "acslam_env default: points within candidate_merge_radius_m (0.5 m) become one",
        ),
        "frontier_detectors": (("opencv",), "acslam_env default: the OpenCV detector only"),
        "frontier_memory_s": (
            0.0,
            "acslam_env default: no memory, each list made afresh from the current detections",
        ),
        "start_layout": (
            "seeded",
            "acslam_env default: start poses drawn close together from "
            "the reset seed (start_spread_m)",
        ),
        "unknown_cost": (2.0, "acslam_env default: unknown cells passable at twice the cost"),
        "planner_window_m": (None, "acslam_env default: the planner sees the robot's whole map"),
        "hallucination_node_spacing_m": (
            None,
            "acslam_env default: one hallucinated node per 100 path points of the map's "
            "grid (PLAN_POINT_TH_ counted on this grid)",
        ),
        "hallucination_loop_closures": (
            False,
            "acslam_env default: the hallucinated chain alone, no closures",
        ),
        "keyframe_edges": ("odometry", "acslam_env default: dead reckoning between keyframes"),
        "navfn_goal_tolerance_m": (
            None,
            "acslam_env default: a goal is planned like a reward's path, to the cheapest "
            "cell within the goal tolerance; one no path reaches is aborted at once",
        ),
        "planner_patience_s": (5.0, "acslam_env default (inactive: navfn_goal_tolerance_m None)"),
        "recovery_behaviors": ((), "acslam_env default: no recovery behaviours"),
        "real_time_factor": (1.0, "acslam_env default: the robots' clock is the env's"),
        "max_turn_rate_radps": (1.5, "acslam_env default"),
        "max_turn_accel_radps2": (math.inf, "acslam_env default: no turn-acceleration limit"),
        "planner_resolution_m": (
            0.2,
            "acslam_env default: candidates ranked on a 0.2 m grid, the assigned goal's path "
            "planned at the map's resolution (docs/results/speed.md: 1.75x faster on Willow "
            "Garage)",
        ),
    },
    "ahmed2024": {
        "server_time_per_request_s": (
            6.7,
            f"{_REF}, Server and timing: fit of seconds per request against points per "
            "request on the public 3-robot server-bound runs, about 6.7 s fixed",
        ),
        "server_time_per_point_s": (
            2.4,
            f"{_REF}, Server and timing: the same fit's slope, 2.41 s per point on Willow "
            "Garage, 2.37 s on the hospital; 2.4, the value both give at the precision of the "
            "6.7 s intercept (set 2.41 or 2.37 explicitly for one map)",
        ),
        "server_capacity": (
            1,
            f"{_REF}, Server and timing: one request at a time, the manager holds the server "
            "until the robot's reward matrix is back (async manager.py); paper III-C: the server "
            "is used once at a time",
        ),
        "server_period_s": (1.0, f"{_REF}, Server and timing: the controller loop's 1 Hz rate"),
        "controller_overhead_s": (
            1.5,
            f"{_REF}, Server and timing: controller loop overheads, sleep(1) and a 0.5 s "
            "delay per cycle (the 1 Hz rate is server_period_s)",
        ),
        "merge_timeout_share": (
            0.85,
            f"{_REF}, Server and timing: 80-90 % of the requests whose input list has "
            ">= 50 points time out; 0.85, the middle of that range",
        ),
        "merge_timeout_min_points": (
            50,
            f"{_REF}, Server and timing: the >= 50-point lists of that share",
        ),
        "merge_timeout_s": (
            2.5,
            f"{_REF}, Server and timing: the merge-points client times out at 2.5 s and "
            "returns an empty list (logged with RAD = PER_UNK = 0)",
        ),
        "max_candidates": (
            128,
            f"{_REF}, Frontier candidates: the server concatenates every robot's list with "
            "no cap, lists of 27-50 points (median) up to about 100; 128 holds them all",
        ),
        "max_speed_mps": (
            0.35,
            f"{_REF}, Robots and navigation: TrajectoryPlannerROS (the DWA line is "
            "commented out in move_baseSafe.launch), max 0.35 m/s in trajectory_planner.yaml; "
            "the paper (III) names DWA, whose file says 0.2 m/s: the code ran the figures",
        ),
        "goal_timeout_s": (90.0, f"{_REF}, Server and timing: sendGoal waits up to 90 s"),
        "goal_tolerance_m": (0.25, f"{_REF}, Robots and navigation: goal tolerance about 0.25 m"),
        "lidar_range_m": (
            12.0,
            f"{_REF}, Robots and navigation: lidar of the robot model, about 12 m",
        ),
        "lidar_beams": (720, f"{_REF}, Robots and navigation: lidar of the robot model, 720 beams"),
        "frontier_cluster_bandwidth_m": (
            1.5,
            f"{_REF}, Frontier candidates: the filter node clusters points with MeanShift "
            "(bandwidth 1.5 m)",
        ),
        "frontier_min_unknown_m2": (
            0.45,
            f"{_REF}, Frontier candidates: the filter drops points with less than "
            "0.45 m² of unknown within 1 m",
        ),
        "frontier_unknown_radius_m": (
            1.0,
            f"{_REF}, Frontier candidates: the same line's 'within 1 m', read as a disc "
            "(the square window the reference names is PER_UNK's, in server_merge.py)",
        ),
        "frontier_costmap_threshold": (
            70,
            f"{_REF}, Frontier candidates: the filter drops points on costmap cells >= 70 "
            "(here: obstacle cells and cells within robot_radius_m of one)",
        ),
        "candidate_merge": (
            "exact",
            f"{_REF}, Frontier candidates: the server concatenates every robot's "
            "list and removes exact duplicates only",
        ),
        "frontier_detectors": (
            ("opencv", "rrt_global", "rrt_local"),
            f"{_REF}, Frontier candidates: OpenCV "
            "detector plus global and local RRT detectors (graph_dopt.launch)",
        ),
        "frontier_memory_s": (
            5.0,
            f"{_REF}, Frontier candidates: the filter node (filter.py of "
            "JulioPlaced/active_graph_slam) stores every point the detectors publish, refreshes "
            "the time of one published again at the same coordinates, deletes those older than "
            "5 s, and clusters and checks the whole store each cycle; the store is not replaced "
            "by the surviving centres (that line, rrt_exploration's, is commented out)",
        ),
        "start_layout": (
            "paper",
            f"{_REF}, Robots and navigation: start poses in the Gazebo world frame, "
            "hospital (1, 8), (-10, 0 or 2), (10, 0); Willow Garage (-6, 0), (-6, 6), (7, -7); "
            "yaw 0 (the launch files). Robot i at the i-th (up to 3 robots) on willow_garage and "
            "aws_hospital, seeded elsewhere. Hospital: (-10, 2), the async launch file's and "
            "where a 0.2 m disc fits; (10, 0) is inside furniture on this map, so (10, 2) "
            "(acslam_env.world.PAPER_START_POSES says why). The paper's runs started from these "
            "same poses: under ahmed2024 the seeds of an episode on those maps differ only "
            "through the seeded noise (odometry, lidar, scan matching, the RRT detectors' "
            "draws), not through start poses",
        ),
        "unknown_cost": (
            math.inf,
            f"{_REF}, Robots and navigation: global planner navfn, unknown space not "
            "allowed (NavfnROS allow_unknown: false, base_global_planner_params.yaml); the "
            "controller's makePlan is the same planner, so the reward's paths avoid it too; "
            "with navfn_goal_tolerance_m 0 a point on an unknown cell is unreachable",
        ),
        "planner_window_m": (
            45.0,
            f"{_REF}, Robots and navigation: a 45 m rolling window (Server and timing: "
            "make_plan on a 45 x 45 m global costmap); points more than 22.5 m from the robot "
            "along x or y are unreachable, for goals and for the reward (-inf)",
        ),
        "hallucination_node_spacing_m": (
            0.5,
            f"{_REF}, Reward: one node per 100 plan points (PLAN_POINT_TH_) of navfn's "
            "plan on the 0.01 m costmap; navfn's calcPath steps half a cell along the "
            "gradient (pathStep = 0.5 in navfn.cpp), so 100 points are 0.5 m of path (the "
            "reference's 'about 1 m' counts one point per cell)",
        ),
        "hallucination_loop_closures": (
            True,
            f"{_REF}, Reward: loop-closure edges where the share of occupied cells "
            "around the path exceeds 3 % (hallucinateGraph, controller_graphD.py: "
            "find_overlapping_neighbors(id_new, 2.0), LC_info_i > 0.03)",
        ),
        "keyframe_edges": (
            "scan_match",
            f"{_REF}, SLAM: Open Karto matches every scan against the recent ones "
            "(sequential scan matcher), so a keyframe edge is a scan match, not dead reckoning "
            "(acslam_env.slam.scan_matching: Open Karto's fine search steps, 0.01 m and 0.2°, "
            "from its Mapper.cpp defaults)",
        ),
        "navfn_goal_tolerance_m": (
            0.0,
            f"{_REF}, Robots and navigation: move_base plans a goal with navfn, whose "
            "default_tolerance is 0.0 (navfn_ros.cpp; the launch files set no other): the plan "
            "must end on the goal's cell, and navfn's setCostmap makes inscribed (253), lethal "
            "(254) and, with allow_unknown false, unknown (255) cells impassable (navfn.cpp)",
        ),
        "planner_patience_s": (
            5.0,
            f"{_REF}, Robots and navigation: move_base's planner_patience, 5 s by default "
            '(move_base.cpp: private_nh.param("planner_patience", planner_patience_, 5.0))',
        ),
        "recovery_behaviors": (
            ("clear", "rotate", "clear", "rotate"),
            f"{_REF}, Robots and navigation: move_base's default recovery behaviours "
            "(move_base.cpp, loadDefaultRecoveryBehaviors: conservative_reset, rotate_recovery, "
            "aggressive_reset, rotate_recovery; clearing_rotation_allowed true)",
        ),
        "real_time_factor": (
            0.27,
            f"{_REF}, What the real runs did (calibration figures): a fit "
            "(docs/results/calibration.md): "
            "the value that minimises the run-weighted squared log error of distance per robot "
            "and requests (sync: rounds) per 1000 s over the four Willow Garage settings, "
            "acslam, 2 seeds of 1200 s at 0.2, 0.3 and 1.0, interpolated log-log; RMS log "
            "residual 0.42 (a factor 1.5). Distance alone gives 0.21, requests alone 0.46: no "
            "one factor fits both (the robots here drive about twice as far per goal)",
        ),
        "max_turn_rate_radps": (
            3.0,
            f"{_REF}, Robots and navigation: TrajectoryPlannerROS, whose limits are in "
            "trajectory_planner.yaml (MF-Ahmed/ACSLAM_Karto, MAGS branch, "
            "graph_d_exploration/param): max_vel_theta 3.0; rotate_recovery reads the same",
        ),
        "max_turn_accel_radps2": (
            1.0,
            f"{_REF}, Robots and navigation: the same trajectory_planner.yaml, acc_lim_theta "
            "1.0 (its acc_lim_x 1.5 m/s² reaches 0.35 m/s within one 0.25 s tick: not modelled)",
        ),
        "planner_resolution_m": (
            None,
            f"{_REF}, Server and timing: the controller calls navfn make_plan for every "
            "point on the full-resolution global costmap, and move_base plans its goal on the "
            "same costmap: every path at the map's resolution",
        ),
    },
}


class Profiles(dict):
    """{profile: {setting: (value, source)}}; ``str()`` is a table of every value and source."""

    def __str__(self) -> str:
        lines = []
        for name, settings in self.items():
            lines.append(f"profile {name!r}:")
            width = max((len(s) for s in settings), default=0)
            for setting, (value, source) in settings.items():
                lines.append(f"  {setting:<{width}}  {value!r:<6}  {source}")
        return "\n".join(lines)


def profile_names() -> tuple[str, ...]:
    """The names a ``profile`` setting accepts: ("default", "ahmed2024")."""
    return tuple(PROFILES)


def profiles() -> Profiles:
    """Every profile: {name: {setting: (value, source)}}; ``print(profiles())`` shows a table."""
    return Profiles({name: dict(settings) for name, settings in PROFILES.items()})


def profile_settings(name: str) -> Mapping[str, Any]:
    """{setting: value} of profile ``name`` (the caller checks the name)."""
    return {setting: value for setting, (value, _) in PROFILES[name].items()}
