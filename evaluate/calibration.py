"""The calibration figures: a sweep's episodes set beside the public runs of the paper's ROS
system (issue 27, the ``ahmed2024`` profile).

``PUBLIC_RUNS`` is the table of ``shared/reference/ahmed2024-real-system.md``, section
"Observed behaviour of the real runs (calibration figures)": the public repository's test runs
on Willow Garage (async 2R: 4 runs, async 3R: 3, sync 2R: 1, sync 3R: 2), per 1000 s of wall
clock. The functions below compute the same figures from the records of one setting (one row of
``evaluate.records.group``), per 1000 s of the episode's simulated time (``metrics.time_s``),
each per episode and then summarised over the episodes as a ``Spread`` (mean, lowest,
highest), as the reference gives the range over its runs:

- ``distance_per_robot``: the mean over the robots of ``robots.distance_m`` [m / 1000 s].
- ``team_requests``: ``metrics.requests``, the requests of the whole team that used the server
  (timed-out merges included) [/ 1000 s].
- ``sync_rounds``: the rounds of a sync episode [/ 1000 s]. A round is the requests of one
  decision time. In sync mode every robot is idle at each decision and the coordinator serves
  them all, one after another in agent order (``policies.base``: every robot is served in
  sync mode), so the management lists (one entry per request served, ``evaluate.episode``)
  fall into consecutive blocks of ``num_robots`` entries, one block per decision; a block is a
  round when at least one of its requests used the server (it evaluated points,
  ``points_after`` > 0, or its merge timed out), as ``metrics.requests`` counts them. Without
  management records the rounds are not known (None).
- ``points_per_request``: the median of ``points_before`` / ``points_after`` over the requests
  that used the server (the same requests; a timed-out one has no point after), as the real
  logs hold one entry per request [points].
- ``merge_timeout_share``: ``metrics.merge_timeouts`` / ``metrics.requests`` [%].

``compare`` says whether a figure is within the public range: the reference prints whole
numbers, so a figure within half a unit of its range's ends is "in", else "above" or "below".

The time breakdown: each record's ``robots.activity_s`` {activity: [seconds per robot]}, the
activities of ``ACTIVITIES``, which per robot sum to the episode's time; ``activity_shares``
gives the mean share of the robots' time spent in each, per setting.

Records without the fields a figure needs (``has_rates``, ``has_breakdown``: those written
before the fields existed) are left out of it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from acslam_env.robot import ACTIVITIES  # what each robot's time went to (records)

PER_S = 1000.0  # [s] the figures are per this much time, as the reference's
PUBLIC_MAP = "willow_garage"  # the map of the public runs

# The figures (names, in the report's order) and their units.
FIGURES = {
    "distance_per_robot_m": "m / 1000 s",
    "requests": "/ 1000 s",
    "rounds": "/ 1000 s",
    "points_before": "points, median",
    "points_after": "points, median",
    "merge_timeouts_pct": "% of requests",
}

# shared/reference/ahmed2024-real-system.md, "Observed behaviour of the real runs (calibration
# figures)", Willow Garage, per 1000 s of wall clock: (lo, hi) over the runs, a single value as
# (v, v). Sync runs give rounds, not requests (the table's "requests, whole team (sync:
# rounds)"), so their entry is "rounds".
PUBLIC_RUNS: dict[tuple[int, str], dict[str, tuple[float, float]]] = {
    (2, "async"): {
        "distance_per_robot_m": (67.0, 74.0),  # mean 71
        "requests": (22.0, 31.0),
        "points_before": (36.0, 50.0),
        "points_after": (2.0, 6.0),
        "merge_timeouts_pct": (8.0, 38.0),
    },
    (3, "async"): {
        "distance_per_robot_m": (48.0, 65.0),  # mean 58
        "requests": (22.0, 38.0),
        "points_before": (36.0, 55.0),
        "points_after": (4.0, 7.0),
        "merge_timeouts_pct": (5.0, 41.0),
    },
    (2, "sync"): {
        "distance_per_robot_m": (20.0, 20.0),
        "rounds": (8.0, 8.0),
        "points_before": (18.0, 18.0),
        "points_after": (3.0, 3.0),
        "merge_timeouts_pct": (0.0, 0.0),
    },
    (3, "sync"): {
        "distance_per_robot_m": (41.0, 41.0),
        "rounds": (5.0, 5.0),
        "points_before": (33.0, 39.0),
        "points_after": (10.0, 10.0),
        "merge_timeouts_pct": (0.0, 0.0),
    },
}
# The number of public runs behind each entry (the same section's "runs" column).
PUBLIC_RUN_COUNTS = {(2, "async"): 4, (3, "async"): 3, (2, "sync"): 1, (3, "sync"): 2}
# The mean distance the reference gives beside its ranges [m / 1000 s].
PUBLIC_DISTANCE_MEANS = {(2, "async"): 71.0, (3, "async"): 58.0}

ROUNDING = 0.5  # the reference's figures are whole numbers: half a unit either side


@dataclass(frozen=True)
class Spread:
    """A figure over the episodes of one setting: mean, lowest and highest value, count."""

    mean: float
    lo: float
    hi: float
    n: int


def spread(values: Sequence[float | None]) -> Spread | None:
    """The ``Spread`` of the finite values; None when there is none."""
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    if not v:
        return None
    return Spread(float(np.mean(v)), min(v), max(v), len(v))


# ------------------------------------------------------------------------ per record
def has_rates(record: dict) -> bool:
    """Whether the record holds what the rates need: ``metrics.requests``,
    ``metrics.merge_timeouts``, a positive ``metrics.time_s`` and ``robots.distance_m``."""
    metrics = record.get("metrics") or {}
    distances = (record.get("robots") or {}).get("distance_m")
    time_s = metrics.get("time_s")
    return (
        metrics.get("requests") is not None
        and metrics.get("merge_timeouts") is not None
        and isinstance(time_s, (int, float))
        and time_s > 0
        and bool(distances)
    )


def has_breakdown(record: dict) -> bool:
    """Whether the record holds the robots' time breakdown (``robots.activity_s``)."""
    return bool((record.get("robots") or {}).get("activity_s"))


