"""Grid path planning on a robot's own occupancy map: inflated costs, 8-connected Dijkstra.

The planner of the frontier-based exploration literature (Yamauchi, "A frontier-based approach for
autonomous exploration", CIRA 1997), as the Placed & Castellanos (IROS 2021) pipeline uses it to
reach and to rank frontier goals: obstacles are inflated by the robot's radius, unknown space is
passable at a cost, and one Dijkstra search (Dijkstra, "A note on two problems in connexion with
graphs", Numerische Mathematik 1959) from the robot's cell gives the path length to every goal.

- :mod:`~acslam_env.planning.costmap`: the per-cell costs (inflation, clearance band) and their
  tile-wise update after a map change.
- :mod:`~acslam_env.planning.dijkstra`: the search (numba kernel, indexed heap, A* to one goal).
- :mod:`~acslam_env.planning.paths`: path queries on a search (lengths to goals, the cell path,
  waypoints, blocked paths).
- :mod:`~acslam_env.planning.coarse`: the cost map pooled onto a coarser grid (to rank many goals
  with one cheap search) and a coarse path drawn back on the fine grid.
"""

from acslam_env.planning.coarse import coarse_cells, pool_cost, refine_path
from acslam_env.planning.costmap import (
    escape_start,
    inflation_offsets,
    traversal_cost,
    traversal_influence_cells,
    updated_traversal_cost,
)
from acslam_env.planning.dijkstra import SearchTree, dijkstra, search_tree
from acslam_env.planning.paths import (
    PathLengths,
    extract_path,
    path_is_blocked,
    path_lengths_from_tree,
    path_lengths_m,
    path_meets_inflation,
    path_to_waypoints_m,
)

__all__ = [
    "PathLengths",
    "SearchTree",
    "coarse_cells",
    "dijkstra",
    "escape_start",
    "extract_path",
    "inflation_offsets",
    "path_is_blocked",
    "path_lengths_from_tree",
    "path_lengths_m",
    "path_meets_inflation",
    "path_to_waypoints_m",
    "pool_cost",
    "refine_path",
    "search_tree",
    "traversal_cost",
    "traversal_influence_cells",
    "updated_traversal_cost",
]
