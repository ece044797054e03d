"""The occupancy grid type and the one world <-> cell conversion used everywhere.

Conventions (as ROS ``nav_msgs/OccupancyGrid``):

- ``cells[row, col]``: row = y, column = x; row 0 is the *lowest* y, so the origin is the
  lower-left corner of cell (0, 0). (An image file has row 0 at the top: the loader flips it.)
- Cell values: ``FREE`` (0), ``OCCUPIED`` (100), ``UNKNOWN`` (-1), as int8.
- ``origin_xy_m``: world coordinates [m] of the lower-left corner of cell (0, 0); the grid is
  axis-aligned with its frame (no rotation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FREE = np.int8(0)
OCCUPIED = np.int8(100)
UNKNOWN = np.int8(-1)


@dataclass(frozen=True)
class OccupancyGrid:
    """A 2-D grid of FREE / OCCUPIED / UNKNOWN cells with its resolution and origin.

    Attributes:
        cells: int8 array (H, W), values FREE, OCCUPIED or UNKNOWN.
        resolution_m: side of one square cell [m].
        origin_xy_m: world (x, y) [m] of the lower-left corner of cell (0, 0).
    """

    cells: np.ndarray
    resolution_m: float
    origin_xy_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.cells.ndim != 2 or self.cells.dtype != np.int8:
            raise ValueError(
                f"OccupancyGrid.cells must be a 2-D int8 array, got {self.cells.dtype} "
                f"with shape {self.cells.shape}"
            )
        if not self.resolution_m > 0:
            raise ValueError(f"OccupancyGrid.resolution_m must be > 0, got {self.resolution_m}")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (cells along y, cells along x)."""
        return self.cells.shape  # type: ignore[return-value]  # 2-D, checked at construction

    @property
    def size_m(self) -> tuple[float, float]:
        """(width along x, height along y) [m]."""
        return self.cells.shape[1] * self.resolution_m, self.cells.shape[0] * self.resolution_m

    @property
    def cell_area_m2(self) -> float:
        return self.resolution_m**2

    def free_mask(self) -> np.ndarray:
        return self.cells == FREE

    def occupied_mask(self) -> np.ndarray:
        return self.cells == OCCUPIED

    def unknown_mask(self) -> np.ndarray:
        return self.cells == UNKNOWN

    def free_area_m2(self) -> float:
        return float(np.count_nonzero(self.cells == FREE)) * self.cell_area_m2

    def world_to_cell(self, xy_m: np.ndarray) -> np.ndarray:
        """World points (..., 2) [m] -> integer cells (..., 2) as (row, col); may lie outside."""
        return world_to_cell(xy_m, self.resolution_m, self.origin_xy_m)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """Cells (..., 2) as (row, col) -> world (x, y) [m] of the cell centres."""
        return cell_to_world(rc, self.resolution_m, self.origin_xy_m)

    def contains(self, rc: np.ndarray) -> np.ndarray:
        """Whether cells (..., 2) as (row, col) lie inside the grid."""
        rc = np.asarray(rc)
        return (
            (rc[..., 0] >= 0)
            & (rc[..., 0] < self.cells.shape[0])
            & (rc[..., 1] >= 0)
            & (rc[..., 1] < self.cells.shape[1])
        )


def world_to_cell(
    xy_m: np.ndarray, resolution_m: float, origin_xy_m: tuple[float, float]
) -> np.ndarray:
    """World points (..., 2) [m] -> cells (..., 2) as int64 (row, col), by flooring."""
    xy = np.asarray(xy_m, dtype=np.float64)
    col = np.floor((xy[..., 0] - origin_xy_m[0]) / resolution_m)
    row = np.floor((xy[..., 1] - origin_xy_m[1]) / resolution_m)
    return np.stack([row, col], axis=-1).astype(np.int64)


def cell_to_world(
    rc: np.ndarray, resolution_m: float, origin_xy_m: tuple[float, float]
) -> np.ndarray:
    """Cells (..., 2) as (row, col) -> world (x, y) [m] of the cell centres."""
    rc = np.asarray(rc, dtype=np.float64)
    x = origin_xy_m[0] + (rc[..., 1] + 0.5) * resolution_m
    y = origin_xy_m[1] + (rc[..., 0] + 0.5) * resolution_m
    return np.stack([x, y], axis=-1)


RADIUS_EPS_CELLS = 1e-4
"""Tolerance [cells] on a radius in cells, so a cell at exactly the radius counts despite the
rounding of ``radius_m / resolution_m`` (the cost map's inflation and what mirrors it)."""


def disc_offsets(
    radius: float,
    *,
    cell_size: float = 1.0,
    squared_slack: float = 0.0,
    strict: bool = False,
    to_square: bool = False,
    float32: bool = False,
) -> np.ndarray:
    """(D, 2) int64 (row, col) offsets, in row-major order, of the cells within ``radius`` of a
    cell: the one definition of "the cells within a radius", with its rule as parameters.

    A cell at offset (dr, dc) is within when its distance d from the centre of the cell at
    (0, 0) (to its centre; with ``to_square`` to the nearest point of its square) satisfies

    - ``(d * cell_size)² <= radius² + squared_slack`` in float64 (``<`` with ``strict``), or
    - with ``float32``: ``float32(d * cell_size) <= float32(radius)`` (``<`` with ``strict``;
      ``squared_slack`` must be 0), the float32 distances of the cost map's inflation
      (:func:`acslam_env.planning.costmap.traversal_cost`).

    Args:
        radius: the radius, in the unit of ``cell_size`` (cells by default), >= 0.
        cell_size: the side of a cell in that unit (the resolution [m] for a radius in metres).
        squared_slack: added to ``radius²`` (a negative one keeps out the cells a disc only
            grazes), in the squared unit.
        strict: a strict inequality.
        to_square: measure to the nearest point of each cell's square, not to its centre.
        float32: compare float32 distances, not float64 squares.
    """
    if float32 and squared_slack:
        raise ValueError("squared_slack must be 0 with float32 distances")
    reach = np.sqrt(max(radius**2 + squared_slack, 0.0)) / cell_size
    g = int(np.ceil(reach)) + (2 if to_square else 1)  # the disc lies inside this box
    d = np.arange(-g, g + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    if to_square:
        gap = np.maximum(np.abs(d.astype(np.float64)) - 0.5, 0.0)
        gap_r, gap_c = np.meshgrid(gap, gap, indexing="ij")
        sq_cells = gap_r**2 + gap_c**2
    else:
        sq_cells = dr**2 + dc**2
    if float32:
        lhs = (np.sqrt(sq_cells.astype(np.float64)) * cell_size).astype(np.float32)
        rhs = np.float32(radius)
    else:
        lhs = sq_cells * cell_size**2
        rhs = radius**2 + squared_slack
    keep = lhs < rhs if strict else lhs <= rhs
    return np.stack([dr[keep], dc[keep]], axis=1).astype(np.int64)
