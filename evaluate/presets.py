"""The sweeps ``python -m evaluate`` knows by name, in one place.

- ``quick`` (the default): the built-in ``hospital`` floor plan, 3 robots, sync and async, the
  paper's three methods, 3 seeds of 300 simulated seconds: about 2-3 minutes with 2 workers on a
  2-core machine, and at 300 s the methods are still apart (later they all near the same
  coverage on this small map).
- ``paper``: the protocol of Ahmed et al. (MFI 2024, Sec. IV) on the paper's ROS system as its
  code runs (``profile="ahmed2024"``, every value with its source in ``acslam_env.profiles()``:
  the server's cost per request and per point, one request at a time, the merge timeout,
  0.35 m/s robots, the launch files' start poses, Placed's candidate pipeline and controller,
  Karto's sequential scan matcher): Willow Garage and the AWS hospital (the shipped
  ``willow_garage`` and ``aws_hospital`` maps), 2 and 3 robots, sync and async, 15 seeds of
  1200 s, five methods: ``acslam`` with the paper's PER_UNK = 60 %, RAD = 1 m, MIN_PTS = 0,
  MAX_PTS = 10 (``policies.management.PAPER_MANAGEMENT``); the paper's baselines as its code
  ran them, ``mags:candidates=merged`` (MAGS on the merged list of all robots) and
  ``explore_lite`` (its Frontier, retargeting every 3 s); and this package's own versions of
  them, ``mags`` (each robot on its own frontiers) and ``frontier`` (Yamauchi's nearest).

Every field can be overridden from the command line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from acslam_env.errors import ConfigError


@dataclass(frozen=True)
class SweepPreset:
    """A named grid of episodes: maps x robots x coordination x methods x seeds.

    Attributes:
        maps: preset names or map_server yaml paths.
        robots: robot counts.
        coordination: "sync" and/or "async".
        methods: coordinator specs, ``name`` or ``name:PATH`` (``policies.make(name, path=PATH)``).
        seeds: number of seeds, 0 .. seeds-1.
        time_s: simulated length of an episode [s].
        env: further env settings (``acslam_env.parallel_env`` keywords) for every episode.
    """

    name: str
    maps: tuple[str, ...]
    robots: tuple[int, ...]
    coordination: tuple[str, ...]
    methods: tuple[str, ...]
    seeds: int
    time_s: float
    env: dict[str, Any] = field(default_factory=dict)


PAPER_METHODS = ("frontier", "mags", "acslam")

PRESETS: dict[str, SweepPreset] = {
    "quick": SweepPreset(
        "quick",
        maps=("hospital",),
        robots=(3,),
        coordination=("sync", "async"),
        methods=PAPER_METHODS,
        seeds=3,
        time_s=300.0,
    ),
    "paper": SweepPreset(
        "paper",
        maps=("willow_garage", "aws_hospital"),
        robots=(2, 3),
        coordination=("sync", "async"),
        methods=("frontier", "explore_lite", "mags", "mags:candidates=merged", "acslam"),
        seeds=15,
        time_s=1200.0,
        env={"profile": "ahmed2024"},
    ),
}


def get_preset(name: str) -> SweepPreset:
    """The preset ``name``; a ``ConfigError`` naming the valid ones otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(
            f"unknown sweep preset {name!r}; valid presets: {', '.join(PRESETS)}"
        ) from None
