"""The worlds by name: procedural presets, the shipped real floor plans, and map_server files.

    from acslam_env.world import load_world, presets
    presets()                       # ('office', 'hospital', 'small', 'open_plan', ...)
    grid = load_world("willow_garage")
    grid = load_world("hospital", map_seed=7)          # a fresh procedural hospital layout
    grid = load_world("office", map_seed=7, map_area_m2=600.0, map_style="slam")
    grid = load_world(pathlib.Path("maps/lab.yaml"))   # any map_server yaml

=====================  =========================================================================
``map``                world
=====================  =========================================================================
``office``             procedural office, about 2000 m² (``map_seed``: a fresh layout)
``hospital``           procedural hospital, about 1200 m²
``small``              procedural offices, about 150 m²
``open_plan``          procedural open-plan floor, about 800 m²: halls of desk islands and
                       columns, a strip of meeting rooms and a core
``willow_garage``      the Willow Garage office, 2002 m² free (CC-BY-3.0)
``aws_hospital``       the AWS RoboMaker hospital, 1180 m² (MIT-0)
``aws_small_house``    the AWS RoboMaker small house, 158 m² (MIT-0)
``aws_bookstore``      the AWS RoboMaker bookstore, 155 m² (MIT-0)
a path                 a ROS map_server yaml (``str`` or any ``os.PathLike``)
=====================  =========================================================================

The shipped maps are package data in ``acslam_env/maps/`` (a yaml and a lossless PNG each);
``acslam_env/maps/SOURCES.md`` holds their sources, licences and attribution. Loading one reads
its PNG (Willow Garage, 1123 x 911 px: about 25 ms), so nothing is cached.

Facts of the paper's experiments (Ahmed et al., MFI 2024) on the two shipped maps it ran on,
keyed by their names (``willow_garage``, ``aws_hospital``); other maps have none:

- ``paper_area_m2(name)``: the fixed area [m²] the paper's plot script divides the merged map's
  known area by (``metrics.coverage_paper``); None for other maps.
- ``paper_start_poses(name, num_robots)``: the start poses of the paper's launch files, in the
  Gazebo world frame, which is the shipped maps' frame (tests/test_world.py checks it); None
  for other maps and for more robots than the launch files start.
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

import numpy as np

from acslam_env.errors import ConfigError, MapFileError
from acslam_env.world.floorplan import AREA_RANGE_M2, make_preset, procedural_presets
from acslam_env.world.grid import OCCUPIED, UNKNOWN, OccupancyGrid
from acslam_env.world.map_loader import load_map
from acslam_env.world.slam_style import slam_style

__all__ = [
    "MAPS_DIR",
    "MAP_STYLES",
    "PAPER_AREAS_M2",
    "PAPER_START_POSES",
    "load_world",
    "paper_area_m2",
    "paper_start_poses",
    "presets",
    "shipped_map_path",
    "shipped_maps",
    "slam_style_seed",
]

MAPS_DIR = Path(__file__).resolve().parent.parent / "maps"
"""The folder of the shipped maps (package data)."""

MAP_STYLES = ("plan", "slam")
"""Values of ``map_style``: the ground truth as drawn, or made ragged like a SLAM-made map."""
# The stream of SeedSequence((map_seed, _SLAM_STREAM)) that seeds slam_style: not the layout's
# own stream, so the raggedness does not repeat the layout's draws.
_SLAM_STREAM = 1

_SHIPPED = ("willow_garage", "aws_hospital", "aws_small_house", "aws_bookstore")
_YAML_SUFFIXES = (".yaml", ".yml")
# Images map_server (and OpenCV) read: what a user may pass by mistake instead of the yaml.
_IMAGE_SUFFIXES = (
    ".pgm",
    ".png",
    ".ppm",
    ".pbm",
    ".bmp",
    ".jpg",
    ".jpeg",
    ".tif",
    ".tiff",
    ".webp",
)


PAPER_AREAS_M2: dict[str, float] = {
    # reference/ahmed2024-real-system.md, "Metrics as the paper's scripts compute them": the
    # public plot script (MF-Ahmed/ACSLAM_Karto, src/plotting/scripts/plot.py, map_area) divides
    # the merged map's free + occupied area by a fixed area per world (config/filename_area.txt).
    # They include the walls' thickness; this package's own free areas are 2002 m² and 1180 m².
    "willow_garage": 2071.95,
    "aws_hospital": 1243.37,
}
"""Map name -> the paper's fixed area [m²] of that world (source in the comment above)."""

