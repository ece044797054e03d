"""Where a disc-shaped robot fits, what it can reach, and where a team of robots may start.

A robot is a disc of radius ``robot_radius_m`` [m]. A cell is *centre-free* when the disc centred
at the cell's centre touches no blocking cell: the distance from the centre to the nearest point
of every blocking cell's square is at least the radius. Cells outside the grid block too (a robot
does not leave its map). This is exact on the grid: the test is done cell by cell with the true
point-to-square distance, not with the centre-to-centre distance.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from acslam_env.errors import ConfigError
from acslam_env.world.grid import FREE, OCCUPIED, OccupancyGrid, disc_offsets

# Anchors tried by sample_start_poses before it gives up [count].
_MAX_ANCHOR_TRIES = 200
# The anchor's distance to the walls [m] that sample_start_poses looks for by default.
_PREFERRED_CLEARANCE_M = 0.5
# Extra gap between two robots' discs when they are placed [m].
_START_GAP_M = 0.1


def _check_radius(robot_radius_m: float, name: str = "robot_radius_m") -> float:
    r = float(robot_radius_m)
    if not math.isfinite(r) or r < 0:
        raise ConfigError(f"{name} must be a finite number >= 0 [m], got {robot_radius_m}")
    return r


def disc_kernel(radius_m: float, resolution_m: float) -> np.ndarray:
    """uint8 (2k+1, 2k+1) kernel: 1 where a cell's square comes closer than ``radius_m`` [m]
    to the centre of the middle cell (the middle cell itself always counts).

    The relation is symmetric, so the same kernel dilates obstacles into forbidden centres and
    centres into the cells their disc covers.
    """
    k = math.ceil(radius_m / resolution_m + 0.5)
    # A disc that only grazes a square (distance == radius) does not touch it; the slack keeps
    # radii that are exact multiples of half a cell from flipping on rounding.
    offsets = disc_offsets(
        radius_m / resolution_m, squared_slack=-1e-9, strict=True, to_square=True
    )
    kernel = np.zeros((2 * k + 1, 2 * k + 1), np.uint8)
    kernel[offsets[:, 0] + k, offsets[:, 1] + k] = 1
    kernel[k, k] = 1
    return kernel


def center_free_mask(
    grid: OccupancyGrid, robot_radius_m: float, *, unknown_blocks: bool = True
) -> np.ndarray:
    """Cells where a disc of ``robot_radius_m`` [m] centred at the cell centre touches nothing.

    Args:
        grid: the map.
        robot_radius_m: disc radius [m], >= 0 (0: the free cells themselves).
        unknown_blocks: whether UNKNOWN cells block like OCCUPIED ones (True: the disc must lie
            in known free space; ground truths have no unknown cells).

    Returns:
        bool (H, W).
    """
    r = _check_radius(robot_radius_m)
    blocking = grid.cells != FREE if unknown_blocks else grid.cells == OCCUPIED
    kernel = disc_kernel(r, grid.resolution_m)
    # Pad with blocking cells so the map's edge acts as a wall.
    grown = cv2.dilate(
        blocking.astype(np.uint8),
        kernel,
        borderType=cv2.BORDER_CONSTANT,
        borderValue=1,
    )
    return grown == 0


def _components(mask: np.ndarray) -> tuple[int, np.ndarray]:
    """8-connected components of a bool mask: (count including background 0, int32 labels)."""
    count, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return count, labels


def _as_points(xy_m: np.ndarray, name: str) -> np.ndarray:
    pts = np.asarray(xy_m, dtype=np.float64)
    if pts.ndim == 1:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] < 2 or pts.shape[0] == 0:
        raise ConfigError(
            f"{name} must be an array (N, 2) of (x, y) [m] (or (N, 3) poses), got shape "
            f"{np.shape(xy_m)}"
        )
    if not np.all(np.isfinite(pts[:, :2])):
        raise ConfigError(f"{name} must hold finite numbers, got {pts[:, :2].tolist()}")
    return pts[:, :2]


def reachable_free_mask(
    grid: OccupancyGrid, start_xy_m: np.ndarray, robot_radius_m: float
) -> np.ndarray:
    """The free cells that robots starting at ``start_xy_m`` can cover with their footprint.

    The 8-connected components of the centre-free cells that hold a start, grown by the robot
    radius (every cell some reachable disc touches), and kept to free cells. Coverage metrics
    divide by its area.

    Args:
        grid: the map.
        start_xy_m: (N, 2) start positions (x, y) [m]; (N, 3) poses are accepted too.
        robot_radius_m: disc radius [m].

    Returns:
        bool (H, W).

    Raises:
        ConfigError: a start is outside the map or its cell is not centre-free.
    """
    r = _check_radius(robot_radius_m)
    starts = _as_points(start_xy_m, "start_xy_m")
    centre_free = center_free_mask(grid, r)
    _, labels = _components(centre_free)
    rc = grid.world_to_cell(starts)
    wanted = set()
    for i, (xy, cell) in enumerate(zip(starts, rc, strict=True)):
        if not grid.contains(cell) or not centre_free[cell[0], cell[1]]:
            raise ConfigError(
                f"robot {i} starts at ({xy[0]:.3f}, {xy[1]:.3f}) m, where a disc of radius "
                f"{r} m {'is outside the map' if not grid.contains(cell) else 'touches a wall'}"
            )
        wanted.add(int(labels[cell[0], cell[1]]))
    reach_centres = np.isin(labels, sorted(wanted))
    covered = cv2.dilate(reach_centres.astype(np.uint8), disc_kernel(r, grid.resolution_m))
    return (covered > 0) & (grid.cells == FREE)


def sample_start_poses(
    grid: OccupancyGrid,
    num_robots: int,
    rng: np.random.Generator,
    robot_radius_m: float,
    spread_m: float = 1.0,
    clearance_m: float | None = None,
) -> np.ndarray:
    """Start poses for a team that starts close together, as in the paper's experiments.

    An anchor is drawn among the cells of the largest centre-free component that have at least
    ``clearance_m`` [m] to every wall; the other robots are drawn among the centre-free cells
    reachable from the anchor without leaving the circle of ``spread_m`` [m] around it, each at
    least ``2 * robot_radius_m + 0.1`` m from the robots already placed. Robot 0 is at the
    anchor. Positions are cell centres; yaw is uniform in [-pi, pi).

    Args:
        grid: the map.
        num_robots: team size, >= 1.
        rng: the generator every draw comes from (the result depends only on its state).
        robot_radius_m: disc radius [m].
        spread_m: the largest distance of a robot from the anchor [m].
        clearance_m: the anchor's smallest distance to a wall [m]. None (the default): 0.5 m
            where the region has such cells, else none beyond the robot's radius (a map of
            narrow corridors still gets a start).

    Returns:
        float64 (num_robots, 3): (x [m], y [m], yaw [rad]).

    Raises:
        ConfigError: a setting is out of range, or the team does not fit.
    """
    if isinstance(num_robots, bool) or not isinstance(num_robots, int | np.integer):
        raise ConfigError(f"num_robots must be an integer >= 1, got {num_robots!r}")
    if num_robots < 1:
        raise ConfigError(f"num_robots must be >= 1, got {num_robots}")
    r = _check_radius(robot_radius_m)
    spread = _check_radius(spread_m, "spread_m")
    clearance = _check_radius(
        _PREFERRED_CLEARANCE_M if clearance_m is None else clearance_m, "clearance_m"
    )

    centre_free = center_free_mask(grid, r)
    count, labels = _components(centre_free)
    if count < 2:
        raise ConfigError(
            f"no cell of the map (shape {grid.shape}) has room for a robot of radius {r} m: "
            f"its free space holds no disc of that radius (lower robot_radius_m, or use a map "
            f"with wider free space)"
        )
    sizes = np.bincount(labels.ravel(), minlength=count)
    sizes[0] = 0
    largest = labels == int(np.argmax(sizes))
    anchors = np.flatnonzero(largest & center_free_mask(grid, max(r, clearance)))
    if anchors.size == 0 and clearance_m is None:
        # A region narrower than the preferred clearance everywhere (a corridor, a narrow
        # room): the robot's own radius is what it needs.
        anchors = np.flatnonzero(largest)
    if anchors.size == 0:
        raise ConfigError(
            f"no cell of the largest free region has {clearance} m clearance to the walls for "
            f"a robot of radius {r} m; lower clearance_m"
        )

    width = grid.shape[1]
    sep_m = 2.0 * r + _START_GAP_M
    # Cells within spread of the anchor, as offsets [cells], reused for every anchor.
    k = math.floor(spread / grid.resolution_m)
    off = np.arange(-k, k + 1)
    in_circle = (off[:, None] ** 2 + off[None, :] ** 2) * grid.resolution_m**2 <= spread**2 + 1e-12

    for _ in range(_MAX_ANCHOR_TRIES):
        anchor = int(anchors[rng.integers(anchors.size)])
        ar, ac = divmod(anchor, width)
        placed = _place_around(grid, centre_free, (ar, ac), num_robots, sep_m, rng, in_circle)
        if placed is not None:
            yaw = rng.uniform(-np.pi, np.pi, size=num_robots)
            # uniform draws [-pi, pi]; pi itself is folded onto -pi to keep the range half-open.
            yaw = np.where(yaw >= np.pi, -np.pi, yaw)
            return np.column_stack([grid.cell_to_world(placed), yaw])
    raise ConfigError(
        f"could not place {num_robots} robots of radius {r} m within {spread} m of one another "
        f"({_MAX_ANCHOR_TRIES} anchors tried, {sep_m:.2f} m apart); raise spread_m (the env's "
        f"start_spread_m) or lower num_robots, or give start_poses"
    )


def _place_around(
    grid: OccupancyGrid,
    centre_free: np.ndarray,
    anchor_rc: tuple[int, int],
    num_robots: int,
    sep_m: float,
    rng: np.random.Generator,
    in_circle: np.ndarray,
) -> np.ndarray | None:
    """Cells (num_robots, 2) for robots around one anchor (robot 0 on it), or None if they
    do not fit. ``in_circle``: bool (2k+1, 2k+1), the cell offsets within the spread."""
    k = in_circle.shape[0] // 2
    ar, ac = anchor_rc
    h, w = grid.shape
    r0, r1 = max(ar - k, 0), min(ar + k + 1, h)
    c0, c1 = max(ac - k, 0), min(ac + k + 1, w)
    window = in_circle[r0 - ar + k : r1 - ar + k, c0 - ac + k : c1 - ac + k]
    local = centre_free[r0:r1, c0:c1] & window
    # Keep to cells the anchor reaches inside the circle, so the team is not split by a wall.
    _, labels = _components(local)
    region = np.argwhere(labels == labels[ar - r0, ac - c0]) + np.array([r0, c0])
    placed = [np.array([ar, ac])]
    for _ in range(num_robots - 1):
        chosen = np.array(placed)
        gaps = np.linalg.norm(region[:, None, :] - chosen[None, :, :], axis=2) * grid.resolution_m
        options = region[np.all(gaps >= sep_m - 1e-9, axis=1)]
        if options.shape[0] == 0:
            return None
        placed.append(options[rng.integers(options.shape[0])])
    return np.array(placed)


def validate_start_poses(grid: OccupancyGrid, poses: np.ndarray, robot_radius_m: float) -> None:
    """Check that start poses fit the map: inside it, centre-free, and not overlapping.

    Args:
        grid: the map.
        poses: (N, 3) poses (x [m], y [m], yaw [rad]).
        robot_radius_m: disc radius [m].

    Raises:
        ConfigError: naming the robot index, when a pose is outside the map, its disc touches a
            wall, or two robots' discs overlap (centres closer than twice the radius).
    """
    r = _check_radius(robot_radius_m)
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise ConfigError(
            f"start poses must be an array (N, 3) of (x [m], y [m], yaw [rad]) with N >= 1, "
            f"got shape {np.shape(poses)}"
        )
    centre_free = center_free_mask(grid, r)
    cells = grid.world_to_cell(p[:, :2])
    width_m, height_m = grid.size_m
    ox, oy = grid.origin_xy_m
    for i, (pose, cell) in enumerate(zip(p, cells, strict=True)):
        if not np.all(np.isfinite(pose)):
            raise ConfigError(f"robot {i}: start pose {pose.tolist()} is not finite")
        if not grid.contains(cell):
            raise ConfigError(
                f"robot {i}: start ({pose[0]:.3f}, {pose[1]:.3f}) m is outside the map, which "
                f"spans x in [{ox}, {ox + width_m}) m and y in [{oy}, {oy + height_m}) m"
            )
        if not centre_free[cell[0], cell[1]]:
            raise ConfigError(
                f"robot {i}: at start ({pose[0]:.3f}, {pose[1]:.3f}) m a disc of radius {r} m "
                f"touches a wall or unknown space"
            )
    for i in range(p.shape[0]):
        for j in range(i + 1, p.shape[0]):
            d = float(np.hypot(*(p[i, :2] - p[j, :2])))
            if d < 2.0 * r:
                raise ConfigError(
                    f"robots {i} and {j} overlap at their starts: centres {d:.3f} m apart, "
                    f"less than twice the radius ({2.0 * r} m)"
                )
