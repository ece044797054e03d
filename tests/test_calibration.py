"""The calibration figures (``evaluate.calibration``) on hand-made records whose figures are
worked out by hand, and the report's Calibration section and time-breakdown figure from them."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from acslam_env.config import EnvConfig
from evaluate import calibration
from evaluate.calibration import ACTIVITIES, PUBLIC_RUNS, compare
from evaluate.records import group
from evaluate.report import build_report
from evaluate.tables import calibration_table, time_breakdown_table

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# Every env setting of the ahmed2024 profile, as a record holds them.
AHMED2024 = json.loads(
    json.dumps(dataclasses.asdict(EnvConfig.from_kwargs(profile="ahmed2024")), default=list)
)


def record(
    seed: int = 0,
    *,
    robots: int = 2,
    coordination: str = "async",
    method: str = "acslam",
    map_label: str = "willow_garage",
    time_s: float = 600.0,
    distances: tuple[float, ...] = (30.0, 40.0),
    requests: int = 12,
    merge_timeouts: int = 3,
    management: dict | None = None,
    activity_s: dict | None = None,
) -> dict:
    """One episode's record with the fields the report reads, the rest left small."""
    job = {
        "coordination": coordination,
        "env": {"profile": "ahmed2024"},
        "map": map_label,
        "map_label": map_label,
        "method": method,
        "robots": robots,
        "seed": seed,
        "time_s": time_s,
    }
    robots_part: dict = {
        "distance_m": list(distances),
        "ate_m": [0.1] * robots,
        "loop_closures": [1] * robots,
    }
    if activity_s is not None:
        robots_part["activity_s"] = activity_s
    return {
        "key": json.dumps(job, sort_keys=True),
        "status": "ok",
        "error": None,
        "job": job,
        "settings": {
            "env": {**AHMED2024, "map": map_label, "num_robots": robots},
            "method": {},
            "method_env": {},
        },
        "metrics": {
            "coverage": 0.5,
            "distance_m": sum(distances),
            "requests": requests,
            "merge_timeouts": merge_timeouts,
            "decisions": requests,
            "time_s": time_s,
        },
        "series": {"time_s": [0.0, time_s], "coverage": [0.1, 0.5], "explored_m2": [10, 50]},
        "management": management,
        "robots": robots_part,
    }


# Five requests served, one timed out (no point after); the medians are over all five:
# before [40, 50, 60, 70, 80] -> 60, after [2, 4, 6, 8, 0] -> 4.
MANAGEMENT = {
    "points_before": [40, 50, 60, 70, 80],
    "points_after": [2, 4, 6, 8, 0],
    "per_unk": [60.0, 60.0, 50.0, 60.0, 0.0],
    "rad_m": [1.0, 1.0, 1.0, 1.25, 0.0],
    "merge_timeout": [False, False, False, False, True],
}


# ------------------------------------------------------------------------ the figures
def test_distance_per_robot_is_the_robots_mean_per_1000_s():
    # (30 + 40) / 2 = 35 m in 600 s: 58.33 m per 1000 s.
    s = calibration.distance_per_robot([record()])
    assert s.mean == pytest.approx(58.333, abs=1e-3)
    assert (s.lo, s.hi, s.n) == (s.mean, s.mean, 1)
    # A second episode, 1000 s, 60 and 80 m: 70 m per 1000 s; mean 64.17, range 58.3-70.
    two = calibration.distance_per_robot(
        [record(), record(1, time_s=1000.0, distances=(60.0, 80.0))]
    )
    assert two.mean == pytest.approx((58.333 + 70.0) / 2, abs=1e-3)
    assert two.lo == pytest.approx(58.333, abs=1e-3)
    assert two.hi == pytest.approx(70.0)
    assert two.n == 2


def test_team_requests_and_timeout_share_per_1000_s():
    # 12 requests in 600 s: 20 per 1000 s; 3 of them timed out: 25 %.
    assert calibration.team_requests([record()]).mean == pytest.approx(20.0)
    assert calibration.merge_timeout_share([record()]).mean == pytest.approx(25.0)
    # An episode without a request has no share: left out, not 0 / 0.
    share = calibration.merge_timeout_share([record(), record(1, requests=0, merge_timeouts=0)])
    assert share.n == 1


