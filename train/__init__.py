"""Training RL coordinators for acslam_env with Stable-Baselines3, run from a checkout:

    python -m train ppo|central --map PRESET_OR_YAML ... --robots N --coordination sync|async \
        --timesteps T --seed S --out DIR [--resume]
    python -m train plot DIR [--png FILE]

- ``ppo``: decentralised, parameter sharing: the ParallelEnv through SuperSuit, SB3 ``PPO``, one
  candidate-scoring policy (``policies.rl.network.CandidatePolicy``) for every robot. Busy robots
  may only WAIT, so their samples carry no policy gradient (see ``policies.rl.network``).
- ``central``: the server's policy: ``acslam_env.wrappers.CentralEnv``, sb3-contrib
  ``MaskablePPO`` with ``MaskableCandidatePolicy``.

The output folder holds ``settings.json``, ``model.zip`` (loads as
``policies.make("rl", path=...)``), ``checkpoints/``, ``tb/<run name>/`` (TensorBoard:
``charts/``, ``losses/``, ``eval/``), ``eval.csv`` (held-out episodes), ``baselines.csv``,
``episodes.csv`` (training episodes), ``progress.csv`` and ``learning_curve.png``.
``python -m train --help`` lists every setting (``python -m train plot --help`` the plot's).
A bad setting prints one ``error: ...`` line and exits with status 2, as ``python -m evaluate``
does. Needs the rl extra: ``pip install -e ".[rl]"``.
"""

import sys

from acslam_env.errors import ACSlamError
from train.settings import Settings, parse

__all__ = ["EXIT_OUTPUT", "EXIT_USAGE", "Settings", "main", "parse"]

# Exit statuses, as python -m evaluate's: a bad setting or command line, an output problem,
# an interrupt.
EXIT_USAGE, EXIT_OUTPUT, EXIT_INTERRUPTED = 2, 1, 130


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit status.

    A bad setting (any ``acslam_env.ACSlamError``) prints one ``error: ...`` line and returns
    2; a run folder ``plot`` cannot read, 1."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if args[:1] == ["plot"]:
            return _plot(args[1:])
        settings, given = parse(args)
        try:
            from train.run import train
        except ImportError as err:
            print(f"error: python -m train needs the rl extra (torch, stable-baselines3, "
                  f"sb3-contrib, supersuit): pip install -e '.[rl]' ({err})", file=sys.stderr)
            return EXIT_USAGE
        train(settings, given)
    except ACSlamError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("\ninterrupted: the checkpoints so far are kept; --resume continues from the "
              "latest.", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def _plot(args: list[str]) -> int:
    import argparse
    from pathlib import Path

    parser = argparse.ArgumentParser(
        prog="python -m train plot",
        description="Draw the learning curve of a python -m train output folder (its eval.csv, "
                    "episodes.csv and baselines.csv) to DIR/learning_curve.png.")
    parser.add_argument("dir", type=Path, help="the output folder of a run (--out)")
    parser.add_argument("--png", type=Path, metavar="FILE",
                        help="where to write the figure (default: DIR/learning_curve.png)")
    parsed = parser.parse_args(args)
    from train.plot import plot_run

    try:
        print(plot_run(parsed.dir, parsed.png))
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_OUTPUT
    except ImportError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    return 0