def _per_ks(value: float, record: dict) -> float:
    """``value`` per ``PER_S`` of the episode's simulated time."""
    return value * PER_S / record["metrics"]["time_s"]


def _used_server(management: dict) -> list[bool]:
    """Per management entry: the request used the server (evaluated points, or its merge
    timed out)."""
    timeouts = management.get("merge_timeout") or [False] * len(management["points_after"])
    return [
        after > 0 or bool(out)
        for after, out in zip(management["points_after"], timeouts, strict=True)
    ]


def rounds(record: dict) -> int | None:
    """The rounds of a sync episode: blocks of ``num_robots`` consecutive management entries
    (one decision each) with at least one request that used the server; None for an async
    episode or one without management records."""
    management = record.get("management")
    if record["job"]["coordination"] != "sync" or not management:
        return None
    used = _used_server(management)
    n = record["job"]["robots"]
    return sum(any(used[i : i + n]) for i in range(0, len(used), n))


def _median_points(record: dict, name: str) -> float | None:
    management = record.get("management")
    if not management:
        return None
    values = [v for v, u in zip(management[name], _used_server(management), strict=True) if u]
    return float(np.median(values)) if values else None


def profile_of(record: dict) -> str:
    """The profile the episode ran with (its full settings, else the job's), "default"
    when neither names one."""
    env = (record.get("settings") or {}).get("env") or record["job"].get("env") or {}
    return str(env.get("profile") or "default")


# ------------------------------------------------------------------------ per setting
def _rated(records: Sequence[dict]) -> list[dict]:
    return [r for r in records if has_rates(r)]


def distance_per_robot(records: Sequence[dict]) -> Spread | None:
    """Distance per robot [m / 1000 s]: each episode's mean over its robots."""
    return spread([_per_ks(float(np.mean(r["robots"]["distance_m"])), r) for r in _rated(records)])


def team_requests(records: Sequence[dict]) -> Spread | None:
    """Requests of the whole team that used the server [/ 1000 s]."""
    return spread([_per_ks(r["metrics"]["requests"], r) for r in _rated(records)])


def sync_rounds(records: Sequence[dict]) -> Spread | None:
    """Rounds of the sync episodes [/ 1000 s] (``rounds``); None when none is known."""
    counts = [(rounds(r), r) for r in _rated(records)]
    return spread([_per_ks(c, r) for c, r in counts if c is not None])


def points_per_request(records: Sequence[dict], name: str) -> Spread | None:
    """Each episode's median of ``name`` ("points_before" or "points_after") over its requests
    that used the server [points]; None without management records."""
    return spread([_median_points(r, name) for r in _rated(records)])


def merge_timeout_share(records: Sequence[dict]) -> Spread | None:
    """Merge timeouts as a share of the team's requests [%]; episodes without a request are
    left out."""
    return spread(
        [
            100.0 * r["metrics"]["merge_timeouts"] / r["metrics"]["requests"]
            for r in _rated(records)
            if r["metrics"]["requests"] > 0
        ]
    )


def figures(records: Sequence[dict]) -> dict[str, Spread | None] | None:
    """Every figure of ``FIGURES`` for the records of one setting; None when no record holds
    what the rates need."""
    if not _rated(records):
        return None
    return {
        "distance_per_robot_m": distance_per_robot(records),
        "requests": team_requests(records),
        "rounds": sync_rounds(records),
        "points_before": points_per_request(records, "points_before"),
        "points_after": points_per_request(records, "points_after"),
        "merge_timeouts_pct": merge_timeout_share(records),
    }


def public_runs(
    map_label: str, robots: int, coordination: str
) -> dict[str, tuple[float, float]] | None:
    """The public runs' ranges for a setting: only on Willow Garage, for the robot counts and
    coordinations they ran."""
    if map_label != PUBLIC_MAP:
        return None
    return PUBLIC_RUNS.get((robots, coordination))


def compare(value: float, public: tuple[float, float]) -> str:
    """Whether ``value`` is "in", "above" or "below" the public range (``ROUNDING`` either
    side)."""
    lo, hi = public
    if value < lo - ROUNDING:
        return "below"
    if value >= hi + ROUNDING:
        return "above"
    return "in"


# ------------------------------------------------------------------------ time breakdown
def activity_shares(records: Sequence[dict]) -> dict[str, float] | None:
    """The mean share of the robots' time [0-1] spent in each activity, over the episodes
    that hold the breakdown (per episode: each activity's seconds summed over the robots,
    over all the robots' seconds); ``ACTIVITIES`` first, in their order, then any other
    activity a record holds; None when no record holds it."""
    shares: list[dict[str, float]] = []
    for record in records:
        if not has_breakdown(record):
            continue
        seconds: dict[str, Any] = record["robots"]["activity_s"]
        totals = {name: float(np.sum(per_robot)) for name, per_robot in seconds.items()}
        total = sum(totals.values())
        if total > 0:
            shares.append({name: s / total for name, s in totals.items()})
    if not shares:
        return None
    names = [*ACTIVITIES, *sorted({n for s in shares for n in s} - set(ACTIVITIES))]
    return {name: float(np.mean([s.get(name, 0.0) for s in shares])) for name in names}