def test_medians_of_points_per_request_before_and_after():
    rec = record(management=MANAGEMENT)
    assert calibration.points_per_request([rec], "points_before").mean == 60.0
    assert calibration.points_per_request([rec], "points_after").mean == 4.0
    # Requests that did not use the server (nothing after, no timeout: an empty list, the
    # robot waited) are no requests: [0, 0] more do not move the medians.
    waited = {
        name: [*values, *([0] * 2 if name != "merge_timeout" else [False] * 2)]
        for name, values in MANAGEMENT.items()
    }
    rec = record(management=waited)
    assert calibration.points_per_request([rec], "points_before").mean == 60.0
    assert calibration.points_per_request([rec], "points_after").mean == 4.0
    # No management records (a method that does not manage): no median.
    assert calibration.points_per_request([record()], "points_before") is None


def test_sync_rounds_count_the_decisions_with_a_request_to_the_server():
    # 2 robots, so the entries fall in blocks of 2, one per decision: [used, used],
    # [used, waited], [waited, waited] (nothing to ask), [timed out, used]: 3 rounds.
    management = {
        "points_before": [10, 12, 11, 0, 0, 0, 60, 9],
        "points_after": [2, 3, 1, 0, 0, 0, 0, 2],
        "per_unk": [60.0] * 8,
        "rad_m": [1.0] * 8,
        "merge_timeout": [False] * 6 + [True, False],
    }
    rec = record(coordination="sync", time_s=500.0, management=management)
    assert calibration.rounds(rec) == 3
    # 3 rounds in 500 s: 6 per 1000 s.
    assert calibration.sync_rounds([rec]).mean == pytest.approx(6.0)
    # Async episodes have no rounds; nor has a sync one without management records.
    assert calibration.rounds(record(management=management)) is None
    assert calibration.sync_rounds([record(coordination="sync")]) is None


def test_records_without_the_fields_are_left_out():
    old = record()
    del old["robots"]["distance_m"]
    del old["metrics"]["merge_timeouts"]
    assert not calibration.has_rates(old)
    assert calibration.figures([old]) is None
    assert calibration.distance_per_robot([old, record()]).n == 1
    assert calibration.activity_shares([record()]) is None


def test_compare_with_the_public_range_allows_the_reference_rounding():
    assert compare(70.0, (67.0, 74.0)) == "in"
    assert compare(74.4, (67.0, 74.0)) == "in"  # prints as 74
    assert compare(74.5, (67.0, 74.0)) == "above"
    assert compare(66.4, (67.0, 74.0)) == "below"
    assert compare(0.3, (0.0, 0.0)) == "in"
    assert PUBLIC_RUNS[2, "async"]["distance_per_robot_m"] == (67.0, 74.0)
    assert "rounds" in PUBLIC_RUNS[3, "sync"] and "requests" not in PUBLIC_RUNS[3, "sync"]


# ------------------------------------------------------------------------ time breakdown
def breakdown(driving: list[float], waiting: list[float], time_s: float) -> dict:
    """Driving and waiting given per robot, the rest of each robot's time stalled."""
    rest = [time_s - d - w for d, w in zip(driving, waiting, strict=True)]
    zero = [0.0] * len(driving)
    return {
        "driving": driving,
        "rotating": zero,
        "waiting_for_server": waiting,
        "planning": zero,
        "recovering": zero,
        "stalled": rest,
    }


def test_activity_shares_are_the_mean_shares_of_the_robots_time():
    # Episode 1, 600 s x 2 robots = 1200 s: driving 300 + 300 (50 %), waiting 120 + 240
    # (30 %), stalled 180 + 60 (20 %). Episode 2, 1000 s x 2: driving 100 + 100 (10 %),
    # waiting 500 + 300 (40 %), stalled 400 + 600 (50 %). Means: 30 %, 35 %, 35 %.
    records = [
        record(activity_s=breakdown([300.0, 300.0], [120.0, 240.0], 600.0)),
        record(1, time_s=1000.0, activity_s=breakdown([100.0, 100.0], [500.0, 300.0], 1000.0)),
        record(2),  # no breakdown: left out
    ]
    shares = calibration.activity_shares(records)
    assert list(shares) == list(ACTIVITIES)
    assert shares["driving"] == pytest.approx(0.30)
    assert shares["waiting_for_server"] == pytest.approx(0.35)
    assert shares["stalled"] == pytest.approx(0.35)
    assert shares["rotating"] == 0.0
    assert math.fsum(shares.values()) == pytest.approx(1.0)


