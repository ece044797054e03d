"""``python -m evaluate``: run coordinators on maps, measure them as the paper does, and write
a report.

    python -m evaluate [PRESET] [--maps ...] [--robots 2 3] [--coordination sync async]
                       [--methods frontier mags acslam ...] [--seeds N] [--time S]
                       [--env NAME=VALUE ...] [--workers N] [--backend local|ray]
                       [--ray-address ADDR] [--out DIR] [--append]
    python -m evaluate report DIR           rebuild DIR/report.md from DIR/episodes.jsonl
                                            (+ sweep.json and map_images/ when there)
    python -m evaluate bench [...]          the speed benchmark (evaluate.bench)
    python -m evaluate demo [...]           one short demo episode (evaluate.demo)
    python -m evaluate soak [...]           many episodes under the invariant checks, the
                                            memory watched (evaluate.soak)
    python -m evaluate slam_benchmark [...] ATE with and without loop closures, optimiser and
                                            D-optimality timings (evaluate.slam_benchmark)
    python -m evaluate pose_graph_backends [...]
                                            the pose-graph optimiser against GTSAM's batch LM
                                            and iSAM2 on an episode's graphs
                                            (evaluate.pose_graph_backends)
    python -m evaluate loop_closure_frames [...]
                                            a robot's map before and after its largest loop
                                            closure (evaluate.loop_closure_frames)
    python -m evaluate maps [MAP ...]       ground-truth floor plans to PNG (evaluate.floor_plans)
    python -m evaluate replay [...]         a GIF or MP4 of one episode (evaluate.replay)

Every subcommand takes ``--help``.

PRESET is ``quick`` (the default, a few minutes) or ``paper`` (the paper's protocol); see
``evaluate.presets``. Options given override the preset's values. A method is NAME, NAME:PATH
(a trained model: ``rl:models/x.zip``) or NAME:KEY=VALUE[,KEY=VALUE...] (keywords of
``policies.make``, VALUE read as JSON, else as a string: ``mags:candidates=merged``,
``acslam:max_pts=5,per_unk=0.6``).

Output: ``--out``, or by default ``out/evaluate/PRESET`` for the preset's own sweep and
``out/evaluate/PRESET-MAPS-HASH`` for any other (HASH: of the sweep's identity), so two
different sweeps never share a default folder. The same command run again resumes: episodes
already in ``OUT/episodes.jsonl`` are skipped. A folder holds one sweep: a different sweep
(other maps, robots, coordinations, methods, seeds, time or env settings) run into an --out
that holds another is refused, naming what differs, unless ``--append`` is given.

Exit status: 0 every episode of the sweep ran; 1 the output could not be written; 2 a bad
setting or command line; 3 some episodes of the sweep failed (recorded in episodes.jsonl,
left out of the report); 4 every episode failed; 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from acslam_env.cli_errors import program_name, run_command
from acslam_env.cli_settings import parse_env_settings
from acslam_env.errors import ACSlamError, ConfigError

from .jobs import COORDINATIONS, IDENTITY_OPTIONS, build_jobs, load_maps, sweep_identity
from .presets import PRESETS, get_preset
from .store import EpisodeLog, OutputError, default_out_dir
from .sweep import BACKENDS, run_sweep

# Subcommands that are a module's ``main(argv)`` (it returns the exit status, or None for 0),
# named under this package's name as imported (evaluate, or acslam_evaluate once installed).
MODULE_SUBCOMMANDS = {
    **{
        name: f"{__package__}.{name}"
        for name in (
            "bench",
            "demo",
            "replay",
            "soak",
            "slam_benchmark",
            "pose_graph_backends",
            "loop_closure_frames",
        )
    },
    "maps": f"{__package__}.floor_plans",
}
SUBCOMMANDS = ("report", *MODULE_SUBCOMMANDS)
EXIT_SOME_FAILED, EXIT_ALL_FAILED = 3, 4  # some / every episode of the sweep failed


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=program_name("evaluate"),
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "preset",
        nargs="?",
        default="quick",
        choices=tuple(PRESETS),
        help="sweep preset (default: quick)",
    )
    quick = get_preset("quick")
    parser.add_argument(
        "--maps",
        nargs="+",
        help="preset names or map_server yaml paths "
        f"(default: the preset's; quick: {' '.join(quick.maps)})",
    )
    parser.add_argument(
        "--robots",
        nargs="+",
        type=int,
        help=f"robot counts (default: the preset's; quick: {' '.join(map(str, quick.robots))})",
    )
    parser.add_argument(
        "--coordination",
        nargs="+",
        choices=COORDINATIONS,
        help="default: the preset's; quick: " + " ".join(quick.coordination),
    )
    parser.add_argument(
        "--methods",
        nargs="+",
        help="coordinators: NAME, NAME:PATH (policies.make(NAME, path=PATH)) "
        "or NAME:KEY=VALUE[,KEY=VALUE] (policies.make(NAME, KEY=VALUE), "
        "e.g. mags:candidates=merged; default: the preset's; quick: "
        f"{' '.join(quick.methods)})",
    )
    parser.add_argument(
        "--seeds",
        type=int,
        help=f"number of seeds (0 .. N-1; default: the preset's; quick: {quick.seeds})",
    )
    parser.add_argument(
        "--time",
        type=float,
        dest="time_s",
        help=f"simulated seconds per episode (default: the preset's; quick: {quick.time_s:g})",
    )
    parser.add_argument(
        "--env",
        nargs="+",
        metavar="NAME=VALUE",
        help="env settings for every episode (acslam_env.parallel_env keywords; "
        "VALUE read as JSON, else as a string), over the preset's, e.g. "
        "--env unknown_cost=3 "
        '\'frontier_detectors=["opencv","rrt_global"]\'',
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="worker processes (0: run in this process); with --backend ray "
        "the most episodes in flight (default: %(default)s)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local worker processes, or a Ray cluster (pip install ray)",
    )
    parser.add_argument("--ray-address", help="Ray cluster address (default: start Ray locally)")
    parser.add_argument(
        "--retry-failed", action="store_true", help="run again the episodes recorded as failed"
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="output folder (default: out/evaluate/PRESET "
        "for the preset's own sweep, else out/evaluate/PRESET-MAPS-HASH)",
    )
    parser.add_argument(
        "--append",
        action="store_true",
        help="run this sweep into an --out that holds another sweep (without "
        "it, that is an error); the report keeps their rows apart",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in SUBCOMMANDS:
        return _subcommand(argv[0], argv[1:])
    args = _parser().parse_args(argv)
    return run_command(
        lambda: _sweep(args, argv),
        output=(OutputError,),
        interrupted="interrupted: the finished episodes are kept; run the same "
        "command again to resume.",
    )


def _subcommand(name: str, rest: list[str]) -> int:
    if name in MODULE_SUBCOMMANDS:
        return run_command(lambda: _run_module(MODULE_SUBCOMMANDS[name], rest))
    parser = argparse.ArgumentParser(
        prog=f"{program_name('evaluate')} report",
        description="Rebuild DIR/report.md and its figures from DIR/episodes.jsonl.",
    )
    parser.add_argument("dir", type=Path)
    args = parser.parse_args(rest)
    from .report import build_report

    return run_command(lambda: print(f"report: {build_report(args.dir)}"))


def _run_module(module_name: str, rest: list[str]) -> int | None:
    """``module_name.main(rest)``: its exit status."""
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name != module_name:
            raise
        raise ConfigError(f"{module_name} is not in this checkout") from None
    return module.main(rest)


def _sweep(args: argparse.Namespace, argv: list[str]) -> int:
    from .report import build_report

    preset = get_preset(args.preset)
    maps = args.maps or list(preset.maps)
    worlds, map_errors = load_maps(maps)
    for problem in map_errors:
        print(f"map {problem['map']!r} left out: {problem['error']}", file=sys.stderr)
    if not worlds:
        raise ACSlamError("no map loaded; nothing to run (see the reasons above)")
    jobs = build_jobs(
        [m for m in maps if m in worlds],
        args.robots or preset.robots,
        args.coordination or preset.coordination,
        args.methods or preset.methods,
        preset.seeds if args.seeds is None else args.seeds,
        preset.time_s if args.time_s is None else args.time_s,
        {**preset.env, **parse_env_settings(args.env or [])},
    )
    out = args.out or default_out_dir(
        preset.name,
        sweep_identity(jobs),
        sweep_identity(
            build_jobs(
                list(preset.maps),
                preset.robots,
                preset.coordination,
                preset.methods,
                preset.seeds,
                preset.time_s,
                dict(preset.env),
            )
        ),
    )
    given = [flag for name, flag in IDENTITY_OPTIONS.items() if getattr(args, name) is not None]
    about = {"preset": preset.name, "options_given": given, "argv": argv, "map_errors": map_errors}
    print(
        f"{len(jobs)} episodes ({preset.name}) into {out}, {args.workers} worker(s)",
        file=sys.stderr,
    )
    summary = run_sweep(
        jobs,
        out,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        retry_failed=args.retry_failed,
        progress=not args.no_progress,
        log=lambda text: print(text, file=sys.stderr),
        append=args.append,
        about=about,
        truths={j.map_label: worlds[j.map].cells for j in jobs},
    )
    print(
        f"{summary.ran} episodes run ({summary.failed} failed), {summary.skipped} already done",
        file=sys.stderr,
    )
    path = build_report(out)
    print(f"report: {path}")
    return _failure_status(jobs, out)


def _failure_status(jobs: Sequence, out: Path) -> int:
    """0, or ``EXIT_SOME_FAILED`` / ``EXIT_ALL_FAILED`` (with an error line) when some / every
    episode of the sweep is recorded as failed in ``out``."""
    records = EpisodeLog(out).read().records
    failed = sum(records.get(job.key, {}).get("status") != "ok" for job in jobs)
    if not failed:
        return 0
    every = failed == len(jobs)
    print(
        f"error: {'every one' if every else f'{failed}'} of the sweep's {len(jobs)} episodes "
        f"failed (their errors are in {out / 'episodes.jsonl'}; --retry-failed runs them "
        "again)",
        file=sys.stderr,
    )
    return EXIT_ALL_FAILED if every else EXIT_SOME_FAILED
