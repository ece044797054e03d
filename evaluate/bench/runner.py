"""The benchmark's runner: the sections in order, the JSON object, the command line."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from acslam_env.cli_errors import program_name
from acslam_env.cli_settings import parse_env_settings

from .common import (
    FULL,
    QUICK,
    SECTIONS,
    WILLOW_YAML,
    Budget,
    load_average,
    machine_info,
    one_core,
    set_env_overrides,
)
from .decisions import bench_decisions
from .episodes import warm_up
from .figures import Report
from .lidar import bench_lidar
from .mapping import bench_mapping
from .maps import bench_maps
from .protocol import bench_protocol
from .rl import bench_rl
from .scaling import bench_scaling
from .sim import bench_sim
from .willow import bench_willow

SECTION_FUNCTIONS: dict[str, Callable[[Budget, Report], None]] = {
    "lidar": bench_lidar,
    "mapping": bench_mapping,
    "sim": bench_sim,
    "decisions": bench_decisions,
    "maps": bench_maps,
    "willow": bench_willow,
    "scaling": bench_scaling,
    "rl": bench_rl,
    "protocol": bench_protocol,
}


def run(
    quick: bool = False,
    sections: Sequence[str] = SECTIONS,
    out: Callable[[str], None] = print,
    willow_map: Path = WILLOW_YAML,
    env: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run the benchmark; returns the JSON object (see the module docstring). ``env``: settings
    every env of the run takes (``--env``)."""
    import acslam_env

    env = dict(env or {})
    acslam_env.parallel_env(**env)  # a bad setting fails here, before any figure
    set_env_overrides(env)
    budget = QUICK if quick else FULL
    report = Report(quick, out)
    started = time.perf_counter()
    with one_core() as cpu:
        machine = machine_info(cpu)
        out(
            f"acslam-env benchmark{' (--quick: shortened figures are marked *)' if quick else ''}"
            f"\n  {machine['cpu']}, {machine['cores']} cores, pinned to cpu {cpu}; python "
            f"{machine['python']}, numpy {machine['numpy']}, numba {machine['numba']}"
            + (f"\n  env settings: {' '.join(f'{k}={v}' for k, v in env.items())}" if env else "")
        )
        if set(sections) - {"lidar", "mapping", "willow"}:
            warm_up(budget, report)
        for name in SECTIONS:
            if name == "willow" and name in sections:
                bench_willow(budget, report, Path(willow_map))
            elif name in sections:
                SECTION_FUNCTIONS[name](budget, report)
    total = time.perf_counter() - started
    machine["load_average_at_end"] = load_average()
    out(
        f"\ntotal {total:.1f} s; load average {machine['load_average_at_start']} at the start, "
        f"{machine['load_average_at_end']} at the end ({machine['cores']} cores; the benchmark "
        "itself accounts for about 1, more means other work shared the machine)"
    )
    return {
        "benchmark": "acslam-env bench",
        "quick": quick,
        "machine": machine,
        "env": env,
        "settings": asdict(budget),
        "sections": list(sections),
        "total_s": total,
        "figures": {k: f.to_json() for k, f in report.figures.items()},
        "missing": report.missing,
        "share_by_method": report.methods,
    }


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"{program_name('evaluate')} bench",
        description=sys.modules[__package__].__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="fewer runs, shorter episodes (under a minute; the CI smoke test)",
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the figures here")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=SECTIONS,
        metavar="SECTION",
        help=f"run only these sections ({', '.join(SECTIONS)})",
    )
    parser.add_argument(
        "--willow-map",
        type=Path,
        default=WILLOW_YAML,
        metavar="YAML",
        help="map of the 1200 s episode (default: %(default)s)",
    )
    parser.add_argument(
        "--env",
        nargs="+",
        default=[],
        metavar="NAME=VALUE",
        help="env settings every episode of the sim, decisions, maps, scaling "
        "and willow sections takes, to measure a setting against the "
        "defaults, e.g. --env planner_resolution_m=0.2 "
        "pose_graph_solver=ldlt (a section's own settings win)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m evaluate bench ARGS``; returns the exit status."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    result = run(
        quick=args.quick,
        sections=args.only or SECTIONS,
        willow_map=args.willow_map,
        env=parse_env_settings(args.env),
    )
    if args.json is not None:
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(
                json.dumps(result, indent=2, allow_nan=False) + "\n", encoding="utf-8"
            )
        except OSError as err:
            print(f"error: cannot write {args.json}: {err}", file=sys.stderr)
            return 1
        print(f"json: {args.json}")
    return 0
