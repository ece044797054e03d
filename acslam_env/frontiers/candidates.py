"""Each robot's frontier list, and the shared candidate table the server merges them into.

A robot's list (``FrontierList``) holds what its detectors found on its own map, in its own
frame: the OpenCV detector's contour centres, and the RRT detectors' points that are still
frontiers, one per cell of the merge radius. ``candidate_table`` puts every robot's list in the
world frame and merges them into one de-duplicated table, the same for every agent and in a
deterministic order, capped at ``max_candidates`` with a fair share of the rows reserved for
each robot's own list: the rows the env's actions index.

Placed's system (the ``ahmed2024`` profile) is available as settings: ``filter_list`` clusters a
robot's points by mean shift and drops those with little unknown around them or on its
costmap's obstacles (his filter node), ``frontier_memory_s`` > 0 makes the points it takes the
filter's store (every point published in that many seconds, ``FrontierStore``) instead of the
current detections, and ``candidate_merge="exact"`` merges the lists by dropping exact
duplicates only (his server). By default none of them runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acslam_env.config import EnvConfig
from acslam_env.frontiers.filter import costmap_value, still_frontier, unknown_area_m2
from acslam_env.frontiers.mean_shift import mean_shift
from acslam_env.frontiers.opencv_detector import detect_frontiers
from acslam_env.frontiers.rrt_detector import RRTFrontierDetector
from acslam_env.slam.occupancy import LogOddsMap
from acslam_env.world.grid import OccupancyGrid

FRONTIER_CROP_MARGIN_CELLS = 2  # unknown room around a map's seen box for the detectors


@dataclass
class Candidates:
    """The shared candidate table, in the world frame, in its deterministic order."""

    xy_m: np.ndarray  # (K, 2)
    radius_px: np.ndarray  # (K,) enclosing radius of the frontier contour (0: an RRT point)
    seen_by: np.ndarray  # (K, R) bool: robot r's own frontier list has a point merged into it


class FrontierList:
    """One robot's frontier list in its own frame, and the detectors that make it.

    Args:
        config: the env's settings (``frontier_detectors`` and their parameters).
        rng: the episode's generator (the RRT detectors sample from it).
    """

    def __init__(self, config: EnvConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rrt = [
            RRTFrontierDetector(
                config.rrt_local_eta_m if d == "rrt_local" else config.rrt_global_eta_m,
                d == "rrt_local",
                rng,
            )
            for d in config.frontier_detectors
            if d.startswith("rrt")
        ]
        self.rrt_points = np.empty((0, 2))  # the RRT points that are still frontiers
        self._version = -1  # the map version the list was detected on
        self._grid: OccupancyGrid | None = None  # that version's crop, and its OpenCV points
        self._opencv = (np.empty((0, 2)), np.empty(0))
        self._raw: np.ndarray | None = None  # the points the filter took last, and what it gave
        self._xy_m = np.empty((0, 2))
        self._radius_px = np.empty(0)
        self.store = FrontierStore(config.frontier_memory_s)  # used when memory_s > 0
        self._time_s = 0.0  # the time of the last call [s] (the RRT iterations ran since)

    def update(
        self,
        lmap: LogOddsMap,
        robot_xy_m: np.ndarray,
        rrt_iterations: int,
        time_s: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The list on the seen part of ``lmap`` (the robot's map), ``robot_xy_m`` its position
        in its frame, at simulated time ``time_s`` [s]: (K, 2) points in the robot's frame and
        each point's enclosing radius (K,) [px]; RRT points have no contour and get 0, so they
        rank after the OpenCV detector's. The OpenCV detector runs once per map version; the
        RRT trees grow at every call, and the filter runs again only when the points it takes
        changed.

        With ``frontier_memory_s`` > 0 the filter takes the store (``FrontierStore``): the
        current OpenCV points are published at ``time_s``, each RRT point at the time of the
        iteration that found it (the ``rrt_iterations`` spread evenly since the last call), and
        the store keeps what was published within ``frontier_memory_s`` of ``time_s``."""
        cfg = self.config
        if cfg.frontier_memory_s > 0:
            return self._update_stored(lmap, robot_xy_m, rrt_iterations, time_s)
        if self._detect(lmap):
            self._raw = None  # the filter reads the map too
        elif not self.rrt:
            return self._xy_m, self._radius_px
        grid = self._grid
        assert grid is not None  # made at the first call (no map has version -1)
        points, radius = [self._opencv[0]], [self._opencv[1]]
        if self.rrt:
            found = [d.step(grid, robot_xy_m, rrt_iterations) for d in self.rrt]
            stored = np.concatenate([self.rrt_points, *found])
            stored = stored[still_frontier(grid, stored)]
            # The trees report one region again and again: keep one point per cell of the
            # merge radius (rrt_exploration clusters them with mean shift).
            cell = np.floor(stored / max(cfg.candidate_merge_radius_m, 1e-3))
            _, first = np.unique(cell, axis=0, return_index=True)
            self.rrt_points = stored[np.sort(first)]
            points.append(self.rrt_points)
            radius.append(np.zeros(len(self.rrt_points)))
        raw = np.concatenate(points)
        if self._raw is not None and np.array_equal(raw, self._raw):
            return self._xy_m, self._radius_px
        self._raw = raw
        self._xy_m, self._radius_px = filter_list(grid, raw, np.concatenate(radius), cfg)
        return self._xy_m, self._radius_px

    def _detect(self, lmap: LogOddsMap) -> bool:
        """On a new version of ``lmap``: its crop, and the OpenCV detector's points on it (run
        once per map version). Whether the version was new."""
        if self._version == lmap.version:
            return False
        cfg = self.config
        self._version = lmap.version
        self._grid = lmap.crop_grid(lmap.crop_box(FRONTIER_CROP_MARGIN_CELLS))
        if "opencv" in cfg.frontier_detectors:
            rc, rad = detect_frontiers(
                self._grid.cells,
                cfg.frontier_min_radius_px,
                canny_thresholds=(0.0, cfg.frontier_canny_high),
            )
            self._opencv = (self._grid.cell_to_world(rc).reshape(-1, 2), rad)
        return True

    def _update_stored(
        self, lmap: LogOddsMap, robot_xy_m: np.ndarray, rrt_iterations: int, time_s: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """``update`` with Placed's store: publish the detections into it, then filter it."""
        cfg = self.config
        since_s = self._time_s
        self._time_s = time_s
        changed = self._detect(lmap)
        grid = self._grid
        assert grid is not None  # made at the first call (no map has version -1)
        # The OpenCV detector publishes its points at every cycle: they are all current.
        self.store.publish(self._opencv[0], self._opencv[1], np.full(len(self._opencv[0]), time_s))
        for detector in self.rrt:
            found, at = detector.step_found(grid, robot_xy_m, rrt_iterations)
            when = since_s + (at + 1) * ((time_s - since_s) / max(rrt_iterations, 1))
            self.store.publish(found, np.zeros(len(found)), when)
        self.store.expire(time_s)
        if not changed and self._raw is not None and np.array_equal(self.store.xy_m, self._raw):
            return self._xy_m, self._radius_px
        self._raw = self.store.xy_m.copy()
        self._xy_m, self._radius_px = filter_list(grid, self._raw, self.store.radius_px, cfg)
        return self._xy_m, self._radius_px


class FrontierStore:
    """The points a robot's filter node holds: every point its detectors published in the last
    ``memory_s`` seconds, in the order first published.

    Placed's filter (``filter.py`` of JulioPlaced/active_graph_slam) appends each published
    point to one list; a point with exactly the coordinates of one already there only refreshes
    that one's time stamp; points stamped more than 5 s before the present are deleted. Each
    filter cycle clusters the whole list (``filter_list``); the surviving centres are published
    but do not replace the list, and a centre that fails a check removes nothing from it. So a
    point stays ``memory_s`` after it was last published, whatever the map does meanwhile, and
    the list is bounded by what the detectors publish in ``memory_s``, not by the checks.

    Args:
        memory_s: how long a point stays after it was last published [s], > 0.
    """

    def __init__(self, memory_s: float) -> None:
        self.memory_s = float(memory_s)
        self.xy_m = np.empty((0, 2))  # (N, 2) the stored points, in the robot's frame [m]
        self.radius_px = np.empty(0)  # (N,) their enclosing radii [px] (0: an RRT point)
        self.stamp_s = np.empty(0)  # (N,) when each was last published [s]

    def publish(self, xy_m: np.ndarray, radius_px: np.ndarray, stamp_s: np.ndarray) -> None:
        """Points published at times ``stamp_s`` [s]: each is appended, or, when the store
        already holds a point with exactly its coordinates, that point's stamp (and radius, the
        larger) is refreshed; the store keeps its order of first publication."""
        xy_m = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        if len(xy_m) == 0:
            return
        xy = np.concatenate([self.xy_m, xy_m])
        radius = np.concatenate([self.radius_px, np.asarray(radius_px, dtype=np.float64)])
        stamp = np.concatenate([self.stamp_s, np.asarray(stamp_s, dtype=np.float64)])
        _, first, group = np.unique(xy, axis=0, return_index=True, return_inverse=True)
        group = group.reshape(-1)
        top_radius = np.zeros(len(first))
        np.maximum.at(top_radius, group, radius)
        last_stamp = np.full(len(first), -np.inf)
        np.maximum.at(last_stamp, group, stamp)
        order = np.argsort(first)
        self.xy_m = xy[first[order]]
        self.radius_px = top_radius[order]
        self.stamp_s = last_stamp[order]

    def expire(self, time_s: float) -> None:
        """Delete the points last published more than ``memory_s`` before ``time_s`` [s]."""
        keep = time_s - self.stamp_s <= self.memory_s
        self.xy_m, self.radius_px, self.stamp_s = (
            self.xy_m[keep],
            self.radius_px[keep],
            self.stamp_s[keep],
        )


def filter_list(
    grid: OccupancyGrid, xy_m: np.ndarray, radius_px: np.ndarray, config: EnvConfig
) -> tuple[np.ndarray, np.ndarray]:
    """One robot's detected points through Placed's filter node, as far as the settings ask.

    1. ``frontier_cluster_bandwidth_m`` > 0: the points are clustered by mean shift
       (:func:`~acslam_env.frontiers.mean_shift.mean_shift`) and replaced by the cluster
       centres, in the clustering's order; a centre's radius is the largest of its points'.
    2. ``frontier_costmap_threshold`` > 0: points where the robot's costmap
       (:func:`~acslam_env.frontiers.filter.costmap_value`) is at or above it are dropped.
    3. ``frontier_min_unknown_m2`` > 0: points with less unknown area than that within
       ``frontier_unknown_radius_m`` on the robot's map are dropped.

    With every setting at its default (0) the list is returned as it is.

    Args:
        grid: the robot's map (the detectors' crop of it), in the robot's frame.
        xy_m: (K, 2) the detected points, in the robot's frame [m].
        radius_px: (K,) their enclosing radii [px] (0: an RRT point).
        config: the filter's settings, and ``robot_radius_m`` for the costmap.
    """
    if config.frontier_cluster_bandwidth_m > 0 and len(xy_m) > 1:
        centres, labels = mean_shift(xy_m, config.frontier_cluster_bandwidth_m)
        top = np.zeros(len(centres))
        np.maximum.at(top, labels, radius_px)
        xy_m, radius_px = centres, top
    keep = np.ones(len(xy_m), dtype=bool)
    if config.frontier_costmap_threshold > 0:
        keep &= costmap_value(grid, xy_m, config.robot_radius_m) < config.frontier_costmap_threshold
    if config.frontier_min_unknown_m2 > 0:
        keep &= (
            unknown_area_m2(grid, xy_m, config.frontier_unknown_radius_m)
            >= config.frontier_min_unknown_m2
        )
    return xy_m[keep], radius_px[keep]


def candidate_table(
    lists_xy_m: list[np.ndarray],
    lists_radius_px: list[np.ndarray],
    finished_goals_xy_m: list[np.ndarray],
    config: EnvConfig,
) -> Candidates:
    """Every robot's frontier list (world frame) merged, de-duplicated and capped.

    Order: larger frontiers (enclosing radius) first, then by x, then y, so the table is the
    same whatever order the robots are processed in; a point within
    ``candidate_merge_radius_m`` of one already kept is merged into it (its robot joins the
    kept point's ``seen_by``), or with ``candidate_merge="exact"`` only a point with exactly
    the same coordinates. When more points remain than ``max_candidates``, each robot's
    own list keeps at least ``max_candidates // R`` rows (``_reserved_rows``), the rest go by
    the order. Points within ``blacklist_radius_m`` of a goal that already
    ended (reached, aborted or timed out) are left out, as explore_lite blacklists them: a
    frontier still there after a robot went to it cannot be seen from where robots can go.

    Args:
        lists_xy_m: per robot, (K_r, 2) its frontier points in the world frame [m].
        lists_radius_px: per robot, (K_r,) their enclosing radii [px].
        finished_goals_xy_m: world (x, y) [m] of every goal that ended.
        config: ``max_candidates``, ``candidate_merge``, ``candidate_merge_radius_m``,
            ``blacklist_radius_m``.
    """
    robots = len(lists_xy_m)
    xy_all = np.concatenate(lists_xy_m)
    rad_all = np.concatenate(lists_radius_px)
    src_all = np.concatenate([np.full(len(xy), i) for i, xy in enumerate(lists_xy_m)])
    if len(xy_all) == 0:
        return Candidates(np.empty((0, 2)), np.empty(0), np.zeros((0, robots), dtype=bool))
    order = np.lexsort((np.round(xy_all[:, 1], 6), np.round(xy_all[:, 0], 6), -rad_all))
    if finished_goals_xy_m and config.blacklist_radius_m > 0:
        done = np.asarray(finished_goals_xy_m)
        d2 = ((xy_all[order, None, :] - done[None]) ** 2).sum(axis=-1).min(axis=1)
        order = order[d2 >= config.blacklist_radius_m**2]
    if config.candidate_merge == "exact":
        merged, seen = _exact_merge(xy_all[order], src_all[order], robots)
        merged = order[merged]
        rows = _reserved_rows(seen, config.max_candidates)
        keep = merged[rows]
        return Candidates(xy_all[keep], rad_all[keep], seen[rows])
    unique: list[int] = []  # first point of each merged group, in the table's order
    seen_by: list[np.ndarray] = []
    min_d2 = config.candidate_merge_radius_m**2
    for k in order:
        near = (((xy_all[unique] - xy_all[k]) ** 2).sum(axis=1) < min_d2) if unique else []
        if np.any(near):
            seen_by[int(np.argmax(near))][src_all[k]] = True
            continue
        unique.append(int(k))
        seen_by.append(np.arange(robots) == src_all[k])
    seen = np.array(seen_by, dtype=bool).reshape(len(unique), robots)
    rows = _reserved_rows(seen, config.max_candidates)
    keep = np.asarray(unique, dtype=np.int64)[rows]
    return Candidates(xy_all[keep], rad_all[keep], seen[rows])


def _exact_merge(
    xy_m: np.ndarray, source: np.ndarray, robots: int
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (into ``xy_m``, ascending) of the first of each group of points with exactly
    the same coordinates, and (U, R) which robots' lists hold each group: Placed's server
    concatenates the robots' lists and drops exact duplicates only, so points a millimetre
    apart both stay."""
    _, first, group = np.unique(xy_m, axis=0, return_index=True, return_inverse=True)
    group = group.reshape(-1)
    rank = np.empty(len(first), dtype=np.int64)
    order = np.argsort(first)  # the groups in the order of their first point
    rank[order] = np.arange(len(first))
    seen = np.zeros((len(first), robots), dtype=bool)
    seen[rank[group], source] = True
    return first[order], seen


def _reserved_rows(seen_by: np.ndarray, capacity: int) -> np.ndarray:
    """Rows (ascending) of the merged points that the table of ``capacity`` rows keeps.

    The first ``capacity`` in the table's order, except that each robot's own list keeps at
    least ``capacity // R`` of its points (all of them when it has fewer): a robot whose
    frontiers all rank after the others' would otherwise get no candidate of its own and
    starve. When every list fits, this is the first ``capacity`` rows.
    """
    count, robots = seen_by.shape
    if count <= capacity:
        return np.arange(count)
    chosen = np.zeros(count, dtype=bool)
    quota = capacity // robots
    for r in range(robots):
        own = np.flatnonzero(seen_by[:, r])
        missing = quota - int(chosen[own].sum())
        if missing > 0:
            chosen[own[~chosen[own]][:missing]] = True
    rest = np.flatnonzero(~chosen)[: capacity - int(chosen.sum())]
    chosen[rest] = True
    return np.flatnonzero(chosen)
