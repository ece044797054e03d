"""Profiles: named sets of defaults, each value with its source; explicit settings win."""

from dataclasses import fields

import numpy as np
import pytest

import acslam_env
from acslam_env.config import EnvConfig
from acslam_env.errors import ConfigError

REFERENCE = "docs/reference/ahmed2024-real-system.md"

# The ahmed2024 values, as reference/ahmed2024-real-system.md gives them.
AHMED2024 = {
    "server_time_per_request_s": 6.7,
    "server_time_per_point_s": 2.4,
    "server_capacity": 1,
    "server_period_s": 1.0,
    "controller_overhead_s": 1.5,
    "merge_timeout_share": 0.85,
    "merge_timeout_min_points": 50,
    "merge_timeout_s": 2.5,
    "max_candidates": 128,
    "max_speed_mps": 0.35,
    "goal_timeout_s": 90.0,
    "goal_tolerance_m": 0.25,
    "lidar_range_m": 12.0,
    "lidar_beams": 720,
    "frontier_cluster_bandwidth_m": 1.5,
    "frontier_min_unknown_m2": 0.45,
    "frontier_unknown_radius_m": 1.0,
    "frontier_costmap_threshold": 70,
    "candidate_merge": "exact",
    "frontier_detectors": ("opencv", "rrt_global", "rrt_local"),
    "frontier_memory_s": 5.0,
    "start_layout": "paper",
    "keyframe_edges": "scan_match",
    "planner_resolution_m": None,
    "navfn_goal_tolerance_m": 0.0,
    "planner_patience_s": 5.0,
    "recovery_behaviors": ("clear", "rotate", "clear", "rotate"),
    "max_turn_rate_radps": 3.0,
    "real_time_factor": 0.27,
    "max_turn_accel_radps2": 1.0,
    "unknown_cost": float("inf"),
    "planner_window_m": 45.0,
    "hallucination_node_spacing_m": 0.5,
    "hallucination_loop_closures": True,
}


def test_profiles_lists_each_value_with_its_source():
    table = acslam_env.profiles()
    assert set(table) == {"default", "ahmed2024"}
    assert {name: value for name, (value, _) in table["ahmed2024"].items()} == AHMED2024
    for setting, (_, source) in table["ahmed2024"].items():
        assert source.startswith(REFERENCE), setting
    # 2.4 s per point: the fits' 2.41 (Willow) and 2.37 (hospital) both named in the source.
    assert "2.41" in table["ahmed2024"]["server_time_per_point_s"][1]
    assert "2.37" in table["ahmed2024"]["server_time_per_point_s"][1]
    text = str(table)
    assert "profile 'ahmed2024':" in text and "trajectory_planner.yaml" in text


def test_the_default_profile_is_the_envs_defaults():
    defaults = {f.name: f.default for f in fields(EnvConfig)}
    table = acslam_env.profiles()
    for setting, (value, _) in table["default"].items():
        assert defaults[setting] == value, setting
    # Every profile sets the same settings, each an EnvConfig field.
    assert set(table["default"]) == set(table["ahmed2024"]) <= set(defaults)
    assert EnvConfig.from_kwargs() == EnvConfig.from_kwargs(profile="default")


def test_a_profile_gives_defaults_and_explicit_settings_override_them():
    config = EnvConfig.from_kwargs(profile="ahmed2024", max_speed_mps=0.5, lidar_beams=360)
    assert config.profile == "ahmed2024"
    assert config.max_speed_mps == 0.5 and config.lidar_beams == 360  # explicit
    assert config.server_time_per_request_s == 6.7 and config.goal_timeout_s == 90.0  # profile
    assert config.num_robots == 3  # not in the profile: the env's default
    assert EnvConfig.from_kwargs().profile == "default"


def test_an_explicit_setting_out_of_range_is_still_an_error_under_a_profile():
    with pytest.raises(ConfigError, match="max_speed_mps"):
        EnvConfig.from_kwargs(profile="ahmed2024", max_speed_mps=-1.0)


@pytest.mark.parametrize("bad", ["paper", "", None, 3])
def test_an_unknown_profile_lists_the_valid_ones(bad):
    with pytest.raises(ConfigError, match="default, ahmed2024") as info:
        acslam_env.parallel_env(profile=bad)
    assert isinstance(info.value, ValueError)


def test_the_env_runs_under_the_ahmed2024_profile():
    env = acslam_env.parallel_env(map="small", num_robots=2, profile="ahmed2024", max_time_s=30.0)
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.config.lidar_beams == 720
    assert obs["robot_0"]["action_mask"].shape == (129,)


def _true_starts(**settings) -> np.ndarray:
    env = acslam_env.parallel_env(max_time_s=30.0, **settings)
    env.reset(seed=0)
    return np.array([robot.true_pose for robot in env.unwrapped.sim.robots])


@pytest.mark.parametrize(
    ("map_name", "robots", "expected"),
    [
        # The launch files' poses in the Gazebo world frame, yaw 0
        # (reference, Robots and navigation).
        ("willow_garage", 3, [(-6.0, 0.0, 0.0), (-6.0, 6.0, 0.0), (7.0, -7.0, 0.0)]),
        ("willow_garage", 2, [(-6.0, 0.0, 0.0), (-6.0, 6.0, 0.0)]),
        # The hospital's second: (-10, 2), the async launch file's; its third (10, 0) is inside
        # furniture on this map, so 2 m up (acslam_env.world.PAPER_START_POSES).
        ("aws_hospital", 3, [(1.0, 8.0, 0.0), (-10.0, 2.0, 0.0), (10.0, 2.0, 0.0)]),
        ("aws_hospital", 2, [(1.0, 8.0, 0.0), (-10.0, 2.0, 0.0)]),
    ],
)
def test_ahmed2024_starts_the_robots_where_the_papers_launch_files_do(map_name, robots, expected):
    starts = _true_starts(
        map=map_name, num_robots=robots, profile="ahmed2024", frontier_detectors=("opencv",)
    )
    np.testing.assert_array_equal(starts, np.array(expected))
    # The same for every seed: only the noise differs between the paper's runs.
    env = acslam_env.parallel_env(
        map=map_name, num_robots=robots, profile="ahmed2024", frontier_detectors=("opencv",)
    )
    env.reset(seed=7)
    np.testing.assert_array_equal([r.true_pose for r in env.unwrapped.sim.robots], expected)


def test_explicit_start_poses_and_layout_override_the_profiles_paper_poses():
    given = ((-6.0, 1.0, 0.5), (-5.0, 0.0, 0.0))
    starts = _true_starts(
        map="willow_garage",
        num_robots=2,
        profile="ahmed2024",
        start_poses=given,
        frontier_detectors=("opencv",),
    )
    np.testing.assert_array_equal(starts, np.array(given))
    seeded = _true_starts(
        map="willow_garage",
        num_robots=2,
        profile="ahmed2024",
        start_layout="seeded",
        frontier_detectors=("opencv",),
    )
    default = _true_starts(map="willow_garage", num_robots=2)
    np.testing.assert_array_equal(seeded, default)  # drawn from the seed, as by default


def test_the_paper_layout_falls_back_to_seeded_starts_elsewhere():
    # A map the paper did not run on, and more robots than its launch files start.
    for settings in ({"map": "small", "num_robots": 2}, {"map": "willow_garage", "num_robots": 4}):
        paper = _true_starts(start_layout="paper", **settings)
        seeded = _true_starts(start_layout="seeded", **settings)
        np.testing.assert_array_equal(paper, seeded)
