"""Log-odds occupancy mapping (Moravec & Elfes 1985; Thrun, Burgard & Fox, *Probabilistic
Robotics*, ch. 9, inverse sensor model).

Each beam lowers the log-odds of the cells it crosses (free) and raises the cell it ends in
(occupied) when it hit something. Beams are traversed exactly (Amanatides & Woo, the cell walk
of :mod:`acslam_env.world.raycast`), so one scan touches only the cells under it: the cost of an
update does not grow with the map.

Log-odds are kept as integers in units of ``LOGODDS_UNIT`` (``evidence``) and are not clamped,
so the map is exactly the sum of its scans: a scan can be taken out again (``sign=-1``) and
put back at a corrected pose, which is how a pose-graph correction moves only the keyframes
that moved (``LogOddsMap.move_scans``), or rebuilds the map from its scans when most moved.

What is derived from the map is updated on the cells that changed: the map keeps the box of
cells each scan touched, for every reader that watches it (``LogOddsMap.watch``,
``ChangedBox``), and its own classification (``LogOddsMap.cells``) is re-classified there only.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from acslam_env.geometry import wrap_angle
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from acslam_env.world.raycast import next_cell, start_walk, t_exit

LOGODDS_UNIT = 0.05  # log-odds of one unit of ``evidence``
HIT = 17  # 0.85 ≈ log(0.7 / 0.3): a hit [units]
PASS = -8  # -0.4 ≈ log(0.4 / 0.6): a pass-through [units]
OCC_ABOVE = 10  # evidence above: OCCUPIED (log-odds > 0.5, p > 0.62)
FREE_BELOW = -4  # evidence below: FREE (log-odds < -0.2, p < 0.45); one pass-through suffices
L_OCC, L_FREE = HIT * LOGODDS_UNIT, PASS * LOGODDS_UNIT
OCC_THRESHOLD, FREE_THRESHOLD = OCC_ABOVE * LOGODDS_UNIT, FREE_BELOW * LOGODDS_UNIT


@njit(cache=True)
def _integrate(evidence, resolution_m, origin_x, origin_y, pose, angles, ranges, hits, bbox, sign):
    rows, cols = evidence.shape
    hit, miss = sign * HIT, sign * PASS
    px = (pose[0] - origin_x) / resolution_m
    py = (pose[1] - origin_y) / resolution_m
    for b in range(angles.shape[0]):
        theta = pose[2] + angles[b]
        # A hit is pushed half a cell past the measured surface so that it lands in the wall
        # cell that stopped the beam rather than in the free cell in front of it.
        t_end = ranges[b] / resolution_m + (0.5 if hits[b] else 0.0)
        walk = start_walk(px, py, np.cos(theta), np.sin(theta))
        # The walk is monotone in x and in y, so the cells it visits on the map form one run,
        # and the first and last of them bound it: the seen box grows once per beam.
        first_x, first_y, last_x, last_y = -1, -1, -1, -1
        while True:
            cx, cy = walk.x, walk.y
            last = t_exit(walk) >= t_end
            if 0 <= cx < cols and 0 <= cy < rows:
                evidence[cy, cx] += hit if last and hits[b] else miss
                if first_x < 0:
                    first_x, first_y = cx, cy
                last_x, last_y = cx, cy
            if last:
                break
            walk, _ = next_cell(walk)
        if first_x >= 0:  # bbox: (row0, col0, row1, col1), half-open
            bbox[0] = min(bbox[0], min(first_y, last_y))
            bbox[1] = min(bbox[1], min(first_x, last_x))
            bbox[2] = max(bbox[2], max(first_y, last_y) + 1)
            bbox[3] = max(bbox[3], max(first_x, last_x) + 1)


def classify(evidence: np.ndarray) -> np.ndarray:
    """Evidence (H, W) [``LOGODDS_UNIT``] -> int8 cells FREE / OCCUPIED / UNKNOWN."""
    cells = np.full(evidence.shape, UNKNOWN, dtype=np.int8)
    cells[evidence < FREE_BELOW] = FREE
    cells[evidence > OCC_ABOVE] = OCCUPIED
    return cells


Box = tuple[int, int, int, int]  # (row0, col0, row1, col1) of a map's cells, half-open


class ChangedBox:
    """The box around the cells of one map whose evidence changed since its reader last took it.

    Made by ``LogOddsMap.watch``; the map widens it at every scan that goes in or out. A reader
    that takes it (``take``) learns where to update what it derived from the map, exactly: no
    cell outside the box changed.
    """

    def __init__(self, shape: tuple[int, int], version: int) -> None:
        self._shape = shape
        self._box = [0, 0, shape[0], shape[1]]  # a new reader has read nothing: the whole map
        self._version = version  # the map version the box accounts for

    def widen(self, box: Box, from_version: int, to_version: int) -> None:
        """Add the cells of ``box``, changed from map version ``from_version`` to ``to_version``
        (a gap in the versions, a change the map did not report, makes it the whole map)."""
        if self._version != from_version:
            box = (0, 0, *self._shape)
        b = self._box
        b[0], b[1] = min(b[0], box[0]), min(b[1], box[1])
        b[2], b[3] = max(b[2], box[2]), max(b[3], box[3])
        self._version = to_version

    def take(self, version: int) -> Box | None:
        """The box up to map version ``version`` (None: no cell changed), and start afresh."""
        r0, c0, r1, c1 = self._box if self._version == version else (0, 0, *self._shape)
        box = (int(r0), int(c0), int(r1), int(c1))
        self._box = [self._shape[0], self._shape[1], 0, 0]
        self._version = version
        return box if box[0] < box[2] and box[1] < box[3] else None


class LogOddsMap:
    """One robot's occupancy map in its own frame, as log-odds, with the box of cells it has seen.

    Attributes:
        evidence: int32 (H, W), log-odds in units of ``LOGODDS_UNIT``, 0 = unknown.
        resolution_m: cell size [m].
        origin_xy_m: lower-left corner of cell (0, 0) in the robot's frame [m].
        seen_box: (row0, col0, row1, col1), half-open box around every cell a scan touched;
            row1 <= row0 while nothing has been seen.
        version: how many scans went in or out: what is derived from the map (its
            frontiers, say) is still valid while this has not changed. The evidence changes
            through ``integrate`` and ``move_scans``; a change made outside them must bump
            ``version`` (the readers' ``ChangedBox``, and ``cells``, then start again from the
            whole map).
    """

    def __init__(
        self, shape: tuple[int, int], resolution_m: float, origin_xy_m: tuple[float, float]
    ) -> None:
        self.evidence = np.zeros(shape, dtype=np.int32)
        self.resolution_m = float(resolution_m)
        self.origin_xy_m = (float(origin_xy_m[0]), float(origin_xy_m[1]))
        self.seen_box = np.array([shape[0], shape[1], 0, 0], dtype=np.int64)
        self.version = 0
        self._watchers: list[ChangedBox] = []
        self._cells = np.full(shape, UNKNOWN, dtype=np.int8)  # classify(evidence), kept current
        self._cells_changed = self.watch()
        self._cells_changed.take(self.version)  # no evidence yet: every cell is UNKNOWN

    def watch(self) -> ChangedBox:
        """A new reader's box of changed cells: the whole map at first, then widened by every
        scan that goes in or out (the map holds it as long as it lives)."""
        watcher = ChangedBox(self.evidence.shape, self.version)
        self._watchers.append(watcher)
        return watcher

    def _changed(self, box: Box, from_version: int) -> None:
        for watcher in self._watchers:
            watcher.widen(box, from_version, self.version)

    @property
    def cells(self) -> np.ndarray:
        """int8 (H, W) ``classify(evidence)``, re-classified only where cells changed since the
        last read (the map's own array: read only)."""
        box = self._cells_changed.take(self.version)
        if box is not None:
            r0, c0, r1, c1 = box
            self._cells[r0:r1, c0:c1] = classify(self.evidence[r0:r1, c0:c1])
        return self._cells

    @property
    def logodds(self) -> np.ndarray:
        """float32 (H, W) log-odds (a new array)."""
        return self.evidence.astype(np.float32) * np.float32(LOGODDS_UNIT)

    def integrate(
        self,
        pose: np.ndarray,
        angles_rad: np.ndarray,
        ranges_m: np.ndarray,
        hits: np.ndarray,
        sign: int = 1,
    ) -> None:
        """Fuse one scan taken at ``pose`` (x, y, yaw) in this map's frame; ``sign=-1`` takes
        out a scan fused before at that pose, exactly."""
        rows, cols = self.evidence.shape
        touched = np.array([rows, cols, 0, 0], dtype=np.int64)
        _integrate(
            self.evidence,
            self.resolution_m,
            self.origin_xy_m[0],
            self.origin_xy_m[1],
            np.asarray(pose, dtype=np.float64),
            np.asarray(angles_rad, dtype=np.float64),
            np.asarray(ranges_m, dtype=np.float64),
            np.asarray(hits, dtype=np.bool_),
            touched,
            np.int32(sign),
        )
        self.version += 1
        r0, c0, r1, c1 = (int(v) for v in touched)
        if r0 < r1:
            seen = self.seen_box
            seen[0], seen[1] = min(seen[0], r0), min(seen[1], c0)
            seen[2], seen[3] = max(seen[2], r1), max(seen[3], c1)
        self._changed((r0, c0, r1, c1), self.version - 1)

    def move_scans(
        self,
        angles_rad: np.ndarray,
        scans: list[tuple[np.ndarray, np.ndarray]],
        old_poses: np.ndarray,
        new_poses: np.ndarray,
        tolerance_m: float,
        range_m: float,
        complete: bool = False,
    ) -> np.ndarray:
        """Move the scans fused at ``old_poses`` to ``new_poses`` (both (N, 3)), taking out and
        putting back only those whose beams would move by more than ``tolerance_m``: a beam
        end moves by at most |Δxy| + ``range_m`` · |Δyaw|.

        With ``complete`` (``scans`` are every scan fused into this map, as the simulation
        keeps them), a map in which more than half of them move is rebuilt from all of them
        instead: N walks rather than 2 per moved scan. The evidence is the same, since the map
        is exactly the sum of its scans (integers, no clamping); the seen box keeps every cell
        it had (the rebuild only walks cells already in it, or those the moved scans enter),
        and ``version`` counts as if each moved scan went out and in.

        Returns:
            (N, 3) the poses the scans now sit at (``new_poses`` where moved, else the old).
        """
        old = np.asarray(old_poses, dtype=np.float64)
        new = np.asarray(new_poses, dtype=np.float64)
        shift_m = np.hypot(*(new[:, :2] - old[:, :2]).T) + range_m * np.abs(
            wrap_angle(new[:, 2] - old[:, 2])
        )
        moved = np.flatnonzero(shift_m > tolerance_m)
        placed = old.copy()
        placed[moved] = new[moved]
        if complete and 2 * len(moved) > len(scans):
            version = self.version + 2 * len(moved)
            self.evidence[:] = 0
            for k, (ranges, hits) in enumerate(scans):
                self.integrate(placed[k], angles_rad, ranges, hits)
            # Every cell that had evidence, or has now, lies in the seen box.
            rebuilt = self.version
            self.version = version
            r0, c0, r1, c1 = (int(v) for v in self.seen_box)
            self._changed((r0, c0, r1, c1), rebuilt)
            return placed
        for i in moved:
            ranges, hits = scans[i]
            self.integrate(old[i], angles_rad, ranges, hits, sign=-1)
            self.integrate(new[i], angles_rad, ranges, hits)
        return placed

    def to_grid(self) -> OccupancyGrid:
        return OccupancyGrid(self.cells.copy(), self.resolution_m, self.origin_xy_m)

    def crop_box(self, margin_cells: int) -> tuple[int, int, int, int]:
        """Box (r0, c0, r1, c1) around what the map has seen, ``margin_cells`` wider, clipped
        to the map: where planning and frontier detection need to look."""
        r0, c0, r1, c1 = self.seen_box
        rows, cols = self.evidence.shape
        return (
            max(r0 - margin_cells, 0),
            max(c0 - margin_cells, 0),
            min(r1 + margin_cells, rows),
            min(c1 + margin_cells, cols),
        )

    def crop_origin(self, r0: int, c0: int) -> tuple[float, float]:
        """Lower-left corner [m] of the crop whose first cell is (``r0``, ``c0``)."""
        return (
            self.origin_xy_m[0] + c0 * self.resolution_m,
            self.origin_xy_m[1] + r0 * self.resolution_m,
        )

    def crop_grid(self, box: tuple[int, int, int, int]) -> OccupancyGrid:
        """The classified cells of ``box`` (r0, c0, r1, c1) as a grid in the map's frame."""
        r0, c0, r1, c1 = box
        return OccupancyGrid(
            self.cells[r0:r1, c0:c1].copy(), self.resolution_m, self.crop_origin(r0, c0)
        )
