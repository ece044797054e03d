"""Load a ROS ``map_server`` map (a yaml file and a PGM/PNG image) as a ground-truth grid.

The yaml keys are those of ROS ``map_server`` (``nav_msgs/OccupancyGrid`` maps)::

    image: map.pgm            # relative to the yaml's folder, or absolute
    resolution: 0.05          # side of one pixel [m]
    origin: [x, y, yaw]       # world pose of the lower-left pixel [m, m, rad]; yaw must be 0
    negate: 0                 # 0 or 1: whether white means occupied
    occupied_thresh: 0.65     # p > occupied_thresh -> occupied
    free_thresh: 0.196        # p < free_thresh -> free
    mode: trinary             # optional: trinary (default), scale or raw

Each pixel is read as map_server reads it: the integer mean of its channels (colour channels and,
in trinary mode, the alpha channel too, as map_server does), then ``p = (255 - value) / 255``
(``value / 255`` when ``negate``); free when ``p < free_thresh``, occupied when
``p > occupied_thresh``, unknown otherwise. In ``raw`` mode the pixel value is the occupancy in
percent (0..100, anything else unknown) and the same thresholds apply to ``value / 100``.

A ground truth has no unknown cells: every cell that is not free becomes ``OCCUPIED`` (several
public maps were made by SLAM, so their walls are partly the edge between free and unknown).

Sanity check: robots start in the largest free region (8-connected free cells). When that region
touches the image's border, or covers more than ``MOST_OF_IMAGE`` of it, the map was almost
certainly read wrongly: the outside of the building reads as free (an RGBA image whose outside is
grey 230 does, as map_server would read it), and the robots would start outside the building or
drive off the map. ``load_map`` then warns (:class:`MapSanityWarning`), with the grey level of
the free border pixels and the thresholds that would read them otherwise; ``strict=True``
refuses the map (:class:`~acslam_env.errors.MapFileError`).
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from acslam_env.errors import MapFileError, MapFileNotFoundError
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

MODES = ("trinary", "scale", "raw")
_REQUIRED_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
# Share [-] of the image above which the largest free region is "most of the image": a building
# drawn tightly to its outer walls still has more than 5 % of walls (the shipped real maps' largest
# free regions cover 25-78 %, the procedural presets' about 85 %).
MOST_OF_IMAGE = 0.95


class MapSanityWarning(UserWarning):
    """A map loads, but its free space is probably read wrongly (see :func:`load_map`)."""


def load_map(path: str | os.PathLike, *, strict: bool = False) -> OccupancyGrid:
    """Load a map_server yaml (and the image it names) as a FREE / OCCUPIED grid.

    Args:
        path: the map's yaml file.
        strict: refuse a map whose largest free region (where the robots start) touches the
            image's border or covers more than ``MOST_OF_IMAGE`` of it, instead of warning.

    Returns:
        The grid, row 0 at the lowest y (the image is flipped: an image has row 0 at the top),
        with ``resolution_m`` and ``origin_xy_m`` [m] from the yaml.

    Raises:
        MapFileNotFoundError: the yaml or its image does not exist.
        MapFileError: the yaml is malformed, a key is missing or has a wrong value, the origin
            is rotated, or the image cannot be decoded; with ``strict``, also a free space that
            fails the sanity check.

    Warns:
        MapSanityWarning: the largest free region touches the image's border or covers more
            than ``MOST_OF_IMAGE`` of it (without ``strict``).
    """
    yaml_path = Path(path)
    meta = _read_yaml(yaml_path)
    image_path = _image_path(yaml_path, meta)
    image = _read_image(image_path, yaml_path)
    value = _pixel_value(image, meta["mode"])
    free = _free_pixels(value, image.dtype, meta)
    problem = _free_space_problem(free, value, image.dtype, meta)
    if problem is not None:
        message = f"map {yaml_path}: {problem}"
        if strict:
            raise MapFileError(message)
        warnings.warn(
            message + " (load_map(..., strict=True) refuses such a map)",
            MapSanityWarning,
            stacklevel=2,
        )
    cells = np.where(np.flipud(free), FREE, OCCUPIED).astype(np.int8)
    return OccupancyGrid(
        cells=np.ascontiguousarray(cells),
        resolution_m=meta["resolution"],
        origin_xy_m=(meta["origin"][0], meta["origin"][1]),
    )


def save_map(grid: OccupancyGrid, path: str | os.PathLike) -> Path:
    """Write a grid as a map_server yaml and a PGM beside it (``<stem>.pgm``).

    FREE is written as 254, OCCUPIED as 0 and UNKNOWN as 205 (the values map_saver writes),
    with ``negate: 0``, ``occupied_thresh: 0.65`` and ``free_thresh: 0.196``, so ``load_map``
    gives back the same cells (UNKNOWN read as OCCUPIED, as in every ground truth), the same
    resolution and the same origin.

    Args:
        grid: the map.
        path: the yaml file to write; its folder must exist.

    Returns:
        The yaml's path.

    Raises:
        MapFileError: a file cannot be written (the message names it).
    """
    yaml_path = Path(path)
    image_path = yaml_path.with_suffix(".pgm")
    # Any value other than FREE and UNKNOWN is a wall.
    pixels = np.zeros(grid.shape, dtype=np.uint8)
    pixels[grid.cells == FREE] = 254
    pixels[grid.cells == UNKNOWN] = 205
    meta = {
        "image": image_path.name,
        "resolution": float(grid.resolution_m),
        "origin": [float(grid.origin_xy_m[0]), float(grid.origin_xy_m[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    # An image has row 0 at the top; the grid has row 0 at the lowest y.
    header = f"P5\n{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode()
    try:
        image_path.write_bytes(header + np.flipud(pixels).tobytes())
        yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    except OSError as exc:
        raise MapFileError(f"cannot write the map {yaml_path}: {exc}") from exc
    return yaml_path


def _free_space_problem(
    free: np.ndarray, value: np.ndarray, dtype: np.dtype, meta: dict[str, Any]
) -> str | None:
    """What is wrong with the largest free region of the image, or None when nothing is.

    Args:
        free: bool (H, W) free pixels, image orientation.
        value: int64 (H, W) pixel values map_server reads (:func:`_pixel_value`).
        dtype: the image's pixel type.
        meta: the validated yaml.
    """
    if not free.any():
        return None
    count, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=8)
    sizes = np.bincount(labels.ravel(), minlength=count)
    sizes[0] = 0
    region = labels == int(np.argmax(sizes))
    share = float(sizes.max()) / free.size
    edge = np.zeros_like(region)
    edge[[0, -1], :] = True
    edge[:, [0, -1]] = True
    on_edge = region & edge
    if not on_edge.any() and share <= MOST_OF_IMAGE:
        return None
    where = (
        "touches the image's border"
        if on_edge.any()
        else f"is more than {MOST_OF_IMAGE:.0%} of the image"
    )
    # The grey level the wrongly free pixels most often have: the outside's, usually.
    probe = on_edge if on_edge.any() else region
    levels, counts = np.unique(value[probe], return_counts=True)
    level = int(levels[np.argmax(counts)])
    p = _occupancy(np.array([level]), dtype, meta)[0]
    problem = (
        f"the largest free region, where the robots would start, {where} ({share:.0%} of the "
        f"image is in it): the outside of the building probably reads as free space, and the "
        f"robots would start outside it or drive off the map. Most of those pixels have the "
        f"value {level}, occupancy p = {p:.3f}, below free_thresh ({meta['free_thresh']}). "
    )
    if p > 0:
        problem += (
            f"Check the yaml: a free_thresh below {p:.3f} reads them as unknown (a wall "
            f"in a ground truth); "
        )
    return problem + (
        f"negate (now {int(meta['negate'])}) if white means occupied in this image; "
        f"occupied_thresh ({meta['occupied_thresh']}) for the walls. Or paint the outside of "
        f"the building unknown (205) or occupied (0) and close its outer walls"
    )


def _read_yaml(yaml_path: Path) -> dict[str, Any]:
    if not yaml_path.exists():
        raise MapFileNotFoundError(f"map yaml file not found: {yaml_path}")
    if not yaml_path.is_file():
        raise MapFileError(f"map yaml path {yaml_path} is not a file")
    try:
        with open(yaml_path, encoding="utf-8") as f:
            raw = yaml.safe_load(f)
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise MapFileError(f"map yaml file {yaml_path} is not valid YAML: {exc}") from exc
    except RecursionError as exc:
        # PyYAML composes nested collections recursively: "[[[[..." thousands deep.
        raise MapFileError(
            f"map yaml file {yaml_path} is not a map_server yaml: its values are nested too "
            f"deeply to parse; a map_server yaml is a flat mapping of {', '.join(_REQUIRED_KEYS)}"
        ) from exc
    except OSError as exc:
        raise MapFileError(f"map yaml file {yaml_path} cannot be read: {exc}") from exc
    if not isinstance(raw, dict):
        raise MapFileError(
            f"map yaml file {yaml_path} must hold a mapping with the keys "
            f"{', '.join(_REQUIRED_KEYS)} (and optionally mode), got {type(raw).__name__}"
        )
    missing = [k for k in _REQUIRED_KEYS if k not in raw]
    if missing:
        raise MapFileError(
            f"map yaml file {yaml_path} lacks the key(s) {', '.join(missing)}; a map_server "
            f"yaml needs {', '.join(_REQUIRED_KEYS)} (mode is optional)"
        )
    return _validated(raw, yaml_path)


def _validated(raw: dict[str, Any], yaml_path: Path) -> dict[str, Any]:
    """The yaml's values, type- and range-checked, as plain Python values."""
    image = raw["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapFileError(
            f"map yaml file {yaml_path}: 'image' must be a non-empty file name (a string), "
            f"got {image!r}"
        )
    resolution = _number(raw["resolution"], "resolution", yaml_path)
    if not resolution > 0:
        raise MapFileError(
            f"map yaml file {yaml_path}: 'resolution' must be > 0 [m per pixel], got {resolution}"
        )
    origin = raw["origin"]
    if not isinstance(origin, list | tuple) or len(origin) != 3:
        raise MapFileError(
            f"map yaml file {yaml_path}: 'origin' must be a list [x, y, yaw] of 3 numbers "
            f"[m, m, rad], got {origin!r}"
        )
    origin = [_number(v, f"origin[{i}]", yaml_path) for i, v in enumerate(origin)]
    if origin[2] != 0.0:
        raise MapFileError(
            f"map yaml file {yaml_path}: rotated origins are not supported (origin yaw = "
            f"{origin[2]} rad); only yaw 0 is allowed: rotate the image instead"
        )
    negate = raw["negate"]
    # bool is an int in Python, so True/False and 0/1 are all accepted here.
    if not isinstance(negate, int) or negate not in (0, 1):
        raise MapFileError(
            f"map yaml file {yaml_path}: 'negate' must be 0 or 1 (or false/true), got {negate!r}"
        )
    occupied = _number(raw["occupied_thresh"], "occupied_thresh", yaml_path)
    free = _number(raw["free_thresh"], "free_thresh", yaml_path)
    for name, v in (("occupied_thresh", occupied), ("free_thresh", free)):
        if not 0.0 <= v <= 1.0:
            raise MapFileError(f"map yaml file {yaml_path}: '{name}' must lie in [0, 1], got {v}")
    if not free < occupied:
        raise MapFileError(
            f"map yaml file {yaml_path}: 'free_thresh' ({free}) must be smaller than "
            f"'occupied_thresh' ({occupied})"
        )
    mode = raw.get("mode", "trinary")
    if mode not in MODES:
        raise MapFileError(
            f"map yaml file {yaml_path}: unknown 'mode' {mode!r}; allowed: {', '.join(MODES)}"
        )
    return {
        "image": image,
        "resolution": resolution,
        "origin": origin,
        "negate": bool(negate),
        "occupied_thresh": occupied,
        "free_thresh": free,
        "mode": mode,
    }


