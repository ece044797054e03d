"""One training run per ``--out`` (``train.run_folder``): a second run is refused naming what
differs, ``--overwrite`` starts afresh, ``--resume`` continues with the logs cut back to the
checkpoint, and a bad setting writes nothing."""

from __future__ import annotations

import csv
import importlib.util
import json

import pytest

from train import main
from train.run_folder import claim, cut_logs, kept_progress

TINY = [
    "--map",
    "small",
    "--robots",
    "2",
    "--timesteps",
    "64",
    "--n-steps",
    "16",
    "--batch-size",
    "32",
    "--n-epochs",
    "1",
    "--max-time-s",
    "20",
    "--max-candidates",
    "8",
    "--eval-every",
    "0",
    "--eval-episodes",
    "1",
    "--eval-maps",
    "small",
    "--eval-baselines",
    "--env",
    "slam=perfect",
    "lidar_beams=60",
]


def _rows(path, column):
    with path.open() as f:
        return [int(float(row[column])) for row in csv.DictReader(f) if row[column]]


def test_a_second_run_into_one_folder_is_refused_then_resumed_or_overwritten(tmp_path, capsys):
    pytest.importorskip("sb3_contrib")
    out = str(tmp_path / "run")
    assert main(["ppo", *TINY, "--out", out]) == 0
    assert (tmp_path / "run" / "checkpoints" / "model_0000000064.zip").is_file()  # final model
    first = (tmp_path / "run" / "model.zip").read_bytes()
    capsys.readouterr()
    assert main(["ppo", *TINY, "--seed", "3", "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: --out {out!r} holds another run (settings.json, model.zip")
    assert "what differs: --seed: 3 here, 0 in the folder" in err
    assert "--resume" in err and "--overwrite" in err
    assert (tmp_path / "run" / "model.zip").read_bytes() == first  # nothing touched
    assert main(["ppo", *TINY, "--out", out]) == 2
    assert "with the same settings" in capsys.readouterr().err
    # The final model is a resume point: continue to 128 timesteps, one run in the logs.
    assert main(["ppo", "--resume", "--timesteps", "128", "--out", out]) == 0
    steps = _rows(tmp_path / "run" / "progress.csv", "time/total_timesteps")
    assert steps == sorted(steps) and len(steps) == len(set(steps)) and steps[-1] == 128
    assert main(["ppo", *TINY, "--seed", "3", "--overwrite", "--out", out]) == 0
    saved = json.loads((tmp_path / "run" / "settings.json").read_text())["settings"]
    assert saved["seed"] == 3
    assert max(_rows(tmp_path / "run" / "progress.csv", "time/total_timesteps")) == 64


def test_resume_cuts_the_logs_of_a_killed_run_back_to_its_checkpoint(tmp_path):
    """A run killed (SIGKILL) after its checkpoint at 200 wrote rows up to 300, the last one
    torn: on resume from 200 the rows after it go."""
    (tmp_path / "episodes.csv").write_text(
        "timesteps,env_steps,coverage\n100,10,0.1\n200,20,0.2\n300,30,0.3\n30"
    )
    (tmp_path / "eval.csv").write_text("train_timesteps,coverage\n200,0.5\n300,0.6\n")
    (tmp_path / "progress.csv").write_text(
        "time/total_timesteps,loss\n100,1.0\n200,0.9\n,0.7\n300,0.8\n"
    )
    cut_logs(tmp_path, 200)
    assert _rows(tmp_path / "episodes.csv", "timesteps") == [100, 200]
    assert _rows(tmp_path / "eval.csv", "train_timesteps") == [200]
    columns, text = kept_progress(tmp_path, 200)
    assert columns == ["time/total_timesteps", "loss"]
    assert text == "time/total_timesteps,loss\n100,1.0\n200,0.9\n,0.7\n"


def test_resume_says_a_checkpoint_is_missing_not_settings_json(tmp_path, capsys):
    pytest.importorskip("sb3_contrib")
    (tmp_path / "settings.json").write_text(json.dumps({"run_name": "x", "settings": {}}))
    assert main(["ppo", "--resume", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds a run (settings.json) but no checkpoint" in err
    assert "the final model is a checkpoint too" in err


def test_overwrite_deletes_only_the_run_files(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "model_1.zip").write_bytes(b"")
    (tmp_path / "eval.csv").write_text("x\n")
    (tmp_path / "notes.txt").write_text("mine")
    claim(tmp_path, ("eval.csv", "checkpoints", "model.zip"), True, [])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_a_bad_map_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["ppo", "--map", "nonsense", "--out", str(out)]) == 2
    assert "--map: map spec 'nonsense'" in capsys.readouterr().err
    assert not out.exists()


def test_bc_episodes_without_minari_names_the_extra(tmp_path, capsys, monkeypatch):
    pytest.importorskip("sb3_contrib")
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "minari" else real(name, *a)
    )
    out = tmp_path / "run"
    assert main(["central", "--hand-points", "--bc-episodes", "1", "--out", str(out)]) == 2
    assert "pip install 'acslam-env[bc]'" in capsys.readouterr().err
    assert not out.exists()
