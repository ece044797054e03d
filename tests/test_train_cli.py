"""The ``python -m train`` command line: ``--help`` on every subcommand, one-line errors with
exit status 2 (as ``python -m evaluate``), and the timesteps PPO really runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from train import main
from train.settings import Settings

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(("argv", "usage"), [
    (["--help"], "usage: python -m train [-h]"),
    (["ppo", "--help"], "usage: python -m train [-h]"),
    (["central", "--help"], "usage: python -m train [-h]"),
    (["plot", "--help"], "usage: python -m train plot [-h] [--png FILE] dir"),
])
def test_help_on_every_subcommand(argv, usage, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(usage)
    assert "--timesteps" in out or "learning curve" in out


def test_a_bad_setting_is_one_error_line_and_status_2():
    """Through ``python -m train`` itself: its __main__ passes main's status to the shell."""
    done = subprocess.run([sys.executable, "-m", "train", "ppo", "--robots", "0"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert (done.returncode, done.stdout, done.stderr) == (
        2, "", "error: --robots must be >= 1, got 0\n")


def test_errors_found_while_training_are_one_line_too(tmp_path, capsys):
    pytest.importorskip("torch")
    pytest.importorskip("sb3_contrib")
    out = tmp_path / "run"
    assert main(["ppo", "--resume", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"error: --resume: {str(out)!r} has no settings.json and checkpoints/model_*.zip of an "
        "earlier run; train without --resume first\n")
    assert main(["ppo", "--map", "small", "--env", "slam=exact", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        "error: setting 'slam' is 'exact'; allowed: pose_graph, odometry, perfect\n")


def test_plot_of_a_folder_that_is_no_run_is_one_error_line(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 1
    assert capsys.readouterr().err == (
        f"error: {str(tmp_path)!r} has no eval.csv: is it a python -m train output folder?\n")


def test_timesteps_rounded_up_to_whole_rollouts_are_stated():
    from train.run import timesteps_to_learn

    assert timesteps_to_learn(Settings(timesteps=1)) == (
        768, "--timesteps 1 is rounded up to 768: PPO learns in whole rollouts of 768 "
             "timesteps, --n-steps 128 x 6 vec slots (--num-envs 2 x 3 robots)")
    assert timesteps_to_learn(Settings(way="central", timesteps=300)) == (
        512, "--timesteps 300 is rounded up to 512: PPO learns in whole rollouts of 256 "
             "timesteps, --n-steps 128 x --num-envs 2")
    assert timesteps_to_learn(Settings(timesteps=1536)) == (1536, None)
    # Resumed at 512 of a run with 256-step rollouts: 188 more asked, 256 learned.
    resumed = Settings(timesteps=700, n_steps=64, robots=2)
    assert timesteps_to_learn(resumed, done=512) == (
        256, "--timesteps 700 is rounded up to 768: PPO learns in whole rollouts of 256 "
             "timesteps, --n-steps 64 x 4 vec slots (--num-envs 2 x 2 robots)")
    assert timesteps_to_learn(resumed, done=768) == (0, None)
