"""Map sanity: a map whose outside reads as free space is flagged, not silently loaded."""

from __future__ import annotations

import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from acslam_env.errors import MapFileError
from acslam_env.world import shipped_map_path
from acslam_env.world.grid import FREE
from acslam_env.world.map_loader import MapSanityWarning, load_map

REAL_MAPS = ("aws_hospital", "willow_garage", "aws_bookstore", "aws_small_house")


def _building(outside: int, shape: tuple[int, int] = (60, 90)) -> np.ndarray:
    """A grey image: ``outside`` grey around a closed building of white rooms, black walls."""
    image = np.full(shape, outside, np.uint8)
    image[10:50, 15:75] = 0  # the outer wall, 2 px thick
    image[12:48, 17:73] = 254
    image[12:48, 44:46] = 0  # an inner wall with a door
    image[28:33, 44:46] = 254
    return image


def _write(folder: Path, image: np.ndarray, name: str = "map", **yaml_keys: float) -> Path:
    cv2.imwrite(str(folder / f"{name}.png"), image)
    keys = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, **yaml_keys}
    lines = [
        f"image: {name}.png",
        "resolution: 0.05",
        "origin: [0.0, 0.0, 0.0]",
        *(f"{k}: {v}" for k, v in keys.items()),
    ]
    path = folder / f"{name}.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _no_warning(path: Path) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("error", MapSanityWarning)
        return load_map(path, strict=True).cells


def test_an_rgba_image_with_a_grey_outside_warns_and_strict_refuses(tmp_path: Path) -> None:
    grey = _building(230)
    rgba = np.dstack([grey, grey, grey, np.full_like(grey, 255)])  # opaque; BGRA for OpenCV
    path = _write(tmp_path, rgba)
    with pytest.warns(MapSanityWarning, match="touches the image's border") as caught:
        cells = load_map(path).cells
    message = str(caught[0].message)
    # (230 * 3 + 255) // 4 = 236: p = 19 / 255 = 0.075; the message says so and what to change.
    for part in (
        "value 236",
        "p = 0.075",
        "free_thresh below 0.075",
        "negate",
        "occupied_thresh",
        str(path),
    ):
        assert part in message, part
    assert cells[0, 0] == FREE  # loaded as map_server would read it
    with pytest.raises(MapFileError, match="free_thresh"):
        load_map(path, strict=True)
    # The threshold the message suggests reads the outside as a wall, and the rooms stay free.
    fixed = _no_warning(_write(tmp_path, rgba, "fixed", free_thresh=0.05))
    assert fixed[0, 0] != FREE and fixed[30, 30] == FREE


def test_a_free_region_that_is_most_of_the_image_warns(tmp_path: Path) -> None:
    image = np.full((200, 200), 254, np.uint8)  # all free inside a closed one-pixel frame
    image[[0, -1], :] = 0
    image[:, [0, -1]] = 0
    image[100, 20:80] = 0
    with pytest.warns(MapSanityWarning, match=r"is more than 95% of the image \(98% of the image"):
        load_map(_write(tmp_path, image))


def test_a_building_with_an_unknown_outside_loads_quietly(tmp_path: Path) -> None:
    cells = _no_warning(_write(tmp_path, _building(205)))
    assert cells[30, 30] == FREE and cells[0, 0] != FREE


@pytest.mark.parametrize("name", REAL_MAPS)
def test_the_real_maps_load_quietly(name: str) -> None:
    _no_warning(shipped_map_path(name))
