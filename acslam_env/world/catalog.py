"""The worlds by name: procedural presets, the shipped real floor plans, and map_server files.

    from acslam_env.world import load_world, presets
    presets()                       # ('office', 'hospital', 'small', 'willow_garage', ...)
    grid = load_world("willow_garage")
    grid = load_world("hospital", map_seed=7)          # a fresh procedural hospital layout
    grid = load_world(pathlib.Path("maps/lab.yaml"))   # any map_server yaml

=====================  =========================================================================
``map``                world
=====================  =========================================================================
``office``             procedural office, about 2000 m² (``map_seed``: a fresh layout)
``hospital``           procedural hospital, about 1200 m²
``small``              procedural offices, about 150 m²
``willow_garage``      the Willow Garage office, 2002 m² free (CC-BY-3.0)
``aws_hospital``       the AWS RoboMaker hospital, 1180 m² (MIT-0)
``aws_small_house``    the AWS RoboMaker small house, 158 m² (MIT-0)
``aws_bookstore``      the AWS RoboMaker bookstore, 155 m² (MIT-0)
a path                 a ROS map_server yaml (``str`` or any ``os.PathLike``)
=====================  =========================================================================

The shipped maps are package data in ``acslam_env/maps/`` (a yaml and a lossless PNG each);
``acslam_env/maps/SOURCES.md`` holds their sources, licences and attribution. Loading one reads
its PNG (Willow Garage, 1123 x 911 px: about 25 ms), so nothing is cached.
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

from acslam_env.errors import ConfigError, MapFileError
from acslam_env.world.floorplan import make_preset, procedural_presets
from acslam_env.world.grid import OccupancyGrid
from acslam_env.world.map_loader import load_map

__all__ = ["MAPS_DIR", "load_world", "presets", "shipped_map_path", "shipped_maps"]

MAPS_DIR = Path(__file__).resolve().parent.parent / "maps"
"""The folder of the shipped maps (package data)."""

_SHIPPED = ("willow_garage", "aws_hospital", "aws_small_house", "aws_bookstore")
_YAML_SUFFIXES = (".yaml", ".yml")
# Images map_server (and OpenCV) read: what a user may pass by mistake instead of the yaml.
_IMAGE_SUFFIXES = (".pgm", ".png", ".ppm", ".pbm", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff",
                   ".webp")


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


def load_world(map: str | os.PathLike, map_seed: int | None = None) -> OccupancyGrid:
    """The ground truth named by the ``map`` setting.

    Args:
        map: a name of ``presets()`` or the path of a map_server yaml (``str`` or
            ``os.PathLike``).
        map_seed: for a procedural preset, the seed of a fresh layout (None: the preset's own
            layout). The shipped maps and yaml files are fixed floor plans: it must be None.

    Raises:
        ConfigError: ``map`` is neither a name nor a yaml path (the message lists the names),
            or ``map_seed`` is given for a fixed floor plan.
        MapFileError: ``map`` is a map image: the yaml beside it is what to pass.
        MapFileNotFoundError: the yaml, or the image it names, does not exist.
    """
    name = os.fspath(map) if isinstance(map, os.PathLike) else map
    if not isinstance(name, str) or not name:
        raise ConfigError(f"setting 'map' must be a map name ({', '.join(presets())}) or the "
                          f"path of a map_server yaml, got {map!r}")
    if name in procedural_presets():
        return make_preset(name, seed=map_seed)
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
    return load_map(path)


def _image_given(path: Path) -> str:
    """The message for a map image passed where its map_server yaml is expected."""
    beside = [p for p in (path.with_suffix(s) for s in _YAML_SUFFIXES) if p.is_file()]
    if beside:
        return (f"map {str(path)!r} is an image; pass the map_server yaml that names it "
                f"instead: {str(beside[0])!r}")
    return (f"map {str(path)!r} is an image; pass the map_server yaml that names it "
            f"(image, resolution, origin, negate, occupied_thresh, free_thresh) instead")
