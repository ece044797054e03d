"""The ``python -m train`` command line: ``--help`` on every subcommand, one-line errors with
exit status 2 (as ``python -m evaluate``), and the timesteps PPO really runs."""

from __future__ import annotations

import csv
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from train import main
from train.settings import Settings

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("argv", "usage"),
    [
        (["--help"], "usage: python -m train [-h]"),
        (["ppo", "--help"], "usage: python -m train [-h]"),
        (["central", "--help"], "usage: python -m train [-h]"),
        (["plot", "--help"], "usage: python -m train plot [-h] [--png FILE] dir"),
        (["baselines", "--help"], "usage: python -m train baselines [-h] dir METHOD"),
    ],
)
def test_help_on_every_subcommand(argv, usage, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(usage)
    assert "--timesteps" in out or "learning curve" in out


def test_a_bad_setting_is_one_error_line_and_status_2():
    """Through ``python -m train`` itself: its __main__ passes main's status to the shell."""
    done = subprocess.run(
        [sys.executable, "-m", "train", "ppo", "--robots", "0"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (done.returncode, done.stdout, done.stderr) == (
        2,
        "",
        "error: --robots must be >= 1, got 0\n",
    )


def test_errors_found_while_training_are_one_line_too(tmp_path, capsys):
    pytest.importorskip("torch")
    pytest.importorskip("sb3_contrib")
    out = tmp_path / "run"
    assert main(["ppo", "--resume", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        f"error: --resume: {str(out)!r} holds no run (no settings.json); train without --resume "
        "first\n"
    )
    assert main(["ppo", "--map", "small", "--env", "slam=exact", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        "error: setting 'slam' is 'exact'; allowed: pose_graph, odometry, perfect\n"
    )


def test_plot_of_a_folder_that_is_no_run_is_one_error_line(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 1
    assert capsys.readouterr().err == (
        f"error: {str(tmp_path)!r} has no eval.csv: is it a python -m train output folder?\n"
    )


def test_timesteps_rounded_up_to_whole_rollouts_are_stated():
    from train.run import timesteps_to_learn

    assert timesteps_to_learn(Settings(timesteps=1)) == (
        768,
        "--timesteps 1 is rounded up to 768: PPO learns in whole rollouts of 768 "
        "timesteps, --n-steps 128 x 6 vec slots (--num-envs 2 x 3 robots)",
    )
    assert timesteps_to_learn(Settings(algorithm="central", timesteps=300)) == (
        512,
        "--timesteps 300 is rounded up to 512: PPO learns in whole rollouts of 256 "
        "timesteps, --n-steps 128 x --num-envs 2",
    )
    assert timesteps_to_learn(Settings(timesteps=1536)) == (1536, None)
    # Resumed at 512 of a run with 256-step rollouts: 188 more asked, 256 learned.
    resumed = Settings(timesteps=700, n_steps=64, robots=2)
    assert timesteps_to_learn(resumed, done=512) == (
        256,
        "--timesteps 700 is rounded up to 768: PPO learns in whole rollouts of 256 "
        "timesteps, --n-steps 64 x 4 vec slots (--num-envs 2 x 2 robots)",
    )
    assert timesteps_to_learn(resumed, done=768) == (0, None)


def test_robot_counts_and_the_curriculum_fraction_from_the_command_line():
    from acslam_env.errors import ConfigError
    from train.settings import parse

    settings, _ = parse(["central", "--robots", "4", "2", "3", "--curriculum-fraction", "0.5"])
    assert settings.robots == [4, 2, 3] and settings.robot_counts == (2, 3, 4)
    assert settings.env_settings()["num_robots"] == 4  # evaluation's: the largest
    single, _ = parse(["ppo", "--robots", "2"])
    assert single.robot_counts == (2,) and Settings(robots=3).robots == [3]
    for argv, words in (
        (["ppo", "--robots", "2", "3"], "several robot counts"),
        (["central", "--curriculum-fraction", "1.5"], "[0, 1]"),
        (["ppo", "--curriculum-fraction", "0.5"], "central training"),
    ):
        with pytest.raises(ConfigError, match=words.replace("[", r"\[")):
            parse(argv)


def test_the_curriculum_level_reaches_every_env_copy_and_bounds_the_robot_counts():
    from train.callbacks import Curriculum
    from train.envs import make_vec_env

    settings = Settings(
        algorithm="central",
        map=["small", "small:random@300"],
        robots=[2, 3, 4],
        max_time_s=20.0,
        max_candidates=8,
        num_envs=2,
        env=["slam=perfect", "lidar_beams=60"],
    )
    # The level is linear in the timesteps over the first fraction of them, then 1.
    schedule = Curriculum(0.5, 1000)
    assert [schedule.level_at(t) for t in (0, 250, 499, 500, 900)] == [0.0, 0.5, 0.998, 1.0, 1.0]
    venv = make_vec_env(settings)
    try:
        for level, counts, maps in (
            (0.0, {2}, {"small"}),
            (0.5, {2, 3}, {"small"}),
            (1.0, {2, 3, 4}, {"small", "small@300"}),
        ):
            venv.env_method("set_curriculum", level)
            assert venv.get_attr("curriculum_level") == [level, level]
            seen_counts, seen_maps = set(), set()
            for seed in range(10):
                venv.seed(seed)
                venv.reset()
                for env in venv.venv.envs:
                    seen_counts.add(env.num_robots)
                    seen_maps.add(
                        env.env.map_label.split(":")[0]
                        + ("@300" if "@300" in env.env.map_label else "")
                    )
            assert seen_counts == counts, level
            assert seen_maps == maps, level
    finally:
        venv.close()


def test_a_curriculum_run_draws_its_first_episodes_at_level_zero(tmp_path):
    # With the level below 1 for the whole run, two sizes and two counts, every episode is
    # the smaller map with 2 robots, the first ones too (learn() resets the copies before any
    # callback runs).
    out = tmp_path / "curriculum"
    main(
        [
            *shlex.split(
                "central --map small:random@300 small --robots 3 2 --curriculum-fraction 1 "
                "--timesteps 64 --n-steps 32 --batch-size 32 --n-epochs 1 --max-time-s 30 "
                "--max-candidates 8 --eval-every 0 --eval-episodes 1 --eval-maps small "
                "--eval-baselines --env slam=perfect lidar_beams=60 --seed 0"
            ),
            "--out",
            str(out),
        ]
    )
    with (out / "episodes.csv").open() as f:
        maps = [row["map"] for row in csv.DictReader(f)]
    assert maps and set(maps) == {"small"}


def test_a_settings_json_written_before_the_algorithm_rename_still_resumes(tmp_path, monkeypatch):
    """A run's settings.json with the key ``"way"`` (``algorithm``'s earlier name):
    ``--resume`` reads it as ``algorithm``."""
    import json

    pytest.importorskip("sb3_contrib")
    from acslam_env.errors import ConfigError
    from train import run

    saved = {
        "way": "central",
        "robots": [2, 3],
        "map": ["small"],
        "timesteps": 500,
        "a_setting_since_removed": 1,
    }
    assert Settings.from_saved(saved) == Settings(
        algorithm="central", robots=[2, 3], map=["small"], timesteps=500
    )
    out = tmp_path / "run"
    (out / "checkpoints").mkdir(parents=True)
    (out / "checkpoints" / "model_500_steps.zip").write_bytes(b"")
    (out / "settings.json").write_text(json.dumps({"run_name": "old", "settings": saved}))
    monkeypatch.setattr(run, "load_model", lambda path: None)
    resumed, _, name = run._resumed(Settings(algorithm="central", out=str(out)), out, set())
    assert (resumed.algorithm, resumed.robots, name) == ("central", [2, 3], "old")
    with pytest.raises(ConfigError, match="trained 'central', not 'ppo'"):
        run._resumed(Settings(out=str(out)), out, set())


def test_baselines_run_on_the_runs_held_out_episodes_and_replace_their_own_rows(tmp_path, capsys):
    """``python -m train baselines DIR METHOD ...``: each method on the run's evaluation
    episodes under the run's env settings (two robots, the larger of ``--robots 1 2``), its
    rows replaced on a second call and other methods' rows kept."""
    import dataclasses
    import json

    import policies
    from train.evaluation import evaluation_episode

    settings = Settings(
        algorithm="central",
        map=["small"],
        robots=[1, 2],
        max_time_s=60.0,
        eval_maps=["small"],
        eval_episodes=2,
        eval_seed=5,
        env=["slam=perfect"],
    )
    (tmp_path / "settings.json").write_text(
        json.dumps({"run_name": "x", "settings": dataclasses.asdict(settings)})
    )

    def rows() -> list[tuple[str, str, str, float]]:
        with (tmp_path / "baselines.csv").open() as f:
            return [
                (r["method"], r["map"], r["seed"], float(r["coverage"])) for r in csv.DictReader(f)
            ]

    assert main(["baselines", str(tmp_path), "frontier"]) == 0
    env = {
        "num_robots": 2,
        "coordination": "async",
        "max_time_s": 60.0,
        "max_candidates": 32,
        "obs_map_crop_px": 0,
        "slam": "perfect",
    }
    expected = [
        evaluation_episode(policies.make("frontier"), "frontier", "small", seed, env).coverage
        for seed in (5, 6)
    ]
    assert rows() == [
        ("frontier", "small", "5", expected[0]),
        ("frontier", "small", "6", expected[1]),
    ]
    assert "frontier: coverage" in capsys.readouterr().out

    assert main(["baselines", str(tmp_path), "acslam"]) == 0
    assert main(["baselines", str(tmp_path), "frontier"]) == 0
    assert [r[:3] for r in rows()] == [
        ("acslam", "small", "5"),
        ("acslam", "small", "6"),
        ("frontier", "small", "5"),
        ("frontier", "small", "6"),
    ]
    assert [r[3] for r in rows()[2:]] == expected

    # A bad spec after a good one: refused before any episode runs, nothing written.
    before = (tmp_path / "baselines.csv").read_text()
    assert main(["baselines", str(tmp_path), "frontier", "acslam:bogus=1"]) == 2
    assert "unknown parameter(s) 'bogus' of coordinator 'acslam'" in capsys.readouterr().err
    assert (tmp_path / "baselines.csv").read_text() == before

    other = tmp_path / "no_run"
    other.mkdir()
    assert main(["baselines", str(other), "frontier"]) == 2
    assert capsys.readouterr().err == (
        f"error: {str(other)!r} has no settings.json: is it a python -m train output folder?\n"
    )
