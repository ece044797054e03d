"""Determinism: the same seed gives the same episode on any map, CPU pinning and thread count.

Episodes on SLAM-made floor plans (the shipped ``aws_hospital`` and ``willow_garage``, and
procedural plans made ragged by :func:`acslam_env.world.slam_style.slam_style`) run in separate
processes: unpinned with two threads everywhere, pinned to one CPU (``taskset -c 0``: OpenCV then
runs one thread), and unpinned with one OpenCV, OpenMP, BLAS and numba thread, each with its own
PYTHONHASHSEED. Their records
(metrics, coverage series, per-robot figures, management records) must be bit-identical.

The planner's costs come from the exact distance transform of :mod:`acslam_env.world.distance`
for this reason: ``cv2.distanceTransform(DIST_L2, DIST_MASK_PRECISE)``'s one-thread path (taken
under ``taskset -c 0`` or ``cv2.setNumThreads(1)``) gives float32 distances off by up to 1.4e-5
cells, differently for the same values at different buffer alignments, so the clearance costs
would break path ties differently and these episodes would diverge. The exact costs equal, bit
for bit, what OpenCV's several-thread path gives.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest

from acslam_env.planning import traversal_cost
from acslam_env.world import shipped_map_path
from acslam_env.world.distance import distance_cells, squared_distance_cells
from acslam_env.world.floorplan import generate_floorplan
from acslam_env.world.grid import FREE, OCCUPIED, UNKNOWN
from acslam_env.world.map_loader import load_map, save_map
from acslam_env.world.slam_style import slam_style

ROOT = Path(__file__).resolve().parents[1]
COMPARED = ("metrics", "series", "robots", "management")
TIME_S = 60.0

# One process runs every episode of the list and prints their records as JSON.
_RUNNER = """
import json, sys
import cv2
spec = json.loads(sys.argv[1])
if spec["cv2_threads"] is not None:
    cv2.setNumThreads(spec["cv2_threads"])
from evaluate.episode import Job, run_job
out = {}
for label, path, method, env in spec["jobs"]:
    job = Job(map=path, map_label=label, robots=3, coordination="async", method=method,
              seed=0, time_s=spec["time_s"], env=env)
    record, _ = run_job(job)
    if record["status"] != "ok":
        raise SystemExit(record.get("traceback"))
    out[f"{label} {method} {env}"] = {name: record[name] for name in spec["compared"]}
print(json.dumps(out))
"""


def shipped_map(name: str) -> str:
    """The yaml of a shipped real map, by path (the subprocesses load it as a user would)."""
    return str(shipped_map_path(name))


def _slam_style_plan(folder: Path) -> str:
    grid = slam_style(generate_floorplan("hospital", 500.0, 3), seed=3)
    return str(save_map(grid, folder / "slam_style_hospital.yaml"))


def _episodes(
    jobs: list[tuple[str, str, str, dict]], *, pinned: bool, threads: int | None, hash_seed: int
) -> dict:
    """Records of the episodes ``jobs`` (map label, map path, method, env settings) in a fresh
    process.

    ``threads``: every library's thread count (None: its default); ``hash_seed``: the process's
    PYTHONHASHSEED, so an order that hangs on string hashing (a set's) shows too.
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED=str(hash_seed))
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        env.pop(name, None)
        if threads is not None:
            env[name] = str(threads)
    spec = {"jobs": jobs, "time_s": TIME_S, "compared": COMPARED, "cv2_threads": threads}
    command = [sys.executable, "-c", _RUNNER, json.dumps(spec)]
    if pinned:
        command = ["taskset", "-c", str(min(os.sched_getaffinity(0))), *command]
    done = subprocess.run(
        command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def _differences(a: dict, b: dict) -> list[str]:
    """Where two sets of records differ: map / part / key."""
    out = []
    for label in sorted(set(a) | set(b)):
        for part in COMPARED:
            x, y = a.get(label, {}).get(part), b.get(label, {}).get(part)
            if x == y:
                continue
            keys = sorted(
                k for k in set(x or {}) | set(y or {}) if (x or {}).get(k) != (y or {}).get(k)
            )
            out.append(f"{label}/{part}: {', '.join(keys)}")
    return out


@pytest.mark.slow
def test_episodes_replay_in_other_processes_pinned_and_threaded(tmp_path: Path) -> None:
    maps = [
        ("aws_hospital", shipped_map("aws_hospital")),
        ("willow_garage", shipped_map("willow_garage")),
        ("slam_style_hospital", _slam_style_plan(tmp_path)),
    ]
    # The paper's system too: its RRT detectors, mean shift, scan matcher, controller reward
    # and explore_lite's retargeting all draw from or order by the episode's state.
    jobs = [(label, path, "frontier", {}) for label, path in maps] + [
        (label, path, method, {"profile": "ahmed2024"})
        for label, path in maps[:2]
        for method in ("acslam", "explore_lite")
    ]
    variants = {
        "unpinned, 2 threads": {"pinned": False, "threads": 2, "hash_seed": 1},
        "unpinned, 1 thread": {"pinned": False, "threads": 1, "hash_seed": 2},
    }
    if shutil.which("taskset"):
        variants["pinned to one CPU"] = {"pinned": True, "threads": None, "hash_seed": 3}
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(_episodes, jobs, **kw) for name, kw in variants.items()}
        records = {name: f.result() for name, f in futures.items()}
    first, *others = records
    for name in others:
        differences = _differences(records[first], records[name])
        assert not differences, f"{first} vs {name}: " + "; ".join(differences)
    decisions = {label: record["metrics"]["decisions"] for label, record in records[first].items()}
    # 60 s of the paper's server (6.7 s a request and more) leave acslam only a few decisions.
    assert all(n > (5 if "frontier" in label else 1) for label, n in decisions.items()), decisions


