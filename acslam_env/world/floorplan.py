"""Seeded procedural floor plans of office buildings, hospitals and open-plan floors, as
ground-truth grids: the presets, the one entry point ``generate_floorplan``, and the office and
hospital generator (the open-plan one is :mod:`acslam_env.world.open_plan`; the rooms and
furniture both build with, :mod:`acslam_env.world.building`).

A building is a stack of *bands* along y, each a double-loaded corridor: a row of rooms, the
corridor, another row of rooms. Crossing corridors run along y through every band and join them.
Room rows are cut into rooms 3–6 m wide (office) or wards 3.5–6.5 m wide (hospital); each room
opens onto its corridor through a door 0.9–1.2 m wide. Offices get a few larger rooms (meeting
rooms with a table) and open-plan areas with desk islands; hospitals get wider corridors, wards
with beds against the back wall, treatment rooms with tables and cabinets, and a lobby with a
reception desk and benches.

Walls are 0.10–0.15 m thick, the outer wall is closed, and every cell outside the building is
OCCUPIED.

Every random draw comes from one ``np.random.default_rng(seed)``: the same arguments give the same
grid. The building's length is adjusted until the free area is within a few per cent of the one
asked for; each finished plan is checked to be one connected region for discs of radius 0.2 m and
0.25 m, and redrawn (a capped number of times) when it is not.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from acslam_env.errors import ConfigError
from acslam_env.world.building import (
    OUTER_WALL_M,
    OUTSIDE_M,
    WALL_M,
    Room,
    Style,
    carve_room,
    desk_islands,
    furnish_lobby,
    partition,
    to_cells,
)
from acslam_env.world.grid import FREE, OCCUPIED, OccupancyGrid
from acslam_env.world.open_plan import (
    OPEN_PLAN_STYLE,
    OpenSection,
    build_open_plan,
    draw_open_section,
)
from acslam_env.world.reachability import center_free_mask

KINDS = ("office", "hospital", "open_plan")
_PRESETS: dict[str, tuple[str, float, int]] = {
    # name: (kind, free area [m²], the seed of its fixed layout)
    "office": ("office", 2000.0, 2),
    "hospital": ("hospital", 1200.0, 2),
    "small": ("office", 150.0, 4),
    "open_plan": ("open_plan", 800.0, 3),
}
_MIN_AREA_M2 = 50.0
_MAX_AREA_M2 = 20000.0
AREA_RANGE_M2 = (_MIN_AREA_M2, _MAX_AREA_M2)
"""The free areas [m²] ``generate_floorplan`` takes (the ``map_area_m2`` setting's range)."""
_MIN_RES_M = 0.01
_MAX_RES_M = 0.2
# Free area accepted at once, as a fraction of the one asked for; plans within the looser bound
# are kept as a fallback.
_AREA_TOL = 0.04
_AREA_TOL_MAX = 0.15
# Plans drawn before giving up [count].
_MAX_ATTEMPTS = 24
# Robot radii [m] for which the free space must be one connected region.
_CHECK_RADII_M = (0.2, 0.25)


_STYLES = {
    "office": Style(
        corridor_m=(1.8, 2.2),
        room_depth_m=(4.0, 5.5),
        room_width_m=(3.0, 6.0),
        merge_prob=0.12,
        crossing_every_m=28.0,
        aspect=(1.2, 2.0),
    ),
    "hospital": Style(
        corridor_m=(2.5, 3.0),
        room_depth_m=(5.0, 6.5),
        room_width_m=(3.5, 6.5),
        merge_prob=0.15,
        crossing_every_m=30.0,
        aspect=(1.2, 1.8),
    ),
    "open_plan": OPEN_PLAN_STYLE,
}


@dataclass(frozen=True)
class _Section:
    """What stays fixed while the building's length is adjusted: sizes in cells."""

    wall: int  # inner wall thickness
    outer: int  # outer wall thickness
    outside: int  # occupied border outside the outer wall
    corridor: int
    depths: tuple[tuple[int, int], ...]  # per band: (lower row, upper row) room depth
    crossings: int  # number of crossing corridors


def procedural_presets() -> tuple[str, ...]:
    """The names of the procedural built-in worlds: ("office", "hospital", "small",
    "open_plan").

    ``acslam_env.presets()`` lists these and the shipped real floor plans."""
    return tuple(_PRESETS)


def preset_area_m2(name: str) -> float:
    """The free area [m²] a procedural preset's layouts aim for (``office``: 2000).

    Raises:
        ConfigError: unknown name.
    """
    if name not in _PRESETS:
        raise ConfigError(
            f"unknown procedural map preset {name!r}; valid presets: {', '.join(_PRESETS)}"
        )
    return _PRESETS[name][1]


def make_preset(name: str, seed: int | None = None, area_m2: float | None = None) -> OccupancyGrid:
    """A procedural built-in world.

    Args:
        name: one of ``procedural_presets()``: ``office`` (about 2000 m² of offices),
            ``hospital`` (about 1200 m²), ``small`` (about 150 m²: a corridor and a few
            rooms) or ``open_plan`` (about 800 m²: open-plan halls of desks).
        seed: None for the preset's fixed layout; an int for a fresh layout of the same kind
            and size.
        area_m2: free area [m²] of a building of the preset's kind (with the fixed layout's
            seed when ``seed`` is None); None: the preset's own size.

    Raises:
        ConfigError: unknown name, or an area out of range.
    """
    if name not in _PRESETS:
        raise ConfigError(
            f"unknown procedural map preset {name!r}; valid presets: {', '.join(_PRESETS)}"
        )
    kind, own_area_m2, fixed_seed = _PRESETS[name]
    return generate_floorplan(
        kind, own_area_m2 if area_m2 is None else area_m2, fixed_seed if seed is None else seed
    )


def generate_floorplan(
    kind: str, area_m2: float, seed: int, resolution_m: float = 0.05
) -> OccupancyGrid:
    """A random building of the given kind with about ``area_m2`` [m²] of free space.

    Args:
        kind: ``"office"``, ``"hospital"`` or ``"open_plan"``.
        area_m2: free floor area to aim for [m²], in [50, 20000]; the result is within 4 %
            of it in almost every case and always within 15 %.
        seed: seed (>= 0) of the one generator every draw comes from.
        resolution_m: cell side [m], in [0.01, 0.2].

    Returns:
        FREE / OCCUPIED grid, origin (0, 0) at its lower-left corner.

    Raises:
        ConfigError: a setting is out of range, or no plan passed the checks within the cap.
    """
    if kind not in _STYLES:
        raise ConfigError(f"unknown floor plan kind {kind!r}; valid kinds: {', '.join(KINDS)}")
    area = float(area_m2)
    if not _MIN_AREA_M2 <= area <= _MAX_AREA_M2:
        raise ConfigError(f"area_m2 must lie in [{_MIN_AREA_M2}, {_MAX_AREA_M2}] m², got {area_m2}")
    res = float(resolution_m)
    if not _MIN_RES_M <= res <= _MAX_RES_M:
        raise ConfigError(
            f"resolution_m must lie in [{_MIN_RES_M}, {_MAX_RES_M}] m, got {resolution_m}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")

    style = _STYLES[kind]
    rng = np.random.default_rng(seed)
    section: _Section | OpenSection
    if kind == "open_plan":
        section, length = draw_open_section(rng, style, area, res)
    else:
        section, length = _draw_section(rng, style, area, res)
    fallback: tuple[float, np.ndarray] | None = None
    for _ in range(_MAX_ATTEMPTS):
        if isinstance(section, OpenSection):
            cells = build_open_plan(rng, style, section, length, res)
        else:
            cells = _build(rng, kind, style, section, length, res)
        if not _is_connected(cells, res):
            continue
        free_m2 = float(np.count_nonzero(cells == FREE)) * res * res
        error = abs(free_m2 / area - 1.0)
        if error <= _AREA_TOL:
            return OccupancyGrid(cells, res)
        if error <= _AREA_TOL_MAX and (fallback is None or error < fallback[0]):
            fallback = (error, cells)
        # Free area grows about in proportion to the length inside the outer walls.
        length = max(2, round(length * area / max(free_m2, res * res)))
    if fallback is not None:
        return OccupancyGrid(fallback[1], res)
    raise ConfigError(
        f"could not generate a connected {kind} floor plan of {area} m² at {res} m resolution "
        f"in {_MAX_ATTEMPTS} attempts (seed {seed}); try another seed or area"
    )


def _draw_section(
    rng: np.random.Generator, style: Style, area: float, res: float
) -> tuple[_Section, int]:
    """The cross-section of the building and a first guess of its inner length [cells]."""
    wall = to_cells(rng.uniform(*WALL_M), res)
    outer = max(wall, to_cells(OUTER_WALL_M, res))
    corridor = to_cells(rng.uniform(*style.corridor_m), res)
    mean_depth_m = sum(style.room_depth_m) / 2.0
    band_m = 2.0 * mean_depth_m + corridor * res + 3.0 * wall * res
    # Walls and furniture take about an eighth of a building's floor.
    footprint_m2 = area / 0.87
    aspect = rng.uniform(*style.aspect)

    def shape_error(bands: int) -> float:
        depth_m = bands * band_m
        return abs(math.log(footprint_m2 / depth_m / depth_m / aspect))

    bands = min(range(1, 40), key=shape_error)
    depths = tuple(
        (
            to_cells(rng.uniform(*style.room_depth_m), res),
            to_cells(rng.uniform(*style.room_depth_m), res),
        )
        for _ in range(bands)
    )
    depth_m = sum(a + b for a, b in depths) * res + bands * (corridor * res + 2 * wall * res)
    length_m = footprint_m2 / depth_m
    if bands > 1:
        # Bands are only joined through crossing corridors.
        crossings = max(1, math.floor(length_m / style.crossing_every_m))
    else:
        # In a single band a crossing corridor is only a short cut to the outer wall.
        crossings = math.floor(length_m / (2.0 * style.crossing_every_m))
    section = _Section(
        wall=wall,
        outer=outer,
        outside=to_cells(OUTSIDE_M, res),
        corridor=corridor,
        depths=depths,
        crossings=crossings,
    )
    return section, to_cells(length_m, res)


def _build(
    rng: np.random.Generator,
    kind: str,
    style: Style,
    section: _Section,
    length: int,
    res: float,
) -> np.ndarray:
    """One plan with ``length`` cells between the outer walls, as int8 cells (H, W)."""
    s = section
    t = s.wall
    # Vertical layout: per band the lower room row, the corridor and the upper room row.
    bands: list[tuple[tuple[int, int], tuple[int, int], tuple[int, int]]] = []
    y = s.outside + s.outer
    for lower, upper in s.depths:
        row_a = (y, y + lower)
        corr = (row_a[1] + t, row_a[1] + t + s.corridor)
        row_b = (corr[1] + t, corr[1] + t + upper)
        bands.append((row_a, corr, row_b))
        y = row_b[1] + t
    inner_top = y - t
    height = inner_top + s.outer + s.outside
    x_in0 = s.outside + s.outer
    x_in1 = x_in0 + length
    width = x_in1 + s.outer + s.outside
    cells = np.full((height, width), OCCUPIED, dtype=np.int8)

    segments = _segments(rng, x_in0, x_in1, s.crossings, s.corridor, t)
    for _, corr, _ in bands:
        cells[corr[0] : corr[1], x_in0:x_in1] = FREE
    # Crossing corridors, between the segments, run through every band from outer wall to
    # outer wall.
    for (_, end), (start, _) in itertools.pairwise(segments):
        cells[s.outside + s.outer : inner_top, end + t : start - t] = FREE

    # Rows of rooms: (y0, y1, corridor above?) for every band, and their segments.
    rows = []
    for row_a, _, row_b in bands:
        rows.append((row_a, True))
        rows.append((row_b, False))
    big = _special_areas(rng, kind, cells, bands, segments, res)
    for index, ((y0, y1), corridor_above) in enumerate(rows):
        for seg_index, (x0, x1) in enumerate(segments):
            for a, b in _free_intervals(x0, x1, big.get((index, seg_index), []), t):
                for r0, r1 in partition(rng, a, b, style, t, res):
                    room = Room(r0, r1, y0, y1, corridor_above)
                    carve_room(rng, kind, cells, room, t, res)
    return cells


def _segments(
    rng: np.random.Generator, x0: int, x1: int, crossings: int, corridor: int, wall: int
) -> list[tuple[int, int]]:
    """The x intervals [cells] of the room rows between crossing corridors."""
    usable = (x1 - x0) - crossings * (corridor + 2 * wall)
    if crossings == 0 or usable < (crossings + 1) * 2:
        return [(x0, x1)]
    weights = rng.uniform(0.75, 1.25, size=crossings + 1)
    lengths = np.floor(usable * weights / weights.sum()).astype(int)
    lengths[-1] += usable - int(lengths.sum())
    segments = []
    x = x0
    for i, n in enumerate(lengths):
        segments.append((x, x + int(n)))
        x += int(n)
        if i < crossings:
            x += corridor + 2 * wall
    return segments


def _special_areas(
    rng: np.random.Generator,
    kind: str,
    cells: np.ndarray,
    bands: list[tuple[tuple[int, int], tuple[int, int], tuple[int, int]]],
    segments: list[tuple[int, int]],
    res: float,
) -> dict[tuple[int, int], list[tuple[int, int]]]:
    """Carve the halls that span a whole band over part of a segment, the corridor running
    through them: the lobby (hospital) or open-plan areas (office). Return the x intervals
    they take from each (row index, segment index)."""
    taken: dict[tuple[int, int], list[tuple[int, int]]] = {}
    if kind == "hospital":
        # The lobby is at one end of the building, in its first band.
        seg_index = 0 if rng.random() < 0.5 else len(segments) - 1
        halls = [(0, seg_index, seg_index == 0, (10.0, 16.0))]
    else:
        area_m2 = float(cells.size) * res * res
        n_open = 0 if area_m2 < 300.0 else (1 if area_m2 < 1500.0 else 2)
        candidates = [
            (band, seg)
            for band in range(len(bands))
            for seg, (x0, x1) in enumerate(segments)
            if (x1 - x0) * res >= 12.0
        ]
        picks = sorted(int(p) for p in rng.permutation(len(candidates))[:n_open])
        halls = [(*candidates[p], rng.random() < 0.5, (12.0, 20.0)) for p in picks]
    for band_index, seg_index, at_start, length_m in halls:
        band = bands[band_index]
        a, b = _end_interval(rng, segments[seg_index], at_start, length_m, res)
        (y0, _), _, (_, y1) = band
        cells[y0:y1, a:b] = FREE
        if kind == "hospital":
            furnish_lobby(rng, cells, (a, b), band, res)
        else:
            desk_islands(rng, cells, (a, b), band, res)
        taken[(2 * band_index, seg_index)] = [(a, b)]
        taken[(2 * band_index + 1, seg_index)] = [(a, b)]
    return taken


def _end_interval(
    rng: np.random.Generator,
    segment: tuple[int, int],
    at_start: bool,
    length_m: tuple[float, float],
    res: float,
) -> tuple[int, int]:
    """An interval of a drawn length at one end of a segment (all of it when that is short)."""
    x0, x1 = segment
    n = min(x1 - x0, to_cells(rng.uniform(*length_m), res))
    # A sliver too narrow for a room would be left over: take it too.
    if (x1 - x0) - n < to_cells(4.0, res):
        n = x1 - x0
    return (x0, x0 + n) if at_start else (x1 - n, x1)


def _free_intervals(
    x0: int, x1: int, taken: list[tuple[int, int]], wall: int
) -> list[tuple[int, int]]:
    """Parts of [x0, x1) not taken, with a wall left beside every taken interval."""
    parts = []
    x = x0
    for a, b in sorted(taken):
        if a - wall > x:
            parts.append((x, a - wall))
        x = max(x, b + wall)
    if x < x1:
        parts.append((x, x1))
    return parts


def _is_connected(cells: np.ndarray, res: float) -> bool:
    """Whether the free space is one connected region for every robot radius checked."""
    grid = OccupancyGrid(cells, res)
    for radius_m in _CHECK_RADII_M:
        mask = center_free_mask(grid, radius_m).astype(np.uint8)
        count, _ = cv2.connectedComponents(mask, connectivity=8)
        if count != 2:
            return False
    return True
