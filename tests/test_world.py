"""Tests of acslam_env.world: map loading, floor plans, reachability, start poses.

Expected values are worked out by hand in the comments, not taken from the code under test.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy import ndimage

import acslam_env
from acslam_env.errors import ACSlamError, ConfigError, MapFileError, MapFileNotFoundError
from acslam_env.world import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    center_free_mask,
    generate_floorplan,
    load_map,
    load_world,
    make_preset,
    paper_start_poses,
    presets,
    procedural_presets,
    reachable_free_mask,
    sample_start_poses,
    shipped_map_path,
    shipped_maps,
    validate_start_poses,
)

# A 6 x 4 image, top row first as in the file. With occupied_thresh 0.65 and free_thresh 0.196
# and p = (255 - v) / 255: 254 -> 0.004 free, 255 -> 0 free, 230 -> 0.098 free,
# 205 -> 0.19608 (just above 0.196) unknown, 200 -> 0.216 unknown, 100 -> 0.61 unknown,
# 0 -> 1 occupied. Unknown and occupied both become OCCUPIED.
TINY = np.array(
    [
        [0, 0, 0, 0, 0, 0],
        [254, 254, 205, 254, 100, 254],
        [254, 255, 230, 200, 254, 254],
        [254, 254, 254, 254, 254, 0],
    ],
    dtype=np.uint8,
)
F, W = FREE, OCCUPIED
# Grid rows bottom (lowest y) first: the image flipped upside down.
TINY_EXPECTED = np.array(
    [
        [F, F, F, F, F, W],  # image row 3
        [F, F, F, W, F, F],  # image row 2
        [F, F, W, F, W, F],  # image row 1
        [W, W, W, W, W, W],  # image row 0 (top)
    ],
    dtype=np.int8,
)
# TINY inside a border of unknown (205, a wall): a sane map, for tests about anything but pixels.
TINY_WALLED = np.pad(TINY, 1, constant_values=205)
# The loader's pixel tests read images a few pixels wide, free to their border: the sanity
# check warns on such a map by design (its own tests are in tests/test_map_sanity.py).
READS_A_TINY_IMAGE = pytest.mark.filterwarnings(
    "ignore:map .*touches the image's border:acslam_env.world.MapSanityWarning"
)


def write_pgm(path: Path, image: np.ndarray) -> None:
    """Binary PGM (P5) written by hand, so the test does not depend on an image library."""
    h, w = image.shape
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + image.astype(np.uint8).tobytes())


def write_map(
    folder: Path,
    pixels: np.ndarray | None = TINY,
    name: str = "tiny",
    image_name: str | None = None,
    **keys: object,
) -> Path:
    """A map_server yaml (and the pgm of ``pixels``) in ``folder``; ``keys`` override yaml keys,
    or drop them when None."""
    image_name = image_name or f"{name}.pgm"
    if pixels is not None:
        write_pgm(folder / image_name, pixels)
    values: dict[str, object] = {
        "image": image_name,
        "resolution": 0.5,
        "origin": "[-1.0, 2.0, 0.0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    values.update(keys)
    text = "".join(f"{k}: {v}\n" for k, v in values.items() if v is not None)
    yaml_path = folder / f"{name}.yaml"
    yaml_path.write_text(text)
    return yaml_path


# --- map loader ---------------------------------------------------------------------------


@READS_A_TINY_IMAGE
def test_tiny_map_cells_origin_and_resolution(tmp_path: Path) -> None:
    grid = load_map(write_map(tmp_path))
    assert grid.cells.dtype == np.int8
    assert grid.shape == (4, 6)
    np.testing.assert_array_equal(grid.cells, TINY_EXPECTED)
    assert grid.resolution_m == 0.5
    assert grid.origin_xy_m == (-1.0, 2.0)
    # 5 + 5 + 4 free cells of 0.25 m² each.
    assert grid.free_area_m2() == pytest.approx(14 * 0.25)
    # (0.3, 3.2) m: col floor((0.3 + 1) / 0.5) = 2, row floor((3.2 - 2) / 0.5) = 2, which is
    # image row 4 - 1 - 2 = 1, col 2: value 205, unknown, so a wall.
    rc = grid.world_to_cell(np.array([0.3, 3.2]))
    np.testing.assert_array_equal(rc, [2, 2])
    assert grid.cells[2, 2] == OCCUPIED
    # (-0.9, 2.1) m is cell (0, 0): the bottom-left pixel (image row 3, col 0), free.
    np.testing.assert_array_equal(grid.world_to_cell(np.array([-0.9, 2.1])), [0, 0])
    assert grid.cells[0, 0] == FREE
    np.testing.assert_allclose(grid.cell_to_world(np.array([0, 0])), [-0.75, 2.25])


@READS_A_TINY_IMAGE
def test_wall_in_top_image_row_lands_in_last_grid_row(tmp_path: Path) -> None:
    image = np.full((5, 3), 254, dtype=np.uint8)
    image[0, :] = 0
    grid = load_map(write_map(tmp_path, pixels=image))
    assert np.all(grid.cells[-1] == OCCUPIED)
    assert np.all(grid.cells[:-1] == FREE)


@READS_A_TINY_IMAGE
def test_negate_inverts_the_reading(tmp_path: Path) -> None:
    # negate: p = v / 255, free when v / 255 < 0.196, i.e. v <= 49: only the 0 pixels (the whole
    # top image row and the bottom-right pixel) are free.
    grid = load_map(write_map(tmp_path, negate=1))
    expected = np.full((4, 6), OCCUPIED, dtype=np.int8)
    expected[3, :] = FREE
    expected[0, 5] = FREE
    np.testing.assert_array_equal(grid.cells, expected)


@READS_A_TINY_IMAGE
def test_explicit_trinary_and_scale_modes_agree_on_grey(tmp_path: Path) -> None:
    # Scale only differs from trinary in the unknown band, which a ground truth makes a wall.
    trinary = load_map(write_map(tmp_path, name="a", mode="trinary"))
    scale = load_map(write_map(tmp_path, name="b", mode="scale"))
    np.testing.assert_array_equal(trinary.cells, TINY_EXPECTED)
    np.testing.assert_array_equal(scale.cells, TINY_EXPECTED)


@READS_A_TINY_IMAGE
def test_raw_mode_reads_percent(tmp_path: Path) -> None:
    # raw: the pixel is the occupancy in percent, free when v / 100 < 0.196: 0, 10 and 19 are
    # free, 20 (0.2), 100 and 255 (unknown) are walls.
    image = np.array([[0, 10, 19, 20, 100, 255]], dtype=np.uint8)
    grid = load_map(write_map(tmp_path, pixels=image, mode="raw"))
    np.testing.assert_array_equal(grid.cells[0], [F, F, F, W, W, W])


@READS_A_TINY_IMAGE
def test_colour_and_alpha_images(tmp_path: Path) -> None:
    # BGR: (0, 255, 255) mean 170, p = 85 / 255 = 0.33: wall; (255, 255, 200) mean 236,
    # p = 0.075: free; grey 254: free.
    bgr = np.array([[[254, 254, 254], [0, 255, 255], [255, 255, 200]]], dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "rgb.png"), bgr)
    grid = load_map(write_map(tmp_path, pixels=None, name="rgb", image_name="rgb.png"))
    np.testing.assert_array_equal(grid.cells[0], [F, W, F])
    # BGRA (254, 254, 254, alpha 0): trinary averages alpha in, (3 * 254 + 0) // 4 = 190,
    # p = 0.25: wall; scale leaves alpha out: 254, free. Opaque 254 is free in both.
    bgra = np.array([[[254, 254, 254, 0], [254, 254, 254, 255]]], dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "rgba.png"), bgra)
    trinary = load_map(write_map(tmp_path, pixels=None, name="t", image_name="rgba.png"))
    scale = load_map(
        write_map(tmp_path, pixels=None, name="s", image_name="rgba.png", mode="scale")
    )
    np.testing.assert_array_equal(trinary.cells[0], [W, F])
    np.testing.assert_array_equal(scale.cells[0], [F, F])


def test_absolute_image_path(tmp_path: Path) -> None:
    write_pgm(tmp_path / "abs.pgm", TINY_WALLED)
    sub = tmp_path / "sub"
    sub.mkdir()
    grid = load_map(write_map(sub, pixels=None, image_name=str(tmp_path / "abs.pgm")))
    np.testing.assert_array_equal(grid.cells, np.pad(TINY_EXPECTED, 1, constant_values=W))


def test_missing_yaml_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.yaml"
    with pytest.raises(MapFileNotFoundError, match=r"nowhere\.yaml") as info:
        load_map(missing)
    assert isinstance(info.value, FileNotFoundError)
    assert isinstance(info.value, ACSlamError)


def test_missing_image_names_the_image(tmp_path: Path) -> None:
    path = write_map(tmp_path, pixels=None, image_name="gone.pgm")
    with pytest.raises(MapFileNotFoundError, match=r"gone\.pgm"):
        load_map(path)


@pytest.mark.parametrize(
    ("keys", "problem"),
    [
        ({"resolution": None}, "resolution"),
        ({"image": None}, "image"),
        ({"negate": None}, "negate"),
        ({"resolution": "abc"}, "resolution"),
        ({"resolution": "true"}, "resolution"),
        ({"resolution": 0}, "resolution"),
        ({"resolution": -0.05}, "resolution"),
        ({"origin": "[0.0, 0.0]"}, "origin"),
        ({"origin": "[0.0, zero, 0.0]"}, "origin"),
        ({"origin": "[0.0, 0.0, 0.5]"}, "rotated"),
        ({"negate": 2}, "negate"),
        ({"occupied_thresh": 1.5}, "occupied_thresh"),
        ({"free_thresh": -0.1}, "free_thresh"),
        ({"free_thresh": 0.7}, "free_thresh"),
        ({"mode": "fancy"}, "trinary, scale, raw"),
        ({"image": "[a, b]"}, "image"),
    ],
)
def test_malformed_yaml_values(tmp_path: Path, keys: dict, problem: str) -> None:
    path = write_map(tmp_path, **keys)
    with pytest.raises(MapFileError, match=problem) as info:
        load_map(path)
    assert "tiny.yaml" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_unparsable_yaml(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("image: [tiny.pgm\nresolution: 0.05\n")
    with pytest.raises(MapFileError, match=r"broken\.yaml"):
        load_map(path)


def test_yaml_that_is_not_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("- a\n- b\n")
    with pytest.raises(MapFileError, match=r"list\.yaml"):
        load_map(path)


def test_corrupt_image(tmp_path: Path) -> None:
    path = write_map(tmp_path, pixels=None, image_name="junk.pgm")
    (tmp_path / "junk.pgm").write_bytes(b"this is not an image at all")
    with pytest.raises(MapFileError, match=r"junk\.pgm") as info:
        load_map(path)
    assert "tiny.yaml" in str(info.value)


# Free areas from acslam_env/maps/SOURCES.md [m²].
SHIPPED_FREE_M2 = {
    "willow_garage": 2002.0,
    "aws_hospital": 1180.0,
    "aws_small_house": 158.0,
    "aws_bookstore": 155.0,
}


@pytest.mark.parametrize(("name", "free_m2"), sorted(SHIPPED_FREE_M2.items()))
def test_shipped_maps_load_by_name_with_their_free_area(name: str, free_m2: float) -> None:
    grid = load_world(name)
    np.testing.assert_array_equal(grid.cells, load_map(shipped_map_path(name)).cells)
    assert grid.resolution_m == pytest.approx(0.05)
    assert set(np.unique(grid.cells).tolist()) <= {int(FREE), int(OCCUPIED)}
    assert grid.free_area_m2() == pytest.approx(free_m2, rel=0.03)


def test_load_world_takes_names_str_and_pathlike_paths(tmp_path: Path) -> None:
    path = write_map(tmp_path, pixels=TINY_WALLED)
    for given in (path, str(path)):
        np.testing.assert_array_equal(load_world(given).cells, load_map(path).cells)
    np.testing.assert_array_equal(
        load_world("hospital", map_seed=3).cells,
        generate_floorplan("hospital", 1200.0, seed=3).cells,
    )


def test_load_world_names_the_valid_maps_for_an_unknown_name() -> None:
    with pytest.raises(ConfigError) as info:
        load_world("wilow_garage")
    assert str(info.value) == (
        "setting 'map' is 'wilow_garage' (did you mean willow_garage?): neither a map name "
        "(office, hospital, small, open_plan, willow_garage, aws_hospital, aws_small_house, "
        "aws_bookstore) nor the path of a map_server .yaml file"
    )


def test_load_world_says_to_pass_the_yaml_for_a_map_image(tmp_path: Path) -> None:
    path = write_map(tmp_path)
    image = path.with_suffix(".pgm")
    assert image.is_file()
    with pytest.raises(MapFileError) as info:
        load_world(image)
    assert str(info.value) == (
        f"map {str(image)!r} is an image; pass the map_server yaml that "
        f"names it instead: {str(path)!r}"
    )
    with pytest.raises(MapFileError) as info:
        load_world(tmp_path / "plan.PNG")  # no yaml beside it, and no file at all
    assert str(info.value) == (
        f"map {str(tmp_path / 'plan.PNG')!r} is an image; pass the map_server yaml that names "
        "it (image, resolution, origin, negate, occupied_thresh, free_thresh) instead"
    )


@pytest.mark.parametrize("name", ["willow_garage", "maps/lab.yaml"])
def test_load_world_refuses_a_map_seed_for_a_fixed_floor_plan(name: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_world(name, map_seed=3)
    assert str(info.value) == (
        f"setting 'map_seed' is 3, but map {name!r} is a fixed floor plan; map_seed draws a "
        "fresh layout of a procedural preset (office, hospital, small, open_plan): leave it None"
    )


def test_shipped_maps_carry_their_licences() -> None:
    sources = (shipped_map_path("willow_garage").parent / "SOURCES.md").read_text()
    for name in shipped_maps():
        assert f"`{name}`" in sources
        assert shipped_map_path(name).is_file()
    assert "CC-BY-3.0" in sources and "MIT-0" in sources
    assert "https://creativecommons.org/licenses/by/3.0/" in sources
    with pytest.raises(ConfigError, match="shipped maps: willow_garage, aws_hospital"):
        shipped_map_path("office")


# --- floor plans --------------------------------------------------------------------------


def centre_free_components(grid: OccupancyGrid, radius_m: float) -> int:
    """Number of 8-connected components of the centre-free cells (scipy, not cv2)."""
    _, count = ndimage.label(center_free_mask(grid, radius_m), structure=np.ones((3, 3)))
    return count


@pytest.mark.parametrize(
    ("kind", "area_m2"),
    [
        ("office", 150.0),
        ("office", 700.0),
        ("hospital", 300.0),
        ("hospital", 1200.0),
        ("open_plan", 60.0),
        ("open_plan", 400.0),
        ("open_plan", 1500.0),
    ],
)
def test_floorplan_is_deterministic_sized_closed_and_connected(kind: str, area_m2: float) -> None:
    grid = generate_floorplan(kind, area_m2, seed=3)
    again = generate_floorplan(kind, area_m2, seed=3)
    np.testing.assert_array_equal(grid.cells, again.cells)
    assert grid.resolution_m == 0.05
    assert grid.origin_xy_m == (0.0, 0.0)
    assert set(np.unique(grid.cells).tolist()) == {int(FREE), int(OCCUPIED)}
    assert grid.free_area_m2() == pytest.approx(area_m2, rel=0.15)
    # The border of the grid is outside the building (or its outer wall): occupied.
    border = np.concatenate([grid.cells[0], grid.cells[-1], grid.cells[:, 0], grid.cells[:, -1]])
    assert np.all(border == OCCUPIED)
    assert centre_free_components(grid, 0.2) == 1
    assert centre_free_components(grid, 0.25) == 1


def test_floorplan_seeds_differ() -> None:
    a = generate_floorplan("office", 400.0, seed=0)
    b = generate_floorplan("office", 400.0, seed=1)
    assert a.shape != b.shape or not np.array_equal(a.cells, b.cells)


def test_open_plan_seeds_differ_and_the_preset_is_its_fixed_seed() -> None:
    a = generate_floorplan("open_plan", 500.0, seed=0)
    b = generate_floorplan("open_plan", 500.0, seed=1)
    assert a.shape != b.shape or not np.array_equal(a.cells, b.cells)
    # The preset: kind open_plan, 800 m², layout seed 3; map_seed draws another layout.
    np.testing.assert_array_equal(
        make_preset("open_plan").cells, generate_floorplan("open_plan", 800.0, seed=3).cells
    )
    np.testing.assert_array_equal(
        load_world("open_plan", map_seed=7).cells,
        generate_floorplan("open_plan", 800.0, seed=7).cells,
    )


def swept_share(grid: OccupancyGrid, radius_m: float) -> float:
    """Share of the free area a disc of ``radius_m`` sweeps when it moves about the largest
    region its centre can reach: centres are the free cells farther than ``radius_m`` from
    every occupied cell (scipy's exact Euclidean distance transform, not the package's mask);
    the swept cells are those within ``radius_m`` of that region."""
    free = grid.cells == FREE
    clearance_m = ndimage.distance_transform_edt(free) * grid.resolution_m
    labels, count = ndimage.label(clearance_m > radius_m, structure=np.ones((3, 3)))
    assert count >= 1
    largest = labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    swept = ndimage.distance_transform_edt(~largest) * grid.resolution_m <= radius_m
    return float(np.count_nonzero(swept & free) / np.count_nonzero(free))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_open_plan_is_open(seed: int) -> None:
    """A disc 1.2 m across (wider than any door, 0.9-1.2 m; narrower than the desk aisles,
    1.3-1.6 m, and the openings between halls, 3-5 m) sweeps most of an open-plan floor, but
    in an office of the same size only the corridors and the few rooms joined to them
    without a door."""
    open_plan = swept_share(generate_floorplan("open_plan", 800.0, seed=seed), 0.6)
    office = swept_share(generate_floorplan("office", 800.0, seed=seed), 0.6)
    assert open_plan > 0.8
    assert office < 0.7
    assert open_plan > office + 0.2


def test_floorplan_rejects_bad_settings() -> None:
    with pytest.raises(ConfigError, match="office, hospital, open_plan"):
        generate_floorplan("castle", 500.0, seed=0)
    with pytest.raises(ConfigError, match="area_m2"):
        generate_floorplan("office", 10.0, seed=0)
    with pytest.raises(ConfigError, match="resolution_m"):
        generate_floorplan("office", 500.0, seed=0, resolution_m=0.0)


def test_presets() -> None:
    assert procedural_presets() == ("office", "hospital", "small", "open_plan")
    assert shipped_maps() == ("willow_garage", "aws_hospital", "aws_small_house", "aws_bookstore")
    assert presets() == procedural_presets() + shipped_maps()
    assert acslam_env.presets() == presets()
    with pytest.raises(ConfigError, match="office, hospital, small, open_plan"):
        make_preset("mansion")
    small = make_preset("small")
    np.testing.assert_array_equal(small.cells, make_preset("small").cells)
    assert small.free_area_m2() == pytest.approx(150.0, rel=0.15)
    fresh = make_preset("small", seed=11)
    assert fresh.free_area_m2() == pytest.approx(150.0, rel=0.15)
    assert fresh.shape != small.shape or not np.array_equal(fresh.cells, small.cells)
    # A 0.2 m robot can reach (almost) all of the small preset through its doors.
    start = sample_start_poses(small, 1, np.random.default_rng(0), 0.2)
    reach = reachable_free_mask(small, start[:, :2], 0.2)
    assert np.count_nonzero(reach) * small.cell_area_m2 > 0.9 * small.free_area_m2()


@pytest.mark.parametrize(
    ("name", "area_m2"), [("office", 2000.0), ("hospital", 1200.0), ("open_plan", 800.0)]
)
def test_large_presets_size(name: str, area_m2: float) -> None:
    grid = make_preset(name)
    assert grid.free_area_m2() == pytest.approx(area_m2, rel=0.15)
    assert centre_free_components(grid, 0.25) == 1


# --- reachability -------------------------------------------------------------------------


def test_center_free_mask_around_one_obstacle_cell() -> None:
    # One occupied cell in the middle of a free 31 x 31 grid, 0.05 m cells, radius 0.25 m
    # (5 cells). A centre at offset (a, b) cells is blocked when the point-to-square distance
    # (max(|a| - 0.5, 0), max(|b| - 0.5, 0)) is below 5 cells. Per row a: |a| <= 2 -> |b| <= 5
    # (11 cells), |a| = 3 or 4 -> |b| <= 4 (9), |a| = 5 -> |b| <= 2 (5): 11 + 2 (11 + 11 + 9 +
    # 9 + 5) = 101 blocked cells. The map's edge blocks too, but only within 5 cells of it:
    # the window of rows and cols 8..22 around the obstacle sees the obstacle alone.
    cells = np.full((31, 31), FREE, dtype=np.int8)
    cells[15, 15] = OCCUPIED
    grid = OccupancyGrid(cells, 0.05)
    blocked = ~center_free_mask(grid, 0.25)
    assert np.count_nonzero(blocked[8:23, 8:23]) == 101
    assert blocked[15, 20] and not blocked[15, 21]
    assert blocked[20, 17] and not blocked[20, 18]


def test_center_free_mask_map_edge_blocks() -> None:
    grid = OccupancyGrid(np.full((10, 10), FREE, dtype=np.int8), 0.1)
    # Radius 0.2 m = 2 cells: a centre needs 2.5 cells to the edge -> rows and cols 2..7 are
    # free of the edge (cell 2 has its centre 2.5 cells = 0.25 m from the edge).
    mask = center_free_mask(grid, 0.2)
    assert np.count_nonzero(mask) == 6 * 6
    assert mask[2, 2] and not mask[1, 5]


def two_rooms() -> OccupancyGrid:
    """20 x 41 cells of 0.1 m: walls on the border and along column 20, which has a door of
    three cells (rows 9..11, 0.3 m): too narrow for a 0.2 m robot (it needs 0.4 m)."""
    cells = np.full((20, 41), FREE, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCCUPIED
    cells[:, 20] = OCCUPIED
    cells[9:12, 20] = FREE
    return OccupancyGrid(cells, 0.1, (1.0, -2.0))


def test_reachable_free_mask_two_rooms_and_a_narrow_door() -> None:
    grid = two_rooms()
    start = np.array([[1.0 + 0.55, -2.0 + 0.55]])  # cell (5, 5) of the left room
    reach = reachable_free_mask(grid, start, 0.2)
    # Radius 2 cells: centre-free cells are 3 or more cells from a wall: rows 3..16, cols
    # 3..17 in the left room, and (10, 18) facing the door (its nearest walls (8, 20) and
    # (12, 20) are at offsets (2, 2): 1.5 cells each way, sqrt(4.5) > 2). The footprint covers
    # offsets with |a|, |b| <= 2 except (2, 2): the left room's 18 x 19 interior but its four
    # corner cells, plus the three door cells (9..11, 20) reached from (10, 18).
    # 18 * 19 - 4 + 3 = 341 cells of 0.01 m².
    assert np.count_nonzero(reach) == 341
    assert reach[10, 20] and reach[9, 20] and not reach[10, 21]
    assert not reach[1, 1] and reach[1, 2]
    assert not np.any(reach[:, 21:])
    assert np.count_nonzero(reach) * grid.cell_area_m2 == pytest.approx(3.41)
    # Starting in both rooms counts both: the right room is the mirror image of the left one
    # (its cell (10, 22) facing the door too), so twice the area.
    both = reachable_free_mask(grid, np.vstack([start, [[1.0 + 3.55, -2.0 + 0.55]]]), 0.2)
    assert np.count_nonzero(both) == 2 * 341 - 3
    # A smaller robot (0.1 m: 1 cell, needs 0.2 m) passes the 0.3 m door.
    small = reachable_free_mask(grid, start, 0.1)
    assert np.any(small[:, 21:])


def test_reachable_free_mask_start_on_a_wall() -> None:
    grid = two_rooms()
    with pytest.raises(ConfigError, match="robot 1"):
        reachable_free_mask(grid, np.array([[1.55, -1.45], [1.0 + 2.05, -1.45]]), 0.2)
    with pytest.raises(ConfigError, match="robot 0"):
        reachable_free_mask(grid, np.array([[-5.0, 0.0]]), 0.2)


def test_sample_start_poses_valid_close_and_reproducible() -> None:
    grid = make_preset("small")
    poses = sample_start_poses(grid, 4, np.random.default_rng(7), 0.2)
    assert poses.shape == (4, 3)
    validate_start_poses(grid, poses, 0.2)
    gaps = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2)
    assert np.all(gaps[~np.eye(4, dtype=bool)] >= 2 * 0.2 + 0.1 - 1e-9)
    assert np.all(gaps[0] <= 1.0 + 1e-9)
    assert np.all((poses[:, 2] >= -np.pi) & (poses[:, 2] < np.pi))
    # The anchor (robot 0) keeps 0.5 m from the walls.
    anchor = grid.world_to_cell(poses[0, :2])
    assert center_free_mask(grid, 0.5)[anchor[0], anchor[1]]
    again = sample_start_poses(grid, 4, np.random.default_rng(7), 0.2)
    np.testing.assert_array_equal(poses, again)
    other = sample_start_poses(grid, 4, np.random.default_rng(8), 0.2)
    assert not np.array_equal(poses, other)


def test_sample_start_poses_impossible() -> None:
    grid = make_preset("small")
    with pytest.raises(ConfigError, match="30 robots"):
        sample_start_poses(grid, 30, np.random.default_rng(0), 0.2, spread_m=0.5)
    with pytest.raises(ConfigError, match="clearance"):
        sample_start_poses(grid, 2, np.random.default_rng(0), 0.2, clearance_m=20.0)
    with pytest.raises(ConfigError, match="num_robots"):
        sample_start_poses(grid, 0, np.random.default_rng(0), 0.2)


def test_validate_start_poses_errors() -> None:
    grid = two_rooms()
    good = np.array([[1.55, -1.45, 0.0], [2.55, -1.45, 1.0]])
    validate_start_poses(grid, good, 0.2)
    with pytest.raises(ConfigError, match=r"robot 1: .*outside the map"):
        validate_start_poses(grid, np.array([good[0], [100.0, 0.0, 0.0]]), 0.2)
    with pytest.raises(ConfigError, match=r"robot 0: .*touches a wall"):
        validate_start_poses(grid, np.array([[1.05, -1.45, 0.0], good[1]]), 0.2)
    with pytest.raises(ConfigError, match="robots 0 and 1 overlap"):
        validate_start_poses(grid, np.array([good[0], [1.85, -1.45, 0.0]]), 0.2)
    with pytest.raises(ConfigError, match=r"\(N, 3\)"):
        validate_start_poses(grid, good[:, :2], 0.2)


def test_the_shipped_maps_frames_match_the_papers_gazebo_worlds():
    """The launch files' start poses (Gazebo world frame, reference/ahmed2024-real-system.md)
    land in the free space of the shipped maps at the same coordinates: Willow Garage's three
    where a robot's disc fits; the hospital's in free cells, the two beside walls within 1 m of
    where the disc fits (the SLAM-made walls are thicker than Gazebo's)."""
    willow = acslam_env.load_map(shipped_map_path("willow_garage"))
    fits = center_free_mask(willow, 0.2)
    for xy in [(-6.0, 0.0), (-6.0, 6.0), (7.0, -7.0)]:
        r, c = willow.world_to_cell(np.array(xy))
        assert fits[r, c], xy
    hospital = acslam_env.load_map(shipped_map_path("aws_hospital"))
    fits = center_free_mask(hospital, 0.2)
    rows, cols = np.nonzero(fits)
    for xy in [(1.0, 8.0), (-10.0, 0.0), (-10.0, 2.0), (10.0, 0.0)]:
        r, c = hospital.world_to_cell(np.array(xy))
        assert hospital.cells[r, c] == FREE, xy
        nearest_m = np.hypot(rows - r, cols - c).min() * hospital.resolution_m
        assert nearest_m <= 1.0, (xy, nearest_m)


def test_the_papers_start_poses_fit_the_shipped_maps_and_the_replaced_ones_do_not():
    """``PAPER_START_POSES`` pass ``validate_start_poses`` with the default 0.2 m disc. The two
    hospital launch-file poses it does not use are rejected there: (-10, 0) (the sync and MAGS
    launch files; the async one has (-10, 2)) and (10, 0) (replaced by (10, 2))."""
    for name in ("willow_garage", "aws_hospital"):
        grid = acslam_env.load_map(shipped_map_path(name))
        poses = paper_start_poses(name, 3)
        assert poses.shape == (3, 3) and (poses[:, 2] == 0.0).all()
        validate_start_poses(grid, poses, 0.2)
        np.testing.assert_array_equal(paper_start_poses(name, 2), poses[:2])
        assert paper_start_poses(name, 4) is None  # the launch files start three
    np.testing.assert_array_equal(
        paper_start_poses("willow_garage", 3),
        [(-6.0, 0.0, 0.0), (-6.0, 6.0, 0.0), (7.0, -7.0, 0.0)],
    )
    hospital = acslam_env.load_map(shipped_map_path("aws_hospital"))
    for i, launch_xy in ((1, (-10.0, 0.0)), (2, (10.0, 0.0))):
        poses = paper_start_poses("aws_hospital", 3).copy()
        poses[i, :2] = launch_xy
        with pytest.raises(ConfigError, match=f"robot {i}: .*touches a wall"):
            validate_start_poses(hospital, poses, 0.2)
    assert paper_start_poses("hospital", 3) is None and paper_start_poses("small", 1) is None


# --- map_area_m2 and map_style ---------------------------------------------------------------


def test_map_area_and_style_settings_make_the_world_the_env_runs_on() -> None:
    from acslam_env.env import ACSlamEnv
    from acslam_env.world.slam_style import slam_style

    # A preset's kind at another size: the same call as generate_floorplan's.
    env = ACSlamEnv(map="office", map_seed=7, map_area_m2=600.0, num_robots=1)
    np.testing.assert_array_equal(env.world.cells, generate_floorplan("office", 600.0, 7).cells)
    # Without map_seed: the preset's fixed layout seed (office: 2) at that size.
    np.testing.assert_array_equal(
        load_world("office", map_area_m2=600.0).cells, generate_floorplan("office", 600.0, 2).cells
    )
    # slam: slam_style with seed 0 for the fixed layout, its unknown cells read as walls.
    plan = make_preset("small")
    expected = slam_style(plan, 0).cells.copy()
    expected[expected == UNKNOWN] = OCCUPIED
    styled = ACSlamEnv(map="small", map_style="slam", num_robots=1).world
    np.testing.assert_array_equal(styled.cells, expected)
    assert np.count_nonzero(styled.cells == FREE) < np.count_nonzero(plan.cells == FREE)
    # A seeded layout's raggedness comes from another stream than its layout: not seed 7.
    seeded = load_world("small", map_seed=7, map_style="slam")
    again = load_world("small", map_seed=7, map_style="slam")
    np.testing.assert_array_equal(seeded.cells, again.cells)
    same_seed = slam_style(make_preset("small", seed=7), 7).cells.copy()
    same_seed[same_seed == UNKNOWN] = OCCUPIED
    assert not np.array_equal(seeded.cells, same_seed)
    # A shipped map takes the style (its fixed seed 0) but no area.
    willow = load_world("aws_bookstore", map_style="slam")
    assert willow.shape == load_world("aws_bookstore").shape
    # The default is the plan as drawn.
    np.testing.assert_array_equal(ACSlamEnv(map="small", num_robots=1).world.cells, plan.cells)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"map": "willow_garage", "map_area_m2": 600.0}, "'map_area_m2'.*fixed floor plan"),
        (
            {"map": "office", "map_area_m2": 20.0},
            "'map_area_m2'.*allowed range: \\[50.0, 20000.0\\]",
        ),
        ({"map": "office", "map_area_m2": 30000.0}, "'map_area_m2'"),
        ({"map": "office", "map_style": "ragged"}, "'map_style'.*plan, slam"),
    ],
)
def test_map_area_and_style_errors_name_the_setting(settings: dict, message: str) -> None:
    from acslam_env.env import ACSlamEnv

    with pytest.raises(ConfigError, match=message):
        ACSlamEnv(num_robots=1, **settings)
