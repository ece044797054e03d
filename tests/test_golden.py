"""Golden episodes: a fixed set of short episodes replays bit-identically.

``tests/golden/episodes.json`` holds, for 24 episodes (two presets, sync and async, frontier,
MAGS and AC-SLAM, seeds 0 and 1; 3 robots, 90 s), the metrics, the coverage series, the
per-robot figures and the management records; each replay must equal them exactly, so a
behaviour-neutral change is checked to be one.

A metric, series or per-robot figure the fixture does not hold is not compared (it is new,
not changed); every one it holds must be there, equal. A change that is meant to alter
behaviour re-records the fixture, and says why in its commit:

    GOLDEN_RECORD=1 python -m pytest tests/test_golden.py
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from evaluate.episode import Job, run_job

FIXTURE = Path(__file__).parent / "golden" / "episodes.json"
PRESETS = ("office", "hospital")
COORDINATIONS = ("sync", "async")
METHODS = ("frontier", "mags", "acslam")
SEEDS = (0, 1)
ROBOTS = 3
TIME_S = 90.0
COMPARED = ("metrics", "series", "robots", "management")

JOBS = [
    Job(map=m, map_label=m, robots=ROBOTS, coordination=c, method=method, seed=seed, time_s=TIME_S)
    for m in PRESETS
    for c in COORDINATIONS
    for method in METHODS
    for seed in SEEDS
]


def _replay(job: Job) -> dict:
    record, _ = run_job(job)
    assert record["status"] == "ok", record.get("traceback")
    # Through JSON, as the fixture was stored: what is compared is what a sweep writes.
    return json.loads(json.dumps({name: record[name] for name in COMPARED}))


def _record_fixture() -> None:
    FIXTURE.write_text(json.dumps({job.key: _replay(job) for job in JOBS}, indent=1) + "\n")


if os.environ.get("GOLDEN_RECORD") == "1":
    _record_fixture()


@pytest.mark.parametrize("job", JOBS, ids=lambda j: f"{j.map}-{j.coordination}-{j.method}-{j.seed}")
def test_episode_replays_the_recorded_one(job: Job) -> None:
    expected = json.loads(FIXTURE.read_text())[job.key]
    replayed = _replay(job)
    for name in ("metrics", "series", "robots"):  # names the fixture lacks are left out
        replayed[name] = {k: v for k, v in replayed[name].items() if k in expected[name]}
    assert replayed == expected
