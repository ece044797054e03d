"""Seeded procedural floor plans of office buildings, hospitals and open-plan floors, as
ground-truth grids.

A building is a stack of *bands* along y, each a double-loaded corridor: a row of rooms, the
corridor, another row of rooms. Crossing corridors run along y through every band and join them.
Room rows are cut into rooms 3–6 m wide (office) or wards 3.5–6.5 m wide (hospital); each room
opens onto its corridor through a door 0.9–1.2 m wide. Offices get a few larger rooms (meeting
rooms with a table) and open-plan areas with desk islands; hospitals get wider corridors, wards
with beds against the back wall, treatment rooms with tables and cabinets, and a lobby with a
reception desk and benches.

An open-plan floor (``open_plan``) is one large hall, or two or three halls side by side along x
joined by wide openings (3–5 m, one over the main aisle and, in a deep hall, another), with a
main aisle 1.8–2.6 m wide running along x through every hall, islands of desks on both sides of
it (the office's open-plan areas), and square columns (0.4–0.6 m, 6.5–8.5 m apart) wherever 1 m
of floor stays clear around them. A floor deeper than 12 m has a strip of small enclosed rooms
4–5.5 m deep along one long wall: meeting rooms with a table, offices, and a core (a stair well
and a row of toilet cubicles), each with a door onto the hall.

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
from acslam_env.world.grid import FREE, OCCUPIED, OccupancyGrid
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
_DOOR_M = (0.9, 1.2)
_WALL_M = (0.10, 0.15)
_OUTER_WALL_M = 0.15
# Occupied border around the outer wall [m]: the ground outside the building.
_OUTSIDE_M = 0.5


@dataclass(frozen=True)
class _Style:
    """The size ranges [m] of one kind of building."""

    corridor_m: tuple[float, float]
    room_depth_m: tuple[float, float]
    room_width_m: tuple[float, float]
    merge_prob: float  # chance that a room joins its neighbour into one larger room
    crossing_every_m: float  # about one crossing corridor per this building length
    aspect: tuple[float, float]  # building length / depth


_STYLES = {
    "office": _Style(
        corridor_m=(1.8, 2.2),
        room_depth_m=(4.0, 5.5),
        room_width_m=(3.0, 6.0),
        merge_prob=0.12,
        crossing_every_m=28.0,
        aspect=(1.2, 2.0),
    ),
    "hospital": _Style(
        corridor_m=(2.5, 3.0),
        room_depth_m=(5.0, 6.5),
        room_width_m=(3.5, 6.5),
        merge_prob=0.15,
        crossing_every_m=30.0,
        aspect=(1.2, 1.8),
    ),
    # Open plan: corridor_m is the main aisle's width, room_depth_m the depth of the strip of
    # enclosed rooms, crossing_every_m about one hall per this building length.
    "open_plan": _Style(
        corridor_m=(1.8, 2.6),
        room_depth_m=(4.0, 5.5),
        room_width_m=(3.0, 7.0),
        merge_prob=0.25,
        crossing_every_m=22.0,
        aspect=(1.2, 2.0),
    ),
}
# Open plan: a floor at least this deep [m] (inside the outer walls) gets a strip of rooms.
_OPEN_ROOMS_MIN_DEPTH_M = 12.0
# Open plan: the width [m] of the openings between halls, and the depth [m] of a hall beyond
# which its partition walls get a second opening.
_OPEN_GAP_M = (3.0, 5.0)
_OPEN_SECOND_GAP_DEPTH_M = 12.0


@dataclass(frozen=True)
class _Section:
    """What stays fixed while the building's length is adjusted: sizes in cells."""

    wall: int  # inner wall thickness
    outer: int  # outer wall thickness
    outside: int  # occupied border outside the outer wall
    corridor: int
    depths: tuple[tuple[int, int], ...]  # per band: (lower row, upper row) room depth
    crossings: int  # number of crossing corridors


@dataclass(frozen=True)
class _Room:
    """A room interior [x0, x1) x [y0, y1) in cells; its door wall faces the corridor."""

    x0: int
    x1: int
    y0: int
    y1: int
    corridor_above: bool  # the corridor is on the room's high-y side (the door wall)


