"""Training RL coordinators for acslam_env with Stable-Baselines3, run from a checkout:

    python -m train ppo|central --map PRESET_OR_YAML ... --robots N --coordination sync|async \\
        --timesteps T --seed S --out DIR [--resume]
    python -m train plot DIR [--png FILE]
    python -m train baselines DIR METHOD [METHOD ...]

- ``ppo``: decentralised, parameter sharing: the ParallelEnv through SuperSuit, SB3 ``PPO``, one
  candidate-scoring policy (``policies.rl.network.CandidatePolicy``) for every robot. Busy robots
  may only WAIT, so their samples carry no policy gradient (see ``policies.rl.network``).
- ``central``: the server's policy: ``acslam_env.wrappers.CentralEnv``, sb3-contrib
  ``MaskablePPO`` with ``MaskableCandidatePolicy``.

The output folder holds ``settings.json``, ``model.zip`` (loads as
``policies.make("rl", path=...)``), ``checkpoints/``, ``tb/<run name>/`` (TensorBoard:
``charts/``, ``losses/``, ``eval/``), ``eval.csv`` (held-out episodes), ``baselines.csv``,
``episodes.csv`` (training episodes), ``progress.csv`` and ``learning_curve.png``.
``baselines`` runs coordinators (method specs as ``python -m evaluate --methods`` takes them:
``acslam``, ``acslam:max_pts=5``, ``rl:PATH`` for another model) on a run's
held-out episodes, the run's own env settings, into its ``baselines.csv``: the reference lines
of its learning curve, also for a run that was started without ``--eval-baselines``.
``python -m train --help`` lists every setting (``python -m train plot --help`` the plot's).
A bad setting prints one ``error: ...`` line and exits with status 2, as ``python -m evaluate``
does. An ``--out`` that holds a run is refused, naming what differs, unless ``--resume`` (the
same run, from its latest checkpoint; the final model is one) or ``--overwrite`` (its files
deleted first) is given (``train.run_folder``). Needs the rl extra: ``pip install -e ".[rl]"``.
After a ``pip install``, ``acslam-train`` runs this from any directory (this package installs
as ``acslam_train``, never as a top-level ``train``).
"""

import sys

from acslam_env.cli_errors import program_name, run_command
from acslam_env.errors import ConfigError

from .settings import Settings, parse

__all__ = ["Settings", "main", "parse"]


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit status.

    A bad setting (any ``acslam_env.ACSlamError``) prints one ``error: ...`` line and returns
    2; a run folder ``plot`` cannot read, 1 (``acslam_env.cli_errors``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["plot"]:
        return _plot(args[1:])
    if args[:1] == ["baselines"]:
        return _baselines(args[1:])
    return run_command(
        lambda: _train(args),
        interrupted="interrupted: the checkpoints so far are kept; --resume "
        "continues from the latest.",
    )


def _train(args: list[str]) -> None:
    settings, given = parse(args)
    try:
        from .run import train
    except ImportError as err:
        raise ConfigError(
            f"python -m train needs the rl extra (torch, stable-baselines3, "
            f"sb3-contrib, supersuit): pip install 'acslam-env[rl]' (from a "
            f"checkout: pip install -e '.[rl]'; {err})"
        ) from err
    train(settings, given)


def _plot(args: list[str]) -> int:
    import argparse
    from pathlib import Path

    parser = argparse.ArgumentParser(
        prog=f"{program_name('train')} plot",
        description="Draw the learning curve of a python -m train output folder (its eval.csv, "
        "episodes.csv and baselines.csv) to DIR/learning_curve.png.",
    )
    parser.add_argument("dir", type=Path, help="the output folder of a run (--out)")
    parser.add_argument(
        "--png",
        type=Path,
        metavar="FILE",
        help="where to write the figure (default: DIR/learning_curve.png)",
    )
    parsed = parser.parse_args(args)

    def plot() -> None:
        from .plot import plot_run

        try:
            print(plot_run(parsed.dir, parsed.png))
        except ImportError as err:  # no matplotlib: the extra is the user's to install
            raise ConfigError(str(err)) from err

    return run_command(plot)


def _baselines(args: list[str]) -> int:
    import argparse
    import json
    from pathlib import Path

    import numpy as np

    from .evaluation import coordinator, evaluation_jobs, reference_results, write_reference

    parser = argparse.ArgumentParser(
        prog=f"{program_name('train')} baselines",
        description="Run coordinators on a python -m train run's held-out episodes (its "
        "--eval-maps, --eval-episodes, --eval-seed and env settings) and put them into "
        "DIR/baselines.csv, replacing their earlier rows: the reference lines of the "
        "learning curve (python -m train plot).",
    )
    parser.add_argument("dir", type=Path, help="the output folder of a run (--out)")
    parser.add_argument(
        "methods",
        nargs="+",
        metavar="METHOD",
        help="a method as python -m evaluate --methods takes it: NAME (acslam, frontier, ...), "
        "NAME:KEY=VALUE,... or rl:PATH (a model)",
    )
    parsed = parser.parse_args(args)

    def run() -> None:
        saved = parsed.dir / "settings.json"
        if not saved.is_file():
            raise ConfigError(
                f"{str(parsed.dir)!r} has no settings.json: is it a python -m train output folder?"
            )
        settings = Settings.from_saved(json.loads(saved.read_text())["settings"])
        for spec in parsed.methods:  # every spec checked before any episode runs
            coordinator(spec)
        jobs = evaluation_jobs(settings.eval_maps, settings.eval_episodes, settings.eval_seed)
        results = reference_results(parsed.methods, jobs, settings.env_settings())
        write_reference(parsed.dir / "baselines.csv", results)
        for spec in parsed.methods:
            mine = [r.coverage for r in results if r.method == spec]
            print(f"{spec}: coverage {np.mean(mine):.1%} over {len(mine)} episodes")

    return run_command(run)
