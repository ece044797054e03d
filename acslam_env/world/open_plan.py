"""Seeded procedural open-plan floors (the ``open_plan`` kind of
:func:`acslam_env.world.floorplan.generate_floorplan`), drawn as int8 cells.

An open-plan floor is one large hall, or two or three halls side by side along x joined by wide
openings (3–5 m, one over the main aisle and, in a deep hall, another), with a main aisle
1.8–2.6 m wide running along x through every hall, islands of desks on both sides of it (the
office's open-plan areas), and square columns (0.4–0.6 m, 6.5–8.5 m apart) wherever 1 m of floor
stays clear around them. A floor deeper than 12 m has a strip of small enclosed rooms 4–5.5 m
deep along one long wall: meeting rooms with a table, offices, and a core (a stair well and a row
of toilet cubicles), each with a door onto the hall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from acslam_env.world.building import (
    OUTER_WALL_M,
    OUTSIDE_M,
    WALL_M,
    Room,
    Style,
    add_doors,
    carve_room,
    desk_islands,
    furnish_core,
    partition,
    to_cells,
)
from acslam_env.world.grid import FREE, OCCUPIED

# Open plan: a floor at least this deep [m] (inside the outer walls) gets a strip of rooms.
_OPEN_ROOMS_MIN_DEPTH_M = 12.0
# Open plan: the width [m] of the openings between halls, and the depth [m] of a hall beyond
# which its partition walls get a second opening.
_OPEN_GAP_M = (3.0, 5.0)
_OPEN_SECOND_GAP_DEPTH_M = 12.0
# The open-plan floor's sizes: corridor_m is the main aisle's width, room_depth_m the depth
# of the strip of enclosed rooms, crossing_every_m about one hall per this building length.
OPEN_PLAN_STYLE = Style(
    corridor_m=(1.8, 2.6),
    room_depth_m=(4.0, 5.5),
    room_width_m=(3.0, 7.0),
    merge_prob=0.25,
    crossing_every_m=22.0,
    aspect=(1.2, 2.0),
)


@dataclass(frozen=True)
class OpenSection:
    """What stays fixed of an open-plan floor while its length is adjusted: sizes in cells."""

    wall: int  # inner wall thickness
    outer: int  # outer wall thickness
    outside: int  # occupied border outside the outer wall
    depth: int  # inside the outer walls, along y
    rooms: int  # depth of the strip of enclosed rooms; 0: none
    rooms_below: bool  # the strip is along the low-y wall (else the high-y one)
    aisle: int  # width of the main aisle


def draw_open_section(
    rng: np.random.Generator, style: Style, area: float, res: float
) -> tuple[OpenSection, int]:
    """The cross-section of an open-plan floor and a first guess of its inner length [cells]."""
    wall = to_cells(rng.uniform(*WALL_M), res)
    outer = max(wall, to_cells(OUTER_WALL_M, res))
    aisle = to_cells(rng.uniform(*style.corridor_m), res)
    # Desk islands, columns and walls take about a quarter of an open-plan floor.
    footprint_m2 = area / 0.75
    aspect = rng.uniform(*style.aspect)
    depth_m = max(math.sqrt(footprint_m2 / aspect), 5.0)
    rooms = 0
    if depth_m >= _OPEN_ROOMS_MIN_DEPTH_M:
        rooms = to_cells(rng.uniform(*style.room_depth_m), res)
    section = OpenSection(
        wall=wall,
        outer=outer,
        outside=to_cells(OUTSIDE_M, res),
        depth=to_cells(depth_m, res),
        rooms=rooms,
        rooms_below=bool(rng.random() < 0.5),
        aisle=aisle,
    )
    return section, to_cells(footprint_m2 / depth_m, res)


def build_open_plan(
    rng: np.random.Generator, style: Style, section: OpenSection, length: int, res: float
) -> np.ndarray:
    """One open-plan floor with ``length`` cells between the outer walls, as int8 cells."""
    s = section
    t = s.wall
    y_in0 = s.outside + s.outer
    y_in1 = y_in0 + s.depth
    x_in0 = s.outside + s.outer
    x_in1 = x_in0 + length
    cells = np.full(
        (y_in1 + s.outer + s.outside, x_in1 + s.outer + s.outside), OCCUPIED, dtype=np.int8
    )
    # The hall's y range, and the strip of rooms beside it behind a wall.
    if s.rooms and s.depth - s.rooms - t >= to_cells(6.0, res):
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
        desk_islands(rng, cells, span, band, res)
    _columns(rng, cells, (x_in0, x_in1, h0, h1), res)

    if strip is not None:
        rooms = partition(rng, x_in0, x_in1, style, t, res)
        # The widest room of the strip (ties: the lower x) is the core.
        core = max(range(len(rooms)), key=lambda i: (rooms[i][1] - rooms[i][0], -i))
        for i, (r0, r1) in enumerate(rooms):
            room = Room(r0, r1, strip[0], strip[1], corridor_above=s.rooms_below)
            if i == core:
                cells[room.y0 : room.y1, room.x0 : room.x1] = FREE
                add_doors(rng, cells, room, t, res, 1)
                furnish_core(rng, cells, room, res)
            else:
                carve_room(rng, "office", cells, room, t, res)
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
    gap = to_cells(rng.uniform(*_OPEN_GAP_M), res)
    mid = (c0 + c1) // 2
    g0 = max(h0, mid - gap // 2)
    cells[g0 : min(h1, g0 + gap), x : x + wall] = FREE
    if (h1 - h0) * res > _OPEN_SECOND_GAP_DEPTH_M:
        gap2 = to_cells(rng.uniform(*_OPEN_GAP_M), res)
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
    side = to_cells(rng.uniform(0.4, 0.6), res)
    pitch = to_cells(rng.uniform(6.5, 8.5), res)
    clear = to_cells(1.0, res)
    reach = pitch // 3
    foot = side + 2 * clear
    kernel = np.ones((foot, foot), np.uint8)
    for ny in range(y0 + pitch // 2, y1, pitch):
        for nx in range(x0 + pitch // 2, x1, pitch):
            # Top-left corners (of the column with its clearance) within reach of the node.
            wy0, wx0 = max(y0, ny - reach - foot // 2), max(x0, nx - reach - foot // 2)
            window = (
                cells[wy0 : min(y1, ny + reach + foot), wx0 : min(x1, nx + reach + foot)] == FREE
            ).astype(np.uint8)
            if window.shape[0] < foot or window.shape[1] < foot:
                continue
            # cv2.erode with an anchor at the kernel's corner: 1 where the whole foot is free.
            fits = cv2.erode(
                window, kernel, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0
            )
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