@dataclass(frozen=True)
class _OpenSection:
    """What stays fixed of an open-plan floor while its length is adjusted: sizes in cells."""

    wall: int  # inner wall thickness
    outer: int  # outer wall thickness
    outside: int  # occupied border outside the outer wall
    depth: int  # inside the outer walls, along y
    rooms: int  # depth of the strip of enclosed rooms; 0: none
    rooms_below: bool  # the strip is along the low-y wall (else the high-y one)
    aisle: int  # width of the main aisle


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
        raise ConfigError(f"unknown procedural map preset {name!r}; valid presets: "
                          f"{', '.join(_PRESETS)}")
    return _PRESETS[name][1]


def make_preset(name: str, seed: int | None = None,
                area_m2: float | None = None) -> OccupancyGrid:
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
        raise ConfigError(f"unknown procedural map preset {name!r}; valid presets: "
                          f"{', '.join(_PRESETS)}")
    kind, own_area_m2, fixed_seed = _PRESETS[name]
    return generate_floorplan(kind, own_area_m2 if area_m2 is None else area_m2,
                              fixed_seed if seed is None else seed)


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
    section: _Section | _OpenSection
    if kind == "open_plan":
        section, length = _draw_open_section(rng, style, area, res)
    else:
        section, length = _draw_section(rng, style, area, res)
    fallback: tuple[float, np.ndarray] | None = None
    for _ in range(_MAX_ATTEMPTS):
        if isinstance(section, _OpenSection):
            cells = _build_open(rng, style, section, length, res)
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


def _cells(length_m: float, res: float) -> int:
    return max(1, round(length_m / res))


def _draw_section(
    rng: np.random.Generator, style: _Style, area: float, res: float
) -> tuple[_Section, int]:
    """The cross-section of the building and a first guess of its inner length [cells]."""
    wall = _cells(rng.uniform(*_WALL_M), res)
    outer = max(wall, _cells(_OUTER_WALL_M, res))
    corridor = _cells(rng.uniform(*style.corridor_m), res)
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
            _cells(rng.uniform(*style.room_depth_m), res),
            _cells(rng.uniform(*style.room_depth_m), res),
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
        outside=_cells(_OUTSIDE_M, res),
        corridor=corridor,
        depths=depths,
        crossings=crossings,
    )
    return section, _cells(length_m, res)


