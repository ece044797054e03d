"""Ground truth: the occupancy grid type, the ROS map_server loader, procedural floor plans, the
shipped real floor plans and the worlds by name (``load_world``), where disc-shaped robots fit
and can start, and the cell walk every ray on a grid takes."""

from acslam_env.world.catalog import (
    MAPS_DIR,
    PAPER_AREAS_M2,
    PAPER_START_POSES,
    load_world,
    paper_area_m2,
    paper_start_poses,
    presets,
    shipped_map_path,
    shipped_maps,
)
from acslam_env.world.floorplan import generate_floorplan, make_preset, procedural_presets
from acslam_env.world.grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    cell_to_world,
    world_to_cell,
)
from acslam_env.world.map_loader import MapSanityWarning, load_map
from acslam_env.world.raycast import (
    CellWalk,
    next_cell,
    segment_cells,
    segment_walk,
    start_walk,
    t_exit,
)
from acslam_env.world.reachability import (
    center_free_mask,
    reachable_free_mask,
    sample_start_poses,
    validate_start_poses,
)

__all__ = [
    "FREE",
    "MAPS_DIR",
    "OCCUPIED",
    "PAPER_AREAS_M2",
    "PAPER_START_POSES",
    "UNKNOWN",
    "CellWalk",
    "MapSanityWarning",
    "OccupancyGrid",
    "cell_to_world",
    "center_free_mask",
    "generate_floorplan",
    "load_map",
    "load_world",
    "make_preset",
    "next_cell",
    "paper_area_m2",
    "paper_start_poses",
    "presets",
    "procedural_presets",
    "reachable_free_mask",
    "sample_start_poses",
    "segment_cells",
    "segment_walk",
    "shipped_map_path",
    "shipped_maps",
    "start_walk",
    "t_exit",
    "validate_start_poses",
    "world_to_cell",
]
