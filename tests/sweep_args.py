"""The tests' tiny sweeps as ``python -m evaluate`` arguments: the ``small`` preset, 2 robots,
async, one seed, in the calling process (``--workers 0``), no progress bar."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def tiny_sweep_args(
    *,
    maps: Sequence[str] = ("small",),
    methods: Sequence[str] = ("frontier",),
    seeds: int = 1,
    time_s: float | None = None,
    out: Path | None = None,
) -> list[str]:
    """The command line of a tiny sweep; ``--time`` [s] and ``--out`` only where given."""
    args = [
        "--maps",
        *maps,
        "--robots",
        "2",
        "--coordination",
        "async",
        "--methods",
        *methods,
        "--seeds",
        str(seeds),
        "--workers",
        "0",
        "--no-progress",
    ]
    if time_s is not None:
        args += ["--time", str(time_s)]
    if out is not None:
        args += ["--out", str(out)]
    return args