def _build(
    rng: np.random.Generator,
    kind: str,
    style: _Style,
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
                for r0, r1 in _partition(rng, a, b, style, t, res):
                    room = _Room(r0, r1, y0, y1, corridor_above)
                    _carve_room(rng, kind, cells, room, t, res)
    return cells


def _draw_open_section(
    rng: np.random.Generator, style: _Style, area: float, res: float
) -> tuple[_OpenSection, int]:
    """The cross-section of an open-plan floor and a first guess of its inner length [cells]."""
    wall = _cells(rng.uniform(*_WALL_M), res)
    outer = max(wall, _cells(_OUTER_WALL_M, res))
    aisle = _cells(rng.uniform(*style.corridor_m), res)
    # Desk islands, columns and walls take about a quarter of an open-plan floor.
    footprint_m2 = area / 0.75
    aspect = rng.uniform(*style.aspect)
    depth_m = max(math.sqrt(footprint_m2 / aspect), 5.0)
    rooms = 0
    if depth_m >= _OPEN_ROOMS_MIN_DEPTH_M:
        rooms = _cells(rng.uniform(*style.room_depth_m), res)
    section = _OpenSection(
        wall=wall,
        outer=outer,
        outside=_cells(_OUTSIDE_M, res),
        depth=_cells(depth_m, res),
        rooms=rooms,
        rooms_below=bool(rng.random() < 0.5),
        aisle=aisle,
    )
    return section, _cells(footprint_m2 / depth_m, res)


def _build_open(
    rng: np.random.Generator, style: _Style, section: _OpenSection, length: int, res: float
) -> np.ndarray:
    """One open-plan floor with ``length`` cells between the outer walls, as int8 cells."""
    s = section
    t = s.wall
    y_in0 = s.outside + s.outer
    y_in1 = y_in0 + s.depth
    x_in0 = s.outside + s.outer
    x_in1 = x_in0 + length
    cells = np.full((y_in1 + s.outer + s.outside, x_in1 + s.outer + s.outside), OCCUPIED,
                    dtype=np.int8)
    # The hall's y range, and the strip of rooms beside it behind a wall.
    if s.rooms and s.depth - s.rooms - t >= _cells(6.0, res):
        if s.rooms_below:
            strip, hall = (y_in0, y_in0 + s.rooms), (y_in0 + s.rooms + t, y_in1)
        else:
            strip, hall = (y_in1 - s.rooms, y_in1), (y_in0, y_in1 - s.rooms - t)
    else:
        strip, hall = None, (y_in0, y_in1)
    h0, h1 = hall
    # The main aisle, through the middle third of the hall.
    aisle = min(s.aisle, max(1, (h1 - h0) // 3))
    lo = h0 + (h1 - h0) // 3
    a0 = int(rng.integers(lo, max(lo, h1 - (h1 - h0) // 3 - aisle) + 1))
    band = ((h0, a0), (a0, a0 + aisle), (a0 + aisle, h1))
    cells[h0:h1, x_in0:x_in1] = FREE

    # Halls side by side along x, partition walls between them with wide openings.
    length_m = length * res
    halls = int(np.clip(round(length_m / style.crossing_every_m), 1, 3))
    if length_m < 2 * 12.0:
        halls = 1
    weights = rng.uniform(0.8, 1.2, size=halls)
    usable = length - (halls - 1) * t
    widths = np.floor(usable * weights / weights.sum()).astype(int)
    widths[-1] += usable - int(widths.sum())
    spans = []
    x = x_in0
    for i, w in enumerate(widths):
        spans.append((x, x + int(w)))
        x += int(w)
        if i < halls - 1:
            cells[h0:h1, x : x + t] = OCCUPIED
            _open_partition(rng, cells, x, t, band, res)
            x += t
    for span in spans:
        _desk_islands(rng, cells, span, band, res)
    _columns(rng, cells, (x_in0, x_in1, h0, h1), res)

    if strip is not None:
        rooms = _partition(rng, x_in0, x_in1, style, t, res)
        # The widest room of the strip (ties: the lower x) is the core.
        core = max(range(len(rooms)), key=lambda i: (rooms[i][1] - rooms[i][0], -i))
        for i, (r0, r1) in enumerate(rooms):
            room = _Room(r0, r1, strip[0], strip[1], corridor_above=s.rooms_below)
            if i == core:
                cells[room.y0 : room.y1, room.x0 : room.x1] = FREE
                _add_doors(rng, cells, room, t, res, 1)
                _furnish_core(rng, cells, room, res)
            else:
                _carve_room(rng, "office", cells, room, t, res)
    return cells


def _open_partition(
    rng: np.random.Generator,
    cells: np.ndarray,
    x: int,
    wall: int,
    band: tuple[tuple[int, int], tuple[int, int], tuple[int, int]],
    res: float,
) -> None:
    """Openings in the partition wall at ``x`` between two halls: one 3–5 m wide over the main
    aisle, and in a deep hall a second one at a random place away from it."""
    (h0, _), (c0, c1), (_, h1) = band
    gap = _cells(rng.uniform(*_OPEN_GAP_M), res)
    mid = (c0 + c1) // 2
    g0 = max(h0, mid - gap // 2)
    cells[g0 : min(h1, g0 + gap), x : x + wall] = FREE
    if (h1 - h0) * res > _OPEN_SECOND_GAP_DEPTH_M:
        gap2 = _cells(rng.uniform(*_OPEN_GAP_M), res)
        # The larger side of the aisle.
        lo, hi = (h0, c0 - gap2) if c0 - h0 > h1 - c1 else (c1, h1 - gap2)
        if hi > lo:
            y = int(rng.integers(lo, hi + 1))
            cells[y : y + gap2, x : x + wall] = FREE


def _columns(
    rng: np.random.Generator, cells: np.ndarray, box: tuple[int, int, int, int], res: float
) -> None:
    """Square columns (0.4–0.6 m) near the nodes of a grid 6.5–8.5 m apart over the box
    (x0, x1, y0, y1) [cells]: each at the place nearest its node, within a third of the pitch,
    where the floor 1 m around it is all free (none where there is no such place)."""
    x0, x1, y0, y1 = box
    side = _cells(rng.uniform(0.4, 0.6), res)
    pitch = _cells(rng.uniform(6.5, 8.5), res)
    clear = _cells(1.0, res)
    reach = pitch // 3
    foot = side + 2 * clear
    kernel = np.ones((foot, foot), np.uint8)
    for ny in range(y0 + pitch // 2, y1, pitch):
        for nx in range(x0 + pitch // 2, x1, pitch):
            # Top-left corners (of the column with its clearance) within reach of the node.
            wy0, wx0 = max(y0, ny - reach - foot // 2), max(x0, nx - reach - foot // 2)
            window = (cells[wy0 : min(y1, ny + reach + foot), wx0 : min(x1, nx + reach + foot)]
                      == FREE).astype(np.uint8)
            if window.shape[0] < foot or window.shape[1] < foot:
                continue
            # cv2.erode with an anchor at the kernel's corner: 1 where the whole foot is free.
            fits = cv2.erode(window, kernel, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT,
                             borderValue=0)
            ys, xs = np.nonzero(fits)
            if not len(ys):
                continue
            centre_y, centre_x = wy0 + ys + foot // 2, wx0 + xs + foot // 2
            d2 = (centre_y - ny) ** 2 + (centre_x - nx) ** 2
            best = int(np.argmin(d2))
            if d2[best] > reach * reach:
                continue
            cy, cx = wy0 + int(ys[best]) + clear, wx0 + int(xs[best]) + clear
            cells[cy : cy + side, cx : cx + side] = OCCUPIED


def _furnish_core(rng: np.random.Generator, cells: np.ndarray, room: _Room, res: float) -> None:
    """The building's core: a stair well against the back wall over part of the room's width,
    and a row of toilet cubicle partitions (0.1 m walls 1.2 m apart, 1.5 m deep) beside it;
    1.5 m in front of the door wall stays free."""
    width_m = (room.x1 - room.x0) * res
    depth_m = (room.y1 - room.y0) * res
    reach_m = depth_m - 1.5
    if width_m < 3.0 or reach_m < 1.5:
        return
    stair_m = min(width_m * rng.uniform(0.45, 0.6), 4.0)
    stair_at_low_x = bool(rng.random() < 0.5)
    along = (0.0, stair_m) if stair_at_low_x else (width_m - stair_m, width_m)
    _put(cells, room, along, (0.0, min(reach_m, 3.0)), res)
    # Cubicle partitions on the rest of the back wall, 1.2 m apart.
    lo, hi = (stair_m + 1.0, width_m) if stair_at_low_x else (0.0, width_m - stair_m - 1.0)
    x = lo + 1.2
    while x < hi - 0.2:
        _put(cells, room, (x, x + 0.1), (0.0, min(reach_m, 1.5)), res)
        x += 1.2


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
            _furnish_lobby(rng, cells, (a, b), band, res)
        else:
            _desk_islands(rng, cells, (a, b), band, res)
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
    n = min(x1 - x0, _cells(rng.uniform(*length_m), res))
    # A sliver too narrow for a room would be left over: take it too.
    if (x1 - x0) - n < _cells(4.0, res):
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


def _partition(
    rng: np.random.Generator, x0: int, x1: int, style: _Style, wall: int, res: float
) -> list[tuple[int, int]]:
    """Cut [x0, x1) into rooms of the style's widths with walls between; some neighbours are
    joined into larger rooms."""
    w_min = _cells(style.room_width_m[0], res)
    w_max = _cells(style.room_width_m[1], res)
    widths = []
    remaining = x1 - x0
    while True:
        if remaining <= w_max or remaining - wall < 2 * w_min:
            widths.append(remaining)
            break
        w = int(rng.integers(w_min, min(w_max, remaining - wall - w_min) + 1))
        widths.append(w)
        remaining -= w + wall
    rooms = []
    x = x0
    for w in widths:
        rooms.append((x, x + w))
        x += w + wall
    merged: list[tuple[int, int]] = []
    for room in rooms:
        if merged and merged[-1][1] - merged[-1][0] <= w_max and rng.random() < style.merge_prob:
            merged[-1] = (merged[-1][0], room[1])
        else:
            merged.append(room)
    return merged


def _carve_room(
    rng: np.random.Generator, kind: str, cells: np.ndarray, room: _Room, wall: int, res: float
) -> None:
    width_m = (room.x1 - room.x0) * res
    if width_m < 1.5:
        # Too narrow for a door and a robot: left solid (a shaft).
        return
    cells[room.y0 : room.y1, room.x0 : room.x1] = FREE
    _add_doors(rng, cells, room, wall, res, 1 if width_m < 8.0 else 2)
    if kind == "hospital":
        if width_m >= 3.2 and rng.random() < 0.75:
            _furnish_ward(cells, room, res)
        else:
            _furnish_treatment(rng, cells, room, res)
    elif width_m >= 6.0:
        _meeting_table(cells, room, res)
    elif rng.random() < 0.6:
        _office_desk(rng, cells, room, res)


def _add_doors(
    rng: np.random.Generator, cells: np.ndarray, room: _Room, wall: int, res: float, count: int
) -> None:
    """Open ``count`` doors in the room's corridor wall, one in each equal part of its width."""
    margin = _cells(0.15, res)
    if room.corridor_above:
        r0, r1 = room.y1, room.y1 + wall
    else:
        r0, r1 = room.y0 - wall, room.y0
    part = (room.x1 - room.x0) / count
    for i in range(count):
        lo = room.x0 + round(i * part)
        hi = room.x0 + round((i + 1) * part)
        door = _cells(rng.uniform(*_DOOR_M), res)
        start = int(rng.integers(lo + margin, max(lo + margin, hi - door - margin) + 1))
        cells[r0:r1, start : min(start + door, room.x1)] = FREE


def _put(
    cells: np.ndarray,
    room: _Room,
    along_m: tuple[float, float],
    depth_m: tuple[float, float],
    res: float,
) -> None:
    """Mark an obstacle in room coordinates: ``along_m`` from the room's low-x wall and
    ``depth_m`` from its back wall (the wall opposite the door) [m]."""
    a0 = room.x0 + round(along_m[0] / res)
    a1 = room.x0 + round(along_m[1] / res)
    d0 = round(depth_m[0] / res)
    d1 = round(depth_m[1] / res)
    if room.corridor_above:
        r0, r1 = room.y0 + d0, room.y0 + d1
    else:
        r0, r1 = room.y1 - d1, room.y1 - d0
    cells[max(r0, room.y0) : min(r1, room.y1), max(a0, room.x0) : min(a1, room.x1)] = OCCUPIED


def _furnish_ward(cells: np.ndarray, room: _Room, res: float) -> None:
    """Beds (0.9 x 2.0 m) head to the back wall, each with a bedside cabinet; the gaps between
    them stay at least 1.1 m, wide enough to walk through."""
    width_m = (room.x1 - room.x0) * res
    beds = int(np.clip(width_m // 2.5, 1, 6))
    pitch = width_m / beds
    for i in range(beds):
        centre = (i + 0.5) * pitch
        _put(cells, room, (centre - 0.45, centre + 0.45), (0.0, 2.0), res)
        _put(cells, room, (centre + 0.45, centre + 0.9), (0.0, 0.45), res)


def _furnish_treatment(
    rng: np.random.Generator, cells: np.ndarray, room: _Room, res: float
) -> None:
    """A treatment or staff room: a table against the back wall and a cabinet row along one
    side wall."""
    width_m = (room.x1 - room.x0) * res
    depth_m = (room.y1 - room.y0) * res
    table_m = min(1.6, width_m - 2.0)
    if table_m >= 0.8:
        mid = width_m / 2.0
        _put(cells, room, (mid - table_m / 2, mid + table_m / 2), (0.0, 0.8), res)
    if width_m >= 3.0 and depth_m >= 4.0:
        length_m = rng.uniform(1.2, min(2.4, depth_m - 2.5))
        along = (0.0, 0.6) if rng.random() < 0.5 else (width_m - 0.6, width_m)
        _put(cells, room, along, (0.0, length_m), res)


def _office_desk(rng: np.random.Generator, cells: np.ndarray, room: _Room, res: float) -> None:
    """A desk (1.4–1.6 x 0.7 m) in a back corner of an office."""
    width_m = (room.x1 - room.x0) * res
    desk_m = rng.uniform(1.4, 1.6)
    if width_m - desk_m < 1.2:
        return
    along = (0.0, desk_m) if rng.random() < 0.5 else (width_m - desk_m, width_m)
    _put(cells, room, along, (0.0, 0.7), res)


def _meeting_table(cells: np.ndarray, room: _Room, res: float) -> None:
    """A meeting table in the middle of a large room, 1.3 m from every wall or more."""
    width_m = (room.x1 - room.x0) * res
    depth_m = (room.y1 - room.y0) * res
    length_m = min(width_m - 2.6, 5.0)
    if length_m < 1.6 or depth_m < 3.8:
        return
    mid_a, mid_d = width_m / 2.0, depth_m / 2.0
    _put(cells, room, (mid_a - length_m / 2, mid_a + length_m / 2), (mid_d - 0.6, mid_d + 0.6), res)


def _island_grid(
    cells: np.ndarray,
    box: tuple[int, int, int, int],
    block_m: tuple[float, float],
    aisle_m: float,
    res: float,
) -> None:
    """Fill a box (x0, x1, y0, y1) [cells] with a centred grid of obstacles of ``block_m``
    (along x, along y) [m], ``aisle_m`` [m] apart."""
    x0, x1, y0, y1 = box
    bw, bh = _cells(block_m[0], res), _cells(block_m[1], res)
    gap = _cells(aisle_m, res)
    nx = (x1 - x0 + gap) // (bw + gap)
    ny = (y1 - y0 + gap) // (bh + gap)
    if nx < 1 or ny < 1:
        return
    ox = x0 + ((x1 - x0) - (nx * bw + (nx - 1) * gap)) // 2
    oy = y0 + ((y1 - y0) - (ny * bh + (ny - 1) * gap)) // 2
    for i in range(nx):
        for j in range(ny):
            cx = ox + i * (bw + gap)
            cy = oy + j * (bh + gap)
            cells[cy : cy + bh, cx : cx + bw] = OCCUPIED


def _hall_zones(
    span: tuple[int, int],
    band: tuple[tuple[int, int], tuple[int, int], tuple[int, int]],
    res: float,
) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int]]:
    """The boxes (x0, x1, y0, y1) [cells] below and above the corridor that runs through a
    hall, kept 1.2 m from the walls and 0.8 m from the corridor, where furniture may stand."""
    a, b = span
    (ya0, _), (yc0, yc1), (_, yb1) = band
    wall_gap = _cells(1.2, res)
    corridor_gap = _cells(0.8, res)
    lower = (a + wall_gap, b - wall_gap, ya0 + wall_gap, yc0 - corridor_gap)
    upper = (a + wall_gap, b - wall_gap, yc1 + corridor_gap, yb1 - wall_gap)
    return lower, upper


def _desk_islands(
    rng: np.random.Generator,
    cells: np.ndarray,
    span: tuple[int, int],
    band: tuple[tuple[int, int], tuple[int, int], tuple[int, int]],
    res: float,
) -> None:
    """Open plan: islands of four to six desks (2.4–3.6 x 1.4 m), aisles of 1.3–1.6 m."""
    block = (rng.uniform(2.4, 3.6), 1.4)
    aisle_m = rng.uniform(1.3, 1.6)
    for box in _hall_zones(span, band, res):
        _island_grid(cells, box, block, aisle_m, res)


def _furnish_lobby(
    rng: np.random.Generator,
    cells: np.ndarray,
    span: tuple[int, int],
    band: tuple[tuple[int, int], tuple[int, int], tuple[int, int]],
    res: float,
) -> None:
    """Rows of benches (2–3 x 0.5 m) on one side of the corridor through the lobby, a
    reception desk (2.5–3.5 x 0.8 m) on the other."""
    benches, desk = _hall_zones(span, band, res)
    if rng.random() < 0.5:
        benches, desk = desk, benches
    _island_grid(cells, benches, (rng.uniform(2.0, 3.0), 0.5), 1.4, res)
    _island_grid(cells, desk, (rng.uniform(2.5, 3.5), 0.8), 100.0, res)


def _is_connected(cells: np.ndarray, res: float) -> bool:
    """Whether the free space is one connected region for every robot radius checked."""
    grid = OccupancyGrid(cells, res)
    for radius_m in _CHECK_RADII_M:
        mask = center_free_mask(grid, radius_m).astype(np.uint8)
        count, _ = cv2.connectedComponents(mask, connectivity=8)
        if count != 2:
            return False
    return True