# -------------------------------------------------------------------- one process, any buffer


def test_an_episode_replays_in_one_process_with_one_opencv_thread_or_two(
    tmp_path: Path, opencv_threads: None
) -> None:
    from evaluate.episode import Job, run_job

    job = Job(
        map=_slam_style_plan(tmp_path),
        map_label="slam_style_hospital",
        robots=3,
        coordination="async",
        method="frontier",
        seed=0,
        time_s=TIME_S,
    )
    records = []
    for threads in (2, 1):
        cv2.setNumThreads(threads)
        record, _ = run_job(job)
        assert record["status"] == "ok", record.get("traceback")
        records.append({"x": {name: record[name] for name in COMPARED}})
    assert _differences(*records) == []


def _at_offset(array: np.ndarray, offset: int) -> np.ndarray:
    """A copy of ``array`` whose data starts ``offset`` bytes into a fresh buffer."""
    buffer = bytearray(array.nbytes + offset)
    out = np.frombuffer(buffer, array.dtype, array.size, offset).reshape(array.shape)
    out[...] = array
    return out


@pytest.fixture(scope="module")
def ragged_cells() -> np.ndarray:
    """A SLAM-style plan as a robot's map: FREE / OCCUPIED / UNKNOWN, ragged walls."""
    return slam_style(generate_floorplan("office", 200.0, 1), seed=1).cells


@pytest.fixture
def opencv_threads():
    """Restores OpenCV's thread count after the test."""
    before = cv2.getNumThreads()
    yield
    cv2.setNumThreads(before)


