"""One training run, top to bottom: settings -> envs -> model -> learn -> model.zip.

    python -m train ppo --map procedural --robots 3 --timesteps 100000 --out runs/ppo
    python -m train central --map procedural hospital:random --coordination sync --out runs/c
    python -m train ppo --out runs/ppo --resume --timesteps 200000   # continue to 200k
    python -m train ppo --out runs/ppo --overwrite                     # start runs/ppo afresh
    python -m train central --map open_plan:random office:random@600+slam --robots 2 3 4 \\
        --curriculum-fraction 0.5 --out runs/curriculum

One run per folder (``train.run_folder``): an --out that holds a run is refused unless
``--resume`` continues it or ``--overwrite`` deletes its files first. The final model is a
resume point: it is also saved as the last checkpoint (``checkpoints/model_<timesteps>.zip``).
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import json
import re
import time
from pathlib import Path
from typing import Any

import torch
from sb3_contrib import MaskablePPO
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import CSVOutputFormat, TensorBoardOutputFormat
from stable_baselines3.common.utils import LinearSchedule
from tensorboard.compat.proto.event_pb2 import Event, SessionLog

from acslam_env.errors import ConfigError
from policies.rl import load_model, read_metadata, save
from policies.rl.network import CandidatePolicy, MaskableCandidatePolicy

from .callbacks import (
    Checkpoints,
    CleanRLLogger,
    Curriculum,
    EpisodeLog,
    Evaluation,
    Resumed,
    checkpoint_path,
    latest_checkpoint,
)
from .envs import make_vec_env
from .run_folder import TRAIN_FILES, claim, cut_logs, kept_progress, setting_differences
from .settings import Settings

ALGORITHMS = {"ppo": (PPO, CandidatePolicy), "central": (MaskablePPO, MaskableCandidatePolicy)}


def run_name(settings: Settings) -> str:
    """CleanRL's ``{env}__{method}__{seed}__{time}``: maps, algorithm and robots, seed,
    unix time."""
    maps = re.sub(
        r"[^A-Za-z0-9_.+:-]",
        "_",
        "+".join(Path(m).stem if m.endswith((".yaml", ".yml")) else m for m in settings.map),
    ).replace(":", "-")
    robots = "-".join(str(n) for n in settings.robot_counts)
    return (
        f"acslam_v0-{maps}__{settings.algorithm}-{robots}r-{settings.coordination}"
        f"__{settings.seed}__{int(time.time())}"
    )


def model_metadata(settings: Settings, name: str) -> dict[str, Any]:
    """What ``acslam.json`` in every saved model records (``way``: the training algorithm, as
    the shipped models name it; ``algorithm`` there is the SB3 class, ``policies.rl.save``)."""
    return {
        "way": settings.algorithm,
        "run_name": name,
        "maps": list(settings.map),
        "reward": settings.reward,
        "settings": settings.env_settings(),
        "train_settings": dataclasses.asdict(settings),
    }


def hyperparameter_table(settings: Settings) -> str:
    """The settings as a Markdown table (CleanRL's ``hyperparameters`` text)."""
    rows = "\n".join(f"|{k}|{v}|" for k, v in dataclasses.asdict(settings).items())
    return "|param|value|\n|-|-|\n" + rows


def timesteps_to_learn(settings: Settings, done: int = 0) -> tuple[int, str | None]:
    """The timesteps PPO will add to the ``done`` ones to reach ``settings.timesteps``, and a
    note saying so when that is more than asked for (else None).

    PPO collects whole rollouts of ``n_steps`` per vec slot: a slot per robot of each of the
    ``num_envs`` copies for ``ppo``, a slot per copy for ``central``; so the total is rounded
    up to a whole number of rollouts.
    """
    asked = max(settings.timesteps - done, 0)
    if settings.algorithm == "ppo":
        slots = settings.num_envs * settings.num_robots
        how = (
            f"--n-steps {settings.n_steps} x {slots} vec slots (--num-envs "
            f"{settings.num_envs} x {settings.num_robots} robots)"
        )
    else:
        slots = settings.num_envs
        how = f"--n-steps {settings.n_steps} x --num-envs {settings.num_envs}"
    rollout = settings.n_steps * slots
    learned = -(-asked // rollout) * rollout
    if learned == asked:
        return asked, None
    return learned, (
        f"--timesteps {settings.timesteps} is rounded up to {done + learned}: "
        f"PPO learns in whole rollouts of {rollout} timesteps, {how}"
    )


def train(settings: Settings, given: set[str] | None = None) -> Path:
    """Train as ``settings`` say; returns the path of the final ``model.zip``.

    With ``settings.resume`` the run in ``settings.out`` continues from its latest checkpoint
    with the settings saved there (only ``timesteps`` may be given anew: the new total), its CSV
    logs cut back to that checkpoint. Otherwise ``settings.out`` must hold no run, unless
    ``settings.overwrite`` (its files are deleted first). Everything is checked before anything
    is written.
    """
    out = Path(settings.out)
    checkpoint, resumed = None, Resumed()
    settings.validate()
    if settings.resume:
        settings, checkpoint, name = _resumed(settings, out, given or set())
        settings.validate()
    else:
        _require_bc(settings)
        claim(
            out,
            TRAIN_FILES,
            settings.overwrite,
            _differences(settings, out),
            resume_hint=" or --resume to continue it (with its saved settings; --timesteps "
            "may raise the total)",
        )
        name = run_name(settings)
    out.mkdir(parents=True, exist_ok=True)
    (out / "settings.json").write_text(
        json.dumps({"run_name": name, "settings": dataclasses.asdict(settings)}, indent=2)
    )
    torch.set_num_threads(settings.threads)

    # --- envs and model
    venv = make_vec_env(settings)
    algorithm, policy = ALGORITHMS[settings.algorithm]
    if checkpoint is not None:
        model: BaseAlgorithm = algorithm.load(checkpoint, env=venv, device="cpu")
        # Fresh episodes, not the first run's again.
        venv.seed(settings.seed + model.num_timesteps)
        cut_logs(out, model.num_timesteps)
        resumed = _resumed_at(read_metadata(checkpoint), out)
        print(f"[train] resuming {name} from {checkpoint} ({model.num_timesteps} timesteps)")
    else:
        lr = (
            LinearSchedule(settings.learning_rate, 0.0, 1.0)
            if settings.anneal_lr
            else settings.learning_rate
        )
        model = algorithm(
            policy,
            venv,
            learning_rate=lr,
            n_steps=settings.n_steps,
            batch_size=settings.batch_size,
            n_epochs=settings.n_epochs,
            gamma=settings.gamma,
            gae_lambda=settings.gae_lambda,
            clip_range=settings.clip_coef,
            ent_coef=settings.ent_coef,
            vf_coef=settings.vf_coef,
            max_grad_norm=settings.max_grad_norm,
            seed=settings.seed,
            device="cpu",
            policy_kwargs={"hidden": settings.hidden},
            verbose=0,
        )

    # --- warm start: clone acslam's choices (policy and value) before PPO
    if checkpoint is None and settings.bc_episodes:
        from .imitation import clone, record

        dataset = record(settings, settings.bc_episodes, out / "minari")
        stats = clone(
            model.policy,
            dataset,
            settings.gamma,
            settings.bc_epochs,
            settings.batch_size,
            seed=settings.seed,
        )
        print(
            f"[train] behaviour cloning of acslam: {settings.bc_episodes} episodes, "
            f"{stats['samples']} samples, cross-entropy {stats['cross_entropy']:.3f}, value "
            f"MSE {stats['value_mse']:.2f}, the expert's action matched in "
            f"{100 * stats['accuracy']:.1f} %"
        )
        (out / "bc.json").write_text(json.dumps(stats, indent=2))

    # --- logging: TensorBoard (charts/, losses/, eval/) and a CSV of the same scalars
    tb = out / "tb" / name
    tb.mkdir(parents=True, exist_ok=True)
    kept_columns, kept_rows = kept_progress(out, model.num_timesteps) if checkpoint else ([], "")
    formats = [TensorBoardOutputFormat(str(tb)), CSVOutputFormat(str(out / "progress.csv"))]
    if kept_rows:  # SB3's writer starts the file anew: give it back the rows to the checkpoint
        formats[1].file.write(kept_rows)
        formats[1].keys = kept_columns
    if checkpoint is not None:  # TensorBoard hides what a killed run logged past it
        formats[0].writer.file_writer.add_event(
            Event(step=model.num_timesteps, session_log=SessionLog(status=SessionLog.START))
        )
    model.set_logger(CleanRLLogger(str(tb), formats))
    formats[0].writer.add_text("hyperparameters", hyperparameter_table(settings))
    formats[0].writer.flush()

    metadata = model_metadata(settings, name)
    checkpoints = Checkpoints(settings, out / "checkpoints", metadata, resumed)
    callbacks = [
        EpisodeLog(settings, out, resumed),
        checkpoints,
        Evaluation(settings, out, resumed),
    ]
    if settings.curriculum_fraction:
        curriculum = Curriculum(settings.curriculum_fraction, settings.timesteps)
        callbacks.insert(0, curriculum)
        # learn() resets the copies before any callback runs: the first episodes must be
        # drawn at the level too.
        venv.env_method("set_curriculum", curriculum.level_at(model.num_timesteps))
    remaining, note = timesteps_to_learn(settings, model.num_timesteps)
    if note:
        print(f"[train] {note}")
    model.learn(
        total_timesteps=remaining, callback=callbacks, reset_num_timesteps=checkpoint is None
    )
    final = checkpoints.stand()
    wall = final["wall_s"]
    path = save(model, out / "model.zip", final)
    save(model, checkpoint_path(out / "checkpoints", model.num_timesteps), final)
    venv.close()
    model.logger.close()  # progress.csv and the TensorBoard file
    print(f"[train] {model.num_timesteps} timesteps in {wall:.0f} s; model: {path}")
    try:
        from .plot import plot_run

        print(f"[train] learning curve: {plot_run(out)}")
    except ImportError as err:
        print(f"[train] no learning curve ({err})")
    return path


def _require_bc(settings: Settings) -> None:
    """--bc-episodes needs Minari (the ``bc`` extra): say so before anything runs."""
    if settings.bc_episodes and importlib.util.find_spec("minari") is None:
        raise ConfigError(
            "--bc-episodes records its dataset with Minari, which is not "
            "installed: pip install 'acslam-env[bc]' (from a checkout: "
            "pip install -e '.[bc]')"
        )


def _differences(settings: Settings, out: Path) -> list[str] | None:
    """How ``settings`` differ from those of the run in ``out`` (None: it has no readable
    settings.json)."""
    try:
        saved = Settings.from_saved(json.loads((out / "settings.json").read_text())["settings"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return setting_differences(
        dataclasses.asdict(settings),
        dataclasses.asdict(saved),
        ignored=("out", "resume", "overwrite"),
    )


def _resumed_at(checkpoint_metadata: dict[str, Any], out: Path) -> Resumed:
    """Where the checkpoint left the run. A checkpoint from before ``env_steps`` was recorded
    gives the last count logged in ``episodes.csv`` up to it (the logs are cut back to the
    checkpoint first): short by the steps since that episode ended."""
    steps = checkpoint_metadata.get("env_steps")
    if steps is None:
        logged = out / "episodes.csv"
        rows = list(csv.DictReader(logged.read_text().splitlines())) if logged.is_file() else []
        steps = int(rows[-1]["env_steps"]) if rows else 0
    return Resumed(wall_s=float(checkpoint_metadata.get("wall_s", 0.0)), env_steps=int(steps))


def _resumed(settings: Settings, out: Path, given: set[str]) -> tuple[Settings, Path, str]:
    """The saved settings of the run in ``out``, its latest checkpoint and its run name."""
    saved = out / "settings.json"
    if not saved.is_file():
        raise ConfigError(
            f"--resume: {str(out)!r} holds no run (no settings.json); train without --resume first"
        )
    checkpoint = latest_checkpoint(out / "checkpoints")
    if checkpoint is None:
        raise ConfigError(
            f"--resume: {str(out)!r} holds a run (settings.json) but no "
            "checkpoint to continue from (checkpoints/model_*.zip): it stopped "
            "before its first one (--checkpoint-every; the final model is a "
            "checkpoint too, so a finished run always has one). Start it again "
            "with --overwrite"
        )
    record = json.loads(saved.read_text())
    resumed = Settings.from_saved(record["settings"])
    ignored = sorted(given - {"timesteps", "resume", "out", "algorithm"})
    if ignored:
        print(
            f"[train] --resume keeps the run's saved settings; ignoring "
            f"{', '.join('--' + k.replace('_', '-') for k in ignored)}"
        )
    if "timesteps" in given:
        resumed.timesteps = settings.timesteps
    resumed.resume, resumed.overwrite = True, False
    if resumed.algorithm != settings.algorithm:
        raise ConfigError(
            f"--resume: the run in {str(out)!r} trained {resumed.algorithm!r}, "
            f"not {settings.algorithm!r}"
        )
    load_model(checkpoint)  # a clear error now if the checkpoint is damaged
    return resumed, checkpoint, record["run_name"]
