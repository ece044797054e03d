"""A sweep's jobs: the grid of maps x robots x coordination x methods x seeds, checked before
anything runs (``build_jobs``), and the sweep's identity (``sweep_identity``: the values each
option takes over its jobs), which says whether an output folder already holds this sweep
(``evaluate.store.claim_folder``).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import policies
from acslam_env.config import EnvConfig
from acslam_env.env import load_world
from acslam_env.errors import ACSlamError, ConfigError
from acslam_env.world import OccupancyGrid, presets

from .episode import Job, jsonable, parse_method

COORDINATIONS = ("sync", "async")
# Env settings each job sets itself, and the option that gives them.
JOB_SETTINGS = {
    "map": "--maps",
    "num_robots": "--robots",
    "coordination": "--coordination",
    "max_time_s": "--time",
}


# ------------------------------------------------------------------------------- the grid
def map_label(spec: str) -> str:
    """Short name of a map: a preset's name, or a yaml's file stem."""
    return spec if spec in presets() else Path(spec).stem


def load_maps(specs: Sequence[str]) -> tuple[dict[str, OccupancyGrid], list[dict[str, str]]]:
    """Load every map; returns {spec: ground truth} of those that loaded, and one
    ``{"map", "error"}`` per map that did not, so the rest can still run."""
    worlds: dict[str, OccupancyGrid] = {}
    errors: list[dict[str, str]] = []
    for spec in specs:
        try:
            worlds[spec] = load_world(spec)
        except (ACSlamError, OSError, ValueError) as err:
            errors.append({"map": spec, "error": f"{type(err).__name__}: {err}"})
    return worlds, errors


def build_jobs(
    maps: Sequence[str],
    robots: Sequence[int],
    coordination: Sequence[str],
    methods: Sequence[str],
    seeds: int,
    time_s: float,
    env: dict[str, Any] | None = None,
) -> list[Job]:
    """Every combination, in a stable order (seed by seed); the first seed of each setting
    saves its map.

    Raises:
        ConfigError: an empty axis, a robot count below 1, a coordination other than sync or
            async, an unknown method, seeds < 1, time_s <= 0, or two maps with one label.
    """
    for name, axis in (
        ("maps", maps),
        ("robots", robots),
        ("coordination", coordination),
        ("methods", methods),
    ):
        if not axis:
            raise ConfigError(f"--{name} is empty: give at least one value")
    if seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, got {seeds}")
    if not time_s > 0:
        raise ConfigError(f"--time must be > 0 simulated seconds, got {time_s}")
    for n in robots:
        if int(n) != n or n < 1:
            raise ConfigError(f"--robots values must be integers >= 1, got {n}")
    for c in coordination:
        if c not in COORDINATIONS:
            raise ConfigError(f"--coordination {c!r}: allowed: {', '.join(COORDINATIONS)}")
    env = dict(env or {})
    owned = sorted(set(env) & set(JOB_SETTINGS))
    if owned:
        raise ConfigError(f"--env {owned[0]}: set by {JOB_SETTINGS[owned[0]]} instead")
    EnvConfig.from_kwargs(**env)  # an unknown setting or a bad value fails here, not per episode
    for spec in methods:
        name, _ = parse_method(spec)
        if name not in policies.available():
            raise ConfigError(
                f"--methods {spec!r}: unknown coordinator {name!r}; available: "
                f"{', '.join(policies.available())}"
            )
    labels = Counter(map_label(m) for m in maps)
    twice = [label for label, n in labels.items() if n > 1]
    if twice:
        raise ConfigError(
            f"--maps: two maps share the name {twice[0]!r}; give each map once, "
            "with distinct file names"
        )
    first_seed = 0
    # Seeds outermost: a sweep stopped early holds every setting with about as many seeds.
    return [
        Job(
            m,
            map_label(m),
            int(r),
            c,
            method,
            seed,
            float(time_s),
            dict(env),
            save_map=seed == first_seed,
        )
        for seed in range(seeds)
        for m in maps
        for r in robots
        for c in coordination
        for method in methods
    ]


# -------------------------------------------------------------------- the sweep identity
IDENTITY_OPTIONS = {
    "maps": "--maps",
    "robots": "--robots",
    "coordination": "--coordination",
    "methods": "--methods",
    "seeds": "--seeds",
    "time_s": "--time",
    "env": "--env",
}


def map_identity(spec: str) -> str:
    """A map as the identity holds it: a preset's name, or the yaml's absolute path."""
    return spec if spec in presets() else str(Path(spec).resolve())


def sweep_identity(jobs: Sequence[Job]) -> dict[str, Any]:
    """What makes a sweep this sweep: the values each option takes over its jobs (maps,
    robot counts, coordinations, methods, seeds, time [s], env settings), each sorted, so the
    order options were given in does not matter. The code version is not part of it."""
    envs = {json.dumps(jsonable(j.env), sort_keys=True): j.env for j in jobs}
    return {
        "maps": sorted({map_identity(j.map) for j in jobs}),
        "robots": sorted({j.robots for j in jobs}),
        "coordination": sorted({j.coordination for j in jobs}),
        "methods": sorted({j.method for j in jobs}),
        "seeds": sorted({j.seed for j in jobs}),
        "time_s": sorted({float(j.time_s) for j in jobs}),
        "env": [jsonable(envs[k]) for k in sorted(envs)],
    }


def describe_values(name: str, values: list[Any]) -> str:
    """An identity option's values in words: ``0-2``, ``300 s``, ``unknown_cost=3``."""
    if name == "seeds" and values and values == list(range(values[0], values[-1] + 1)):
        return f"{values[0]}-{values[-1]}" if len(values) > 1 else str(values[0])
    if name == "time_s":
        return ", ".join(f"{v:g} s" for v in values)
    if name == "env":
        texts = [
            ", ".join(f"{k}={json.dumps(v)}" for k, v in sorted(env.items())) or "defaults"
            for env in values
        ]
        return "; ".join(texts)
    if name == "maps":
        return ", ".join(map_label(v) if v in presets() else v for v in values)
    return ", ".join(str(v) for v in values)


def identity_differences(here: dict[str, Any], there: dict[str, Any]) -> list[str]:
    """``"time_s: 20 s here, 300 s in the folder"`` for each option that differs."""
    return [
        f"{IDENTITY_OPTIONS.get(name, name)}: {describe_values(name, here.get(name, []))} "
        f"here, {describe_values(name, there.get(name, []))} in the folder"
        for name in IDENTITY_OPTIONS
        if here.get(name) != there.get(name)
    ]