PAPER_START_POSES: dict[str, tuple[tuple[float, float, float], ...]] = {
    # reference/ahmed2024-real-system.md, "Robots and navigation": start poses in the Gazebo
    # world frame (the launch files' robotN_x / robotN_y; every robotN_Y, the yaw, is 0).
    "willow_garage": ((-6.0, 0.0, 0.0), (-6.0, 6.0, 0.0), (7.0, -7.0, 0.0)),
    # Robot 1: (-10, 2), as the async branch's launch file has it (no_coordination file.launch,
    # the paper's method, 2 robots). The sync and MAGS launch files have (-10, 0), which on this
    # map lies inside the furniture the map draws there: a 0.2 m disc does not fit (it does at
    # (-10, 2)). Robot 2: the launch files' (10, 0) (MAGS file_hos.launch, 3 robots) lies inside
    # the furniture drawn across the building (about the mirror image of the first): no 0.2 m
    # disc fits (validate_start_poses rejects it; the nearest place one fits is 0.8 m away), so
    # it is placed at (10, 2), the 2 m up that the authors' async launch file moved robot 1 by.
    # (10, 2) is this package's choice, not a launch-file pose.
    "aws_hospital": ((1.0, 8.0, 0.0), (-10.0, 2.0, 0.0), (10.0, 2.0, 0.0)),
}
"""Map name -> the paper's start poses (x [m], y [m], yaw [rad]) by robot index."""


def paper_area_m2(name: str | os.PathLike) -> float | None:
    """The paper's fixed area [m²] of map ``name`` (``PAPER_AREAS_M2``); None for any other map
    (a procedural preset, another shipped map, a yaml path)."""
    return PAPER_AREAS_M2.get(name) if isinstance(name, str) else None


def paper_start_poses(name: str | os.PathLike, num_robots: int) -> np.ndarray | None:
    """The paper's start poses of the first ``num_robots`` robots on map ``name``.

    Returns:
        float64 (num_robots, 3) of (x [m], y [m], yaw [rad]) in the map's frame, robot i at the
        i-th listed pose (``PAPER_START_POSES``); None for a map the paper did not run on, or
        for more robots than its launch files start (three).
    """
    poses = PAPER_START_POSES.get(name) if isinstance(name, str) else None
    if poses is None or not 1 <= num_robots <= len(poses):
        return None
    return np.array(poses[:num_robots], dtype=np.float64)


def shipped_maps() -> tuple[str, ...]:
    """The names of the real floor plans shipped with the package."""
    return _SHIPPED


def presets() -> tuple[str, ...]:
    """Every world known by name: the procedural presets, then the shipped floor plans."""
    return procedural_presets() + _SHIPPED


def shipped_map_path(name: str) -> Path:
    """The map_server yaml of the shipped map ``name``.

    Raises:
        ConfigError: ``name`` is not one of ``shipped_maps()``.
    """
    if name not in _SHIPPED:
        raise ConfigError(f"{name!r} is not a shipped map; shipped maps: {', '.join(_SHIPPED)}")
    return MAPS_DIR / f"{name}.yaml"


