"""Training RL coordinators for acslam_env with Stable-Baselines3, run from a checkout:

    python -m train ppo|central --map PRESET_OR_YAML ... --robots N --coordination sync|async \
        --timesteps T --seed S --out DIR [--resume]
    python -m train plot DIR

- ``ppo``: decentralised, parameter sharing: the ParallelEnv through SuperSuit, SB3 ``PPO``, one
  candidate-scoring policy (``policies.rl_policy.CandidatePolicy``) for every robot. Busy robots
  may only WAIT, so their samples carry no policy gradient (see ``policies.rl_policy``).
- ``central``: the server's policy: ``acslam_env.wrappers.CentralEnv``, sb3-contrib
  ``MaskablePPO`` with ``MaskableCandidatePolicy``.

The output folder holds ``settings.json``, ``model.zip`` (loads as
``policies.make("rl", path=...)``), ``checkpoints/``, ``tb/<run name>/`` (TensorBoard:
``charts/``, ``losses/``, ``eval/``), ``eval.csv`` (held-out episodes), ``baselines.csv``,
``episodes.csv`` (training episodes), ``progress.csv`` and ``learning_curve.png``.
``python -m train --help`` lists every setting. Needs the rl extra: ``pip install -e ".[rl]"``.
"""

from train.settings import Settings, parse

__all__ = ["Settings", "main", "parse"]


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module docstring)."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if args[:1] == ["plot"]:
        from train.plot import plot_run

        if len(args) != 2:
            raise SystemExit("usage: python -m train plot DIR")
        print(plot_run(args[1]))
        return
    settings, given = parse(args)
    try:
        from train.run import train
    except ImportError as err:
        raise SystemExit(f"python -m train needs the rl extra (torch, stable-baselines3, "
                         f"sb3-contrib, supersuit): pip install -e '.[rl]' ({err})") from err
    train(settings, given)