@pytest.mark.parametrize("threads", [1, 2])
def test_traversal_cost_is_the_same_at_any_offset_and_thread_count(
    ragged_cells: np.ndarray, threads: int, opencv_threads: None
) -> None:
    cv2.setNumThreads(threads)
    rng = np.random.default_rng(0)
    H, W = ragged_cells.shape
    for _ in range(12):
        r0, c0 = rng.integers(0, H // 3), rng.integers(0, W // 3)
        crop = np.ascontiguousarray(
            ragged_cells[r0 : r0 + rng.integers(60, H - r0), c0 : c0 + rng.integers(60, W - c0)]
        )
        expected = traversal_cost(crop, 0.25, 0.05, 2.0, 0.3, 4.0)
        for offset in (1, 3, 8, 13, 32, 47):
            got = traversal_cost(_at_offset(crop, offset), 0.25, 0.05, 2.0, 0.3, 4.0)
            assert got.tobytes() == expected.tobytes(), (crop.shape, offset)
        # A strided view of the same values, too.
        wide = np.zeros((crop.shape[0], crop.shape[1] + 5), np.int8)
        wide[:, 2:-3] = crop
        got = traversal_cost(wide[:, 2:-3], 0.25, 0.05, 2.0, 0.3, 4.0)
        assert got.tobytes() == expected.tobytes()


def test_traversal_cost_is_the_float32_formula_on_exact_distances(
    ragged_cells: np.ndarray,
) -> None:
    """Bit for bit what numpy made of a correctly rounded float32 distance transform."""
    from scipy import ndimage

    obstacle = (ragged_cells != FREE) & (ragged_cells != UNKNOWN)
    exact = ndimage.distance_transform_edt(~obstacle).astype(np.float32)
    for radius_m, clearance_m, clearance_cost in (
        (0.25, 0.3, 4.0),
        (0.2, 0.0, 0.0),
        (0.33, 0.17, 2.5),
    ):
        radius_cells, band = radius_m / 0.05, clearance_m / 0.05
        expected = np.where(ragged_cells == UNKNOWN, np.float32(2.0), np.float32(1.0))
        if clearance_m:
            expected += np.float32(clearance_cost) * np.clip(
                1.0 - (exact - radius_cells) / band, 0.0, 1.0
            )
        expected[exact <= radius_cells + 1e-4] = np.inf
        cost = traversal_cost(ragged_cells, radius_m, 0.05, 2.0, clearance_m, clearance_cost)
        assert cost.dtype == np.float32
        assert cost.tobytes() == expected.astype(np.float32).tobytes(), radius_m


@pytest.mark.parametrize("limit", [None, 1, 3, 7])
def test_squared_distances_are_exact(limit: int | None) -> None:
    rng = np.random.default_rng(1)
    for _ in range(40):
        H, W = rng.integers(1, 30, 2)
        feature = rng.random((H, W)) < rng.choice([0.0, 0.02, 0.2, 0.7])
        rows, cols = np.mgrid[:H, :W]
        points = np.argwhere(feature)
        cap = (H + W if limit is None else limit) ** 2
        if len(points):
            brute = (
                (rows[..., None] - points[:, 0]) ** 2 + (cols[..., None] - points[:, 1]) ** 2
            ).min(axis=2)
        else:
            brute = np.full((H, W), cap)
        got = squared_distance_cells(feature, limit)
        assert got.dtype == np.int64
        assert np.array_equal(got, np.minimum(brute, cap))
    assert np.array_equal(distance_cells(np.eye(3, dtype=bool))[0], [0.0, 1.0, 2.0**0.5])


def test_alignment_error_is_the_same_with_one_opencv_thread_or_two(
    ragged_cells: np.ndarray, opencv_threads: None
) -> None:
    from acslam_env.metrics.map_quality import alignment_error_m

    walls = ragged_cells == OCCUPIED
    rng = np.random.default_rng(2)
    drawn = ragged_cells.copy()
    drawn[walls & (rng.random(drawn.shape) < 0.99)] = FREE  # most walls not drawn
    # True walls 6 cells or more from a drawn one, off the axes: checked one at a time, so no
    # float32 mean hides a last-bit difference.
    sq = squared_distance_cells(drawn == OCCUPIED)
    far = np.argwhere(walls & (sq >= 36) & (np.rint(np.sqrt(sq)) ** 2 != sq))
    assert len(far) >= 40
    for r, c in far[rng.permutation(len(far))[:40]]:
        one = np.zeros_like(walls)
        one[r, c] = True
        values = set()
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            values.add(alignment_error_m(drawn, one, 0.05))
        assert values == {float(np.float32(np.sqrt(sq[r, c]))) * 0.05}, (r, c)


def test_squared_distances_reject_a_bad_limit() -> None:
    with pytest.raises(ValueError, match="limit_cells"):
        squared_distance_cells(np.zeros((3, 3), bool), 0)
    with pytest.raises(ValueError, match="limit_cells"):
        squared_distance_cells(np.zeros((3, 3), bool), 2.5)
    with pytest.raises(ValueError, match="2-D"):
        squared_distance_cells(np.zeros(3, bool))


# -------------------------------------------------------------------- the SLAM-style plans


def test_slam_style_grows_walls_raggedly_and_keeps_them(tmp_path: Path) -> None:
    plan = generate_floorplan("office", 200.0, 1)
    a = slam_style(plan, seed=5)
    assert np.array_equal(a.cells, slam_style(plan, seed=5).cells)
    assert not np.array_equal(a.cells, slam_style(plan, seed=6).cells)
    assert a.shape == plan.shape and a.resolution_m == plan.resolution_m
    # Walls never shrink; the free space only loses cells, to ragged walls and speckle.
    assert np.all(a.cells[plan.cells == OCCUPIED] == OCCUPIED)
    assert np.all(np.isin(a.cells[plan.cells == FREE], (FREE, UNKNOWN)))
    lost = np.count_nonzero(a.cells == UNKNOWN) / np.count_nonzero(plan.cells == FREE)
    assert 0.005 < lost < 0.2

    # Distances to its walls take many more values than the plan's straight walls give.
    def values(cells: np.ndarray) -> int:
        sq = squared_distance_cells(cells != FREE, 12)
        return len(np.unique(sq[cells == FREE]))

    assert values(a.cells) >= values(plan.cells)
    # Saved as a map_server map, unknown reads as a wall.
    loaded = load_map(save_map(a, tmp_path / "plan.yaml"))
    assert np.array_equal(loaded.cells == FREE, a.cells == FREE)