# ------------------------------------------------------------------------ the report
def write_records(out, records) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "episodes.jsonl").write_text(
        "".join(json.dumps(r, sort_keys=True) + "\n" for r in records)
    )


def section_tables(report: str, title: str) -> list[list[list[str]]]:
    """The tables (rows of cells, the header first) of the report's section ``title``."""
    part = report.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]
    tables: list[list[list[str]]] = []
    inside = False
    for line in part.splitlines():
        if line.startswith("|"):
            if not inside:
                tables.append([])
            inside = True
            if "---" not in line:
                tables[-1].append([c.strip() for c in line.strip("|").split("|")])
        else:
            inside = False
    return tables


def test_the_report_has_the_calibration_section_and_the_time_breakdown_figure(tmp_path):
    out = tmp_path / "out"
    records = [
        record(management=MANAGEMENT, activity_s=breakdown([300.0, 300.0], [120.0, 240.0], 600.0)),
        record(1, management=MANAGEMENT),
        record(map_label="office", robots=3, distances=(30.0, 30.0, 30.0)),
    ]
    write_records(out, records)
    report = build_report(out).read_text()
    figures, shares = section_tables(report, "Calibration")
    header, table = figures[0], figures[1:]
    assert header[:6] == ["map", "robots", "coord.", "method", "profile", "n [episodes]"]
    assert header[-1] == "vs public runs"
    by_method = {(row[0], row[3]): row for row in table}
    office = by_method["office", "acslam"]
    assert office[-1] == "–"  # no public runs on another map
    assert by_method["willow_garage", "public runs"][5] == "4 runs"
    assert by_method["willow_garage", "public runs"][6] == "67-74 (mean 71)"
    willow = by_method["willow_garage", "acslam"]
    # Two equal episodes: 58.3 m per robot, 20 requests, medians 60 -> 4, 25 % timed out.
    assert willow[5:12] == [
        "2",
        "58.3 (58.3-58.3)",
        "20.0 (20.0-20.0)",
        "–",
        "60.0 (60.0-60.0)",
        "4.0 (4.0-4.0)",
        "25.0 (25.0-25.0)",
    ]
    assert willow[-1] == ("distance below, requests below, before above, after in, timeouts in")
    # The public row comes first in its setting.
    assert table.index(by_method["willow_garage", "public runs"]) < table.index(willow)
    # The breakdown: one setting has it (one of its two episodes): 50 % driving, 30 %
    # waiting, 20 % stalled; the figure is a PNG.
    assert shares[0][:5] == ["map", "robots", "coord.", "method", "n [episodes]"]
    assert shares[0][5:] == [f"{name} [%]" for name in ACTIVITIES]
    assert shares[1:] == [
        ["willow_garage", "2", "async", "acslam", "1", "50.0", "0.0", "30.0", "0.0", "0.0", "20.0"]
    ]
    assert "![time breakdown](time_breakdown.png)" in report
    assert (out / "time_breakdown.png").read_bytes()[:8] == PNG_SIGNATURE


def test_without_the_breakdown_the_figure_is_skipped(tmp_path):
    out = tmp_path / "out"
    write_records(out, [record(), record(1)])
    report = build_report(out).read_text()
    assert "## Calibration" in report
    assert "time_breakdown.png" not in report
    assert not (out / "time_breakdown.png").exists()


def test_old_records_without_the_fields_give_no_calibration_rows():
    old = record()
    del old["robots"]["distance_m"]
    groups = group([old])
    assert calibration_table(groups) == []
    assert time_breakdown_table(groups) == []
