"""Ground truth: the occupancy grid type, the ROS map_server loader, procedural floor plans, and
where disc-shaped robots fit and can start."""

from acslam_env.world.floorplan import generate_floorplan, make_preset, presets
from acslam_env.world.grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    cell_to_world,
    world_to_cell,
)
from acslam_env.world.map_loader import MapSanityWarning, load_map
from acslam_env.world.reachability import (
    center_free_mask,
    reachable_free_mask,
    sample_start_poses,
    validate_start_poses,
)

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "MapSanityWarning",
    "OccupancyGrid",
    "cell_to_world",
    "center_free_mask",
    "generate_floorplan",
    "load_map",
    "make_preset",
    "presets",
    "reachable_free_mask",
    "sample_start_poses",
    "validate_start_poses",
    "world_to_cell",
]