def load_world(
    map: str | os.PathLike,
    map_seed: int | None = None,
    map_area_m2: float | None = None,
    map_style: str = "plan",
) -> OccupancyGrid:
    """The ground truth named by the ``map`` setting.

    Args:
        map: a name of ``presets()`` or the path of a map_server yaml (``str`` or
            ``os.PathLike``).
        map_seed: for a procedural preset, the seed of a fresh layout (None: the preset's own
            layout). The shipped maps and yaml files are fixed floor plans: it must be None.
        map_area_m2: for a procedural preset, the free area [m²] of a building of its kind
            (``generate_floorplan``'s range); None: the preset's own size. It must be None for
            a fixed floor plan.
        map_style: ``"plan"``: the grid as drawn or read; ``"slam"``: passed through
            ``acslam_env.world.slam_style.slam_style`` with the seed
            ``slam_style_seed(map_seed)``, its unknown cells read as walls (as ``load_map``
            reads a saved SLAM map). Any map may take it.

    Raises:
        ConfigError: ``map`` is neither a name nor a yaml path (the message lists the names),
            ``map_seed`` or ``map_area_m2`` is given for a fixed floor plan, or a value is out
            of range.
        MapFileError: ``map`` is a map image: the yaml beside it is what to pass.
        MapFileNotFoundError: the yaml, or the image it names, does not exist.
    """
    if map_style not in MAP_STYLES:
        raise ConfigError(f"setting 'map_style' is {map_style!r}; allowed: {', '.join(MAP_STYLES)}")
    grid = _load_plan(map, map_seed, map_area_m2)
    if map_style == "slam":
        styled = slam_style(grid, slam_style_seed(map_seed))
        cells = np.where(styled.cells == UNKNOWN, OCCUPIED, styled.cells).astype(grid.cells.dtype)
        grid = OccupancyGrid(cells, grid.resolution_m, grid.origin_xy_m)
    return grid


def slam_style_seed(map_seed: int | None) -> int:
    """The seed of ``slam_style`` for ``map_style="slam"``: 0 for a fixed layout (``map_seed``
    None), else a 32-bit seed drawn from ``SeedSequence((map_seed, 1))``, a stream apart from
    the layout's own ``default_rng(map_seed)``."""
    if map_seed is None:
        return 0
    return int(np.random.SeedSequence((int(map_seed), _SLAM_STREAM)).generate_state(1)[0])


def _load_plan(
    map: str | os.PathLike, map_seed: int | None, map_area_m2: float | None
) -> OccupancyGrid:
    """The ground truth of ``map`` as drawn (``load_world`` without its style)."""
    name = os.fspath(map) if isinstance(map, os.PathLike) else map
    if not isinstance(name, str) or not name:
        raise ConfigError(
            f"setting 'map' must be a map name ({', '.join(presets())}) or the "
            f"path of a map_server yaml, got {map!r}"
        )
    if name in procedural_presets():
        if map_area_m2 is not None and not AREA_RANGE_M2[0] <= map_area_m2 <= AREA_RANGE_M2[1]:
            raise ConfigError(
                f"setting 'map_area_m2' is {map_area_m2!r}; allowed range: "
                f"[{AREA_RANGE_M2[0]}, {AREA_RANGE_M2[1]}] m²"
            )
        return make_preset(name, seed=map_seed, area_m2=map_area_m2)
    if name in _SHIPPED:
        path = shipped_map_path(name)
    else:
        path = Path(name)
        suffix = path.suffix.lower()
        if suffix in _IMAGE_SUFFIXES:
            raise MapFileError(_image_given(path))
        if suffix not in _YAML_SUFFIXES and not path.exists():
            close = difflib.get_close_matches(name, presets(), n=2)
            hint = f" (did you mean {' or '.join(close)}?)" if close else ""
            raise ConfigError(
                f"setting 'map' is {name!r}{hint}: neither a map name ({', '.join(presets())}) "
                "nor the path of a map_server .yaml file"
            )
    if map_seed is not None:
        raise ConfigError(
            f"setting 'map_seed' is {map_seed!r}, but map {name!r} is a fixed floor plan; "
            f"map_seed draws a fresh layout of a procedural preset "
            f"({', '.join(procedural_presets())}): leave it None"
        )
    if map_area_m2 is not None:
        raise ConfigError(
            f"setting 'map_area_m2' is {map_area_m2!r}, but map {name!r} is a fixed floor "
            f"plan; map_area_m2 sizes a procedural preset ({', '.join(procedural_presets())}): "
            "leave it None"
        )
    return load_map(path)


def _image_given(path: Path) -> str:
    """The message for a map image passed where its map_server yaml is expected."""
    beside = [p for p in (path.with_suffix(s) for s in _YAML_SUFFIXES) if p.is_file()]
    if beside:
        return (
            f"map {str(path)!r} is an image; pass the map_server yaml that names it "
            f"instead: {str(beside[0])!r}"
        )
    return (
        f"map {str(path)!r} is an image; pass the map_server yaml that names it "
        f"(image, resolution, origin, negate, occupied_thresh, free_thresh) instead"
    )
