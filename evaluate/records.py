"""The records of a sweep's folder, loaded (``load``) and grouped into the report's rows
(``group``).

Rows: one per setting (map, robots, coordination, and every other setting that differs between
the folder's episodes: time, env settings; see ``group``) and method, so two sweeps run into one
folder (``--append``) never pool into one row. Also the frontier-management records of the
episodes that have one, pooled over their requests.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acslam_env.config import EnvConfig

from .paper_numbers import PAPER_ORDER, points_reduction
from .statistics import finite
from .store import SWEEP_FILE, EpisodeLog

# Every env setting's default, through JSON as records hold them.
_SETTING_DEFAULTS = json.loads(
    json.dumps({f.name: f.default for f in dataclasses.fields(EnvConfig)}, default=list)
)
# Settings that are axes of every table, not variants.
AXES = ("map", "num_robots", "coordination", "max_time_s")
# An env setting the episode's method declared (``settings.method_env``): not a variant.
DECLARED = "(the method's)"

# (map, robots, coordination, variant, method); the variant names the settings that differ
# between the folder's episodes ("" when none do), so that no two of them share a row.
Key = tuple[str, int, str, str, str]


def load(out_dir: Path) -> tuple[list[dict], list[dict], list[str], dict[str, Any]]:
    """(ok records, failed records, warnings, sweep.json or {}) of an output folder."""
    contents = EpisodeLog(out_dir).read()
    records = list(contents.records.values())
    ok = [r for r in records if r.get("status") == "ok"]
    failed = [r for r in records if r.get("status") != "ok"]
    meta: dict[str, Any] = {}
    sweep_path = Path(out_dir) / SWEEP_FILE
    if sweep_path.exists():
        try:
            meta = json.loads(sweep_path.read_text())
        except ValueError:
            contents.warnings.append(f"{sweep_path} is not JSON; ignored")
    return ok, failed, contents.warnings, meta


def _env_settings(record: dict) -> dict[str, str]:
    """The settings an episode ran with beyond the table's axes, as JSON texts: its time and
    every env setting (the full config the record holds, else the job's overrides), but those
    its method declared (``settings.method_env``) are ``DECLARED``: they belong to the method,
    so they do not split its episodes from the other methods' of the same setting
    (``_varying`` passes them over; ``what_ran`` lists them)."""
    job = record["job"]
    settings = record.get("settings") or {}
    env = settings.get("env") or job.get("env") or {}
    if settings.get("env"):
        # A full config written before a setting existed ran as its default does (each new
        # setting's default keeps the behaviour it had), so it does not split the rows.
        env = {**_SETTING_DEFAULTS, **env}
    own = settings.get("method_env") or {}
    return {
        "time_s": f"{job['time_s']:g}",
        **{
            k: DECLARED if k in own else json.dumps(v, sort_keys=True)
            for k, v in env.items()
            if k not in AXES
        },
    }


def _method_settings(record: dict) -> dict[str, str]:
    """The coordinator's parameters, but its seed (which follows the episode's)."""
    params = (record.get("settings") or {}).get("method") or {}
    return {k: json.dumps(v, sort_keys=True) for k, v in params.items() if k != "seed"}


def _varying(records: Sequence[dict], settings_of: Callable[[dict], dict[str, str]]) -> list[str]:
    """The names of the settings whose values are not the same in all ``records``."""
    settings = [settings_of(r) for r in records]
    names = set().union(*settings) if settings else set()
    varying = [n for n in names if len({s.get(n, "?") for s in settings} - {DECLARED}) > 1]
    return sorted(varying, key=lambda n: (n != "time_s", n))


def _describe(settings: dict[str, str], names: Sequence[str]) -> str:
    return ", ".join(f"{n}={settings.get(n, '?')}" for n in names)


def group(records: Sequence[dict]) -> dict[Key, list[dict]]:
    """Records by (map, robots, coordination, variant, method), seeds in order. The variant
    names every setting that differs between the records (time, env settings); a method
    whose parameters differ between its records gets them in its name."""
    env_names = _varying(records, _env_settings)
    by_method: dict[str, list[dict]] = defaultdict(list)
    for record in records:
        by_method[record["job"]["method"]].append(record)
    param_names = {m: _varying(rs, _method_settings) for m, rs in by_method.items()}
    keyed = []
    for record in records:
        job = record["job"]
        method = job["method"]
        if param_names[method]:
            method += f" ({_describe(_method_settings(record), param_names[method])})"
        key = (
            job["map_label"],
            job["robots"],
            job["coordination"],
            _describe(_env_settings(record), env_names),
            method,
        )
        keyed.append((key, job["seed"], record))
    groups: dict[Key, list[dict]] = defaultdict(list)
    for key, _, record in sorted(keyed, key=lambda item: item[:2]):
        groups[key].append(record)
    return dict(groups)


def method_order(methods: Sequence[str]) -> list[str]:
    """The paper's methods first, in its order, then the others sorted."""
    present = set(methods)
    return [m for m in PAPER_ORDER if m in present] + sorted(present - set(PAPER_ORDER))


def values_of(records: Sequence[dict], name: str) -> list[float]:
    return [r["metrics"].get(name) for r in records]


def mean_of(groups: dict[Key, list[dict]], key: Key, name: str) -> float:
    values = finite(values_of(groups.get(key, []), name))
    return float(np.mean(values)) if values else math.nan


def setting_keys(groups: dict[Key, list[dict]]) -> list[tuple[str, int, str, str]]:
    """The settings (a key less its method), sorted."""
    return sorted({k[:-1] for k in groups})


def pooled(managed: Sequence[dict], name: str, answered_only: bool = False) -> list[float]:
    """``name`` of every request, pooled; ``answered_only``: leaving out the requests whose
    merge-points call timed out (they are logged with PER_UNK = RAD = 0, as the real runs)."""
    if not answered_only:
        return [v for m in managed for v in m[name]]
    return [
        v
        for m in managed
        for v, out in zip(m[name], m.get("merge_timeout") or [False] * len(m[name]), strict=True)
        if not out
    ]


def count_timed_out(managed: Sequence[dict]) -> int:
    return sum(bool(out) for m in managed for out in (m.get("merge_timeout") or []))


def management_records(records: Sequence[dict]) -> list[dict]:
    """The frontier-management records of the episodes that have one."""
    return [r["management"] for r in records if r.get("management")]


def points_cut(managed: Sequence[dict]) -> float | None:
    """Share of the points management removed, pooled over requests; None without points."""
    before = pooled(managed, "points_before")
    return points_reduction(before, pooled(managed, "points_after")) if sum(before) else None
