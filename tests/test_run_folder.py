"""One training run per ``--out`` (``train.run_folder``): a second run is refused naming what
differs, ``--overwrite`` starts afresh, ``--resume`` continues with the logs cut back to the
checkpoint, and a bad setting writes nothing."""

from __future__ import annotations

import csv
import importlib.util
import json
import shlex
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from train import main
from train.run_folder import TIMESTEP_COLUMNS, claim, cut_logs, kept_progress

REPO = Path(__file__).parents[1]

TINY = shlex.split(
    "--map small --robots 2 --timesteps 64 --n-steps 16 --batch-size 32 --n-epochs 1 "
    "--max-time-s 20 --max-candidates 8 --eval-every 0 --eval-episodes 1 --eval-maps "
    "small --eval-baselines --env slam=perfect lidar_beams=60"
)

# TINY with frequent checkpoints and evaluations, and one env copy: rollouts of 32 timesteps
# (16 steps x 2 robots), each logged to progress.csv at its end, and a checkpoint every 48, so
# that the run logs past its latest checkpoint before the next.
TINY_LOGGED = [
    *TINY,
    "--num-envs",
    "1",
    "--checkpoint-every",
    "48",
    "--eval-every",
    "48",
    "--threads",
    "1",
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


@pytest.mark.slow
def test_a_run_killed_by_sigkill_resumes_from_its_checkpoint_as_one_run(tmp_path):
    """A real ``python -m train`` killed (SIGKILL) after its first checkpoint, once it has
    logged past it: the resumed run continues from that checkpoint with the saved settings,
    and its logs read as one run (the CSVs: one header, timesteps increasing, none twice, the
    killed run's rows up to the checkpoint kept; TensorBoard: none of the killed run's steps
    past the checkpoint)."""
    pytest.importorskip("sb3_contrib")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "run"
    first = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "train",
            "ppo",
            *TINY_LOGGED,
            "--timesteps",
            "100000",
            "--out",
            str(out),
        ],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )

    def logged_past_a_checkpoint() -> bool:
        found = sorted((out / "checkpoints").glob("model_*.zip"))
        progress = out / "progress.csv"
        return (
            bool(found)
            and progress.is_file()
            and any(
                s > int(found[-1].stem.removeprefix("model_"))
                for s in _rows(progress, "time/total_timesteps")
            )
        )

    deadline = time.monotonic() + 120.0
    while not logged_past_a_checkpoint():
        if first.poll() is not None:
            pytest.fail(f"the run ended before its first checkpoint: {first.stderr.read()}")
        if time.monotonic() > deadline:
            first.kill()
            pytest.fail("no checkpoint after 120 s")
        time.sleep(0.02)
    first.send_signal(signal.SIGKILL)
    first.wait()
    first.stderr.close()
    assert first.returncode == -signal.SIGKILL
    latest = sorted((out / "checkpoints").glob("model_*.zip"))[-1]
    step = int(latest.stem.removeprefix("model_"))
    before = {
        name: _rows(out / name, column)
        for name, column in TIMESTEP_COLUMNS.items()
        if (out / name).is_file()
    }
    assert max(before["progress.csv"]) > step  # the killed run logged past its checkpoint

    total = step + 64
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "train",
            "ppo",
            "--resume",
            "--timesteps",
            str(total),
            "--out",
            str(out),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert f"from {latest} ({step} timesteps)" in done.stdout
    saved = json.loads((out / "settings.json").read_text())["settings"]
    assert (saved["checkpoint_every"], saved["num_envs"], saved["seed"]) == (48, 1, 0)
    final = json.loads(zipfile.ZipFile(out / "model.zip").read("acslam.json"))
    assert final["timesteps"] >= total
    for name, column in TIMESTEP_COLUMNS.items():
        lines = (out / name).read_text().splitlines()
        assert sum(line == lines[0] for line in lines) == 1, name  # one header
        steps = _rows(out / name, column)
        assert steps == sorted(set(steps)), (name, steps)  # increasing, none twice
        assert [s for s in steps if s <= step] == [s for s in before.get(name, []) if s <= step]
        assert max(steps) > step, (name, steps)
    assert max(_rows(out / "progress.csv", "time/total_timesteps")) == final["timesteps"]
    (tb,) = (out / "tb").iterdir()
    events = EventAccumulator(str(tb))
    events.Reload()
    steps = [e.step for e in events.Scalars("charts/SPS")]
    assert steps == _rows(out / "progress.csv", "time/total_timesteps"), steps


def test_a_model_is_saved_whole_or_not_at_all(tmp_path):
    """A save killed midway (SIGKILL while SB3 writes the zip) leaves the model that was there,
    and no checkpoint for --resume to find."""
    from policies.rl import save
    from train.callbacks import checkpoint_path, latest_checkpoint

    class KilledWhileSaving:
        def save(self, path):
            Path(path).write_bytes(b"PK\x03\x04 half a zip")
            raise KeyboardInterrupt  # the process ends here

    (tmp_path / "model.zip").write_bytes(b"the previous model")
    for path in (tmp_path / "model.zip", checkpoint_path(tmp_path, 48)):
        with pytest.raises(KeyboardInterrupt):
            save(KilledWhileSaving(), path, {})
    assert (tmp_path / "model.zip").read_bytes() == b"the previous model"
    assert latest_checkpoint(tmp_path) is None


def test_a_resumed_central_run_counts_its_decision_points_on_from_its_checkpoint(tmp_path):
    """``central`` counts decision points in its env copies, which start again at 0 in a new
    process: the checkpoint records the count (``env_steps``) and the resumed run goes on from
    it, so ``progress.csv``'s ``charts/env_steps`` and ``episodes.csv`` read as one run."""
    pytest.importorskip("sb3_contrib")
    from policies.rl import read_metadata

    out = tmp_path / "run"
    assert main(["central", *TINY, "--out", str(out)]) == 0
    first = read_metadata(out / "model.zip")
    assert first["timesteps"] == 64 and first["env_steps"] > 0
    assert main(["central", "--resume", "--timesteps", "128", "--out", str(out)]) == 0
    final = read_metadata(out / "model.zip")
    assert final["timesteps"] == 128 and final["env_steps"] > first["env_steps"]
    counts = [
        float(row["charts/env_steps"])
        for row in csv.DictReader((out / "progress.csv").open())
        if row.get("charts/env_steps")
    ]
    assert len(counts) == 4  # a rollout of 32 timesteps (16 x 2 copies) each
    assert counts == sorted(set(counts)), counts
    assert counts[1] == first["env_steps"] and counts[-1] == final["env_steps"]
    logged = _rows(out / "episodes.csv", "env_steps")
    assert logged == sorted(logged), logged
