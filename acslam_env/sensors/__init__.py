"""Sensors attached to the robots."""

from acslam_env.sensors.lidar import Lidar, LidarSpec, cast_rays, reference_first_hit_cells

__all__ = ["Lidar", "LidarSpec", "cast_rays", "reference_first_hit_cells"]
