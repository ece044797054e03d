"""What the evaluation reads and times of the simulator: the one place to update when the
simulator's internals move.

Two parts:

- ``STAGES``: stage name -> the callables it times, by dotted name (``module.function`` or
  ``module.Class.method``). The speed benchmark's time shares, its tick and decision timers, and
  the loop-closure frames hook these names, through ``wrapped``, and nothing else. Public
  module-level functions are preferred, then public methods; a private name is there only where
  the simulator has no public one yet, and is marked so.
- The read-only probes of the sweep's episodes (``merged_cells``, ``coverage_sample``,
  ``known_in_world``): the simulation's public state they read is listed in each docstring.
"""

from __future__ import annotations

import contextlib
import importlib
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from acslam_env import metrics
from acslam_env.slam.merge import warp_to_world
from acslam_env.slam.occupancy import classify
from acslam_env.world import UNKNOWN

STAGES: dict[str, tuple[str, ...]] = {
    # The two halves of an env step: the ticks between decision points, and the decision.
    "ticks": ("acslam_env.simulation.Simulation.tick",),
    "decide": ("acslam_env.simulation.Simulation.decide",),
    # The time shares of a whole episode (exclusive times), in the benchmark's order.
    "lidar": ("acslam_env.sensors.lidar.Lidar.scan",),
    "mapping": ("acslam_env.slam.occupancy.LogOddsMap.integrate",),
    "slam_optimisation": ("acslam_env.slam.pose_graph.PoseGraph.optimize",),
    # Called with the robot's map first: evaluate.loop_closure_frames draws that map around it.
    "map_rebuild": ("acslam_env.slam.occupancy.LogOddsMap.move_scans",),
    "merge": ("acslam_env.slam.merge.MapMerger.merged_logodds",),
    "frontiers": ("acslam_env.simulation.Simulation.candidates",),
    "planning": (
        "acslam_env.navigation.Navigator.plan",
        "acslam_env.navigation.Navigator.assign",
        "acslam_env.navigation.Navigator.blocked",
        "acslam_env.navigation.Navigator.replan",
        "acslam_env.planning.costmap.traversal_cost",
        "acslam_env.planning.paths.path_is_blocked",
    ),
    "server": tuple(
        f"acslam_env.server.Server.{name}"
        for name in (
            "reward_matrix",
            "path_lengths_m",
            "merged_map",
            "merged_points",
            "own_candidates",
            "estimated_pose",
        )
    ),
    "slam_front_end": (
        "acslam_env.slam.graph_slam.GraphSLAM.update",
        "acslam_env.slam.graph_slam.GraphSLAM.add_scan",
    ),
    "tick_other": ("acslam_env.simulation.Simulation.tick",),
    "decision_other": (
        "acslam_env.frontiers.unknown_fraction",
        "acslam_env.metrics.explored_area_m2",
        "acslam_env.metrics.coverage",
    ),
    # private: the env has no public observation / info builders
    "env_other": ("acslam_env.env.ACSlamEnv._observations", "acslam_env.env.ACSlamEnv._infos"),
}

# Packages whose modules may hold a module-level function of a stage under its own name
# (``from acslam_env.frontiers import unknown_fraction``): each such binding is wrapped too.
_BOUND_IN = ("acslam_env", "policies")


def resolve(path: str) -> tuple[Any, str, Callable] | None:
    """(owner, attribute, callable) of a dotted name: a class and its method, or a module and
    its function; None when the name is not found."""
    module_name, _, attribute = path.rpartition(".")
    owner_name = ""
    while module_name:
        try:
            owner: Any = importlib.import_module(module_name)
            break
        except ImportError:
            module_name, _, cls = module_name.rpartition(".")
            owner_name = f"{cls}.{owner_name}" if owner_name else cls
    else:
        return None
    for part in filter(None, owner_name.split(".")):
        owner = getattr(owner, part, None)
        if owner is None:
            return None
    found = (
        owner.__dict__.get(attribute)
        if isinstance(owner, type)
        else getattr(owner, attribute, None)
    )
    if not callable(found):
        return None
    return owner, attribute, found


@contextlib.contextmanager
def wrapped(
    stages: Iterable[str],
    wrap: Callable[[str, Callable], Callable],
    missing: list[str] | None = None,
) -> Iterator[set[str]]:
    """Replace every callable of ``stages`` by ``wrap(stage, original)`` until exit.

    A method is replaced on its class (every instance sees it); a module-level function in its
    module and wherever a module of ``acslam_env`` / ``policies`` bound it by name. Yields the
    stages with at least one callable found; the dotted names not found are appended to
    ``missing`` as ``"name (stage)"``.
    """
    undo: list[tuple[Any, str, Any]] = []
    found: set[str] = set()
    try:
        for stage in stages:
            for path in STAGES[stage]:
                target = resolve(path)
                if target is None:
                    if missing is not None:
                        missing.append(f"{path} ({stage})")
                    continue
                owner, attribute, original = target
                replacement = wrap(stage, original)
                owners = [owner]
                if not isinstance(owner, type):
                    owners += [
                        m
                        for name, m in list(sys.modules.items())
                        if name.split(".")[0] in _BOUND_IN
                        and m is not owner
                        and getattr(m, attribute, None) is original
                    ]
                for holder in owners:
                    undo.append((holder, attribute, original))
                    setattr(holder, attribute, replacement)
                found.add(stage)
        yield found
    finally:
        for holder, attribute, original in reversed(undo):
            setattr(holder, attribute, original)


# --------------------------------------------------------------------- read-only probes
def merged_cells(sim: Any) -> np.ndarray:
    """int8 (H, W): the merged map's cells with the frames as they stand (no feature-matching
    update: the episode is not changed). Reads ``sim.merged_logodds_in_current_frames()``."""
    return classify(sim.merged_logodds_in_current_frames())


def coverage_sample(sim: Any, cells: np.ndarray | None = None) -> tuple[float, float, float]:
    """(simulated time [s], coverage in [0, 1], explored area [m²]) of the merged map with the
    frames as they stand (``merged_cells``; pass ``cells`` when it is already taken).

    Reads ``sim.time_s``, ``sim.merged_logodds_in_current_frames()``, ``sim.reachable`` and
    ``sim.world.resolution_m``.
    """
    if cells is None:
        cells = merged_cells(sim)
    return (
        float(sim.time_s),
        metrics.coverage(cells, sim.reachable),
        metrics.explored_area_m2(cells, sim.world.resolution_m),
    )


def known_in_world(sim: Any) -> np.ndarray:
    """bool (R, H, W): the cells each robot's map knows, placed in the world by its start pose.

    Reads ``sim.world`` (``shape``, ``resolution_m``, ``origin_xy_m``) and each of
    ``sim.robots``' ``map`` and ``world_from_local``.
    """
    world = sim.world
    return np.stack(
        [
            classify(
                warp_to_world(
                    robot.map,
                    robot.world_from_local,
                    world.shape,
                    world.resolution_m,
                    world.origin_xy_m,
                )
            )
            != UNKNOWN
            for robot in sim.robots
        ]
    )