def _number(value: Any, key: str, yaml_path: Path) -> float:
    # bool is an int in Python; `resolution: true` is a typo, not a number.
    if isinstance(value, bool) or not isinstance(value, int | float) or not _finite(value):
        raise MapFileError(
            f"map yaml file {yaml_path}: '{key}' must be a finite number, got {value!r}"
        )
    return float(value)


def _finite(value: int | float) -> bool:
    """Whether a number is finite as a float (an int beyond the float range is not)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _image_path(yaml_path: Path, meta: dict[str, Any]) -> Path:
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    if image_path.exists() and not image_path.is_file():
        raise MapFileError(
            f"map image path {image_path} (named by 'image' in {yaml_path}) is not a file"
        )
    if not image_path.is_file():
        raise MapFileNotFoundError(
            f"map image file not found: {image_path} (named by 'image' in {yaml_path})"
        )
    return image_path


def _read_image(image_path: Path, yaml_path: Path) -> np.ndarray:
    try:
        image = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        # OpenCV raises (rather than returning None) for a header beyond its size limit.
        raise MapFileError(
            f"map image file {image_path} (named by {yaml_path}) cannot be decoded: "
            f"{str(exc).strip().splitlines()[-1]}; allowed: a PGM or PNG image of at most "
            f"2^30 pixels, 8- or 16-bit, grey or colour"
        ) from exc
    if image is None or image.size == 0:
        raise MapFileError(
            f"map image file {image_path} (named by {yaml_path}) cannot be decoded: it is "
            f"unreadable or corrupt; allowed: a PGM or PNG image, 8- or 16-bit, grey or colour"
        )
    if image.dtype not in (np.uint8, np.uint16):
        raise MapFileError(
            f"map image file {image_path} (named by {yaml_path}) has {image.dtype} pixels; "
            f"allowed: 8- or 16-bit unsigned integers"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (2, 3, 4)):
        raise MapFileError(
            f"map image file {image_path} (named by {yaml_path}) has shape {image.shape}; "
            f"allowed: grey, grey+alpha, colour or colour+alpha"
        )
    return image


def _pixel_value(image: np.ndarray, mode: str) -> np.ndarray:
    """The per-pixel channel mean map_server uses, as int64 (integer division, as there)."""
    if image.ndim == 2:
        return image.astype(np.int64)
    channels = image.shape[2]
    has_alpha = channels in (2, 4)
    # map_server keeps alpha in the mean in trinary mode (its legacy behaviour) and leaves it
    # out in scale and raw modes.
    used = channels - 1 if has_alpha and mode != "trinary" else channels
    return image[:, :, :used].astype(np.int64).sum(axis=2) // used


def _occupancy(value: np.ndarray, dtype: np.dtype, meta: dict[str, Any]) -> np.ndarray:
    """float64 occupancy p map_server reads from pixel values (raw: > 1 for unknown ones)."""
    full = 65535 if dtype == np.uint16 else 255
    if meta["negate"]:
        value = full - value
    if meta["mode"] == "raw":
        # The pixel is the occupancy in percent; map_server reads other values as unknown.
        return np.where(value <= 100, value.astype(np.float64) / 100.0, np.inf)
    return (full - value).astype(np.float64) / full


def _free_pixels(value: np.ndarray, dtype: np.dtype, meta: dict[str, Any]) -> np.ndarray:
    """Bool (H, W) image of the pixels map_server reads as free; all others are walls."""
    return _occupancy(value, dtype, meta) < meta["free_thresh"]
