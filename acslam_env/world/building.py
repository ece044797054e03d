"""The parts both procedural floor-plan generators build with (:mod:`acslam_env.world.floorplan`,
:mod:`acslam_env.world.open_plan`): the size ranges of a kind of building, wall thicknesses, rooms
cut from a row and opened onto their corridor by doors, and their furniture (desks, meeting
tables, hospital beds and cabinets, desk islands, lobby benches, a stair and toilet core).

Sizes are drawn in metres and drawn onto the grid in cells (``to_cells``); a room's back wall is
the wall opposite its door.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acslam_env.world.grid import FREE, OCCUPIED

# Widths [m] of a door, and thicknesses [m] of the inner and the outer walls.
_DOOR_M = (0.9, 1.2)
WALL_M = (0.10, 0.15)
OUTER_WALL_M = 0.15
# Occupied border around the outer wall [m]: the ground outside the building.
OUTSIDE_M = 0.5


@dataclass(frozen=True)
class Style:
    """The size ranges [m] of one kind of building."""

    corridor_m: tuple[float, float]
    room_depth_m: tuple[float, float]
    room_width_m: tuple[float, float]
    merge_prob: float  # chance that a room joins its neighbour into one larger room
    crossing_every_m: float  # about one crossing corridor per this building length
    aspect: tuple[float, float]  # building length / depth


@dataclass(frozen=True)
class Room:
    """A room interior [x0, x1) x [y0, y1) in cells; its door wall faces the corridor."""

    x0: int
    x1: int
    y0: int
    y1: int
    corridor_above: bool  # the corridor is on the room's high-y side (the door wall)


def to_cells(length_m: float, res: float) -> int:
    """A length [m] in whole cells of side ``res`` [m] (rounded, at least one)."""
    return max(1, round(length_m / res))


def partition(
    rng: np.random.Generator, x0: int, x1: int, style: Style, wall: int, res: float
) -> list[tuple[int, int]]:
    """Cut [x0, x1) into rooms of the style's widths with walls between; some neighbours are
    joined into larger rooms."""
    w_min = to_cells(style.room_width_m[0], res)
    w_max = to_cells(style.room_width_m[1], res)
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


def carve_room(
    rng: np.random.Generator, kind: str, cells: np.ndarray, room: Room, wall: int, res: float
) -> None:
    width_m = (room.x1 - room.x0) * res
    if width_m < 1.5:
        # Too narrow for a door and a robot: left solid (a shaft).
        return
    cells[room.y0 : room.y1, room.x0 : room.x1] = FREE
    add_doors(rng, cells, room, wall, res, 1 if width_m < 8.0 else 2)
    if kind == "hospital":
        if width_m >= 3.2 and rng.random() < 0.75:
            _furnish_ward(cells, room, res)
        else:
            _furnish_treatment(rng, cells, room, res)
    elif width_m >= 6.0:
        _meeting_table(cells, room, res)
    elif rng.random() < 0.6:
        _office_desk(rng, cells, room, res)


def add_doors(
    rng: np.random.Generator, cells: np.ndarray, room: Room, wall: int, res: float, count: int
) -> None:
    """Open ``count`` doors in the room's corridor wall, one in each equal part of its width."""
    margin = to_cells(0.15, res)
    if room.corridor_above:
        r0, r1 = room.y1, room.y1 + wall
    else:
        r0, r1 = room.y0 - wall, room.y0
    part = (room.x1 - room.x0) / count
    for i in range(count):
        lo = room.x0 + round(i * part)
        hi = room.x0 + round((i + 1) * part)
        door = to_cells(rng.uniform(*_DOOR_M), res)
        start = int(rng.integers(lo + margin, max(lo + margin, hi - door - margin) + 1))
        cells[r0:r1, start : min(start + door, room.x1)] = FREE


def _put(
    cells: np.ndarray,
    room: Room,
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


def _furnish_ward(cells: np.ndarray, room: Room, res: float) -> None:
    """Beds (0.9 x 2.0 m) head to the back wall, each with a bedside cabinet; the gaps between
    them stay at least 1.1 m, wide enough to walk through."""
    width_m = (room.x1 - room.x0) * res
    beds = int(np.clip(width_m // 2.5, 1, 6))
    pitch = width_m / beds
    for i in range(beds):
        centre = (i + 0.5) * pitch
        _put(cells, room, (centre - 0.45, centre + 0.45), (0.0, 2.0), res)
        _put(cells, room, (centre + 0.45, centre + 0.9), (0.0, 0.45), res)


def _furnish_treatment(rng: np.random.Generator, cells: np.ndarray, room: Room, res: float) -> None:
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


def _office_desk(rng: np.random.Generator, cells: np.ndarray, room: Room, res: float) -> None:
    """A desk (1.4–1.6 x 0.7 m) in a back corner of an office."""
    width_m = (room.x1 - room.x0) * res
    desk_m = rng.uniform(1.4, 1.6)
    if width_m - desk_m < 1.2:
        return
    along = (0.0, desk_m) if rng.random() < 0.5 else (width_m - desk_m, width_m)
    _put(cells, room, along, (0.0, 0.7), res)


def _meeting_table(cells: np.ndarray, room: Room, res: float) -> None:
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
    bw, bh = to_cells(block_m[0], res), to_cells(block_m[1], res)
    gap = to_cells(aisle_m, res)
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
    wall_gap = to_cells(1.2, res)
    corridor_gap = to_cells(0.8, res)
    lower = (a + wall_gap, b - wall_gap, ya0 + wall_gap, yc0 - corridor_gap)
    upper = (a + wall_gap, b - wall_gap, yc1 + corridor_gap, yb1 - wall_gap)
    return lower, upper


def desk_islands(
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


def furnish_lobby(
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


def furnish_core(rng: np.random.Generator, cells: np.ndarray, room: Room, res: float) -> None:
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
