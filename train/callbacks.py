"""Logging, checkpoints and evaluation during training (Stable-Baselines3 callbacks).

TensorBoard names follow CleanRL: ``charts/`` (episodic return and length, episode coverage,
SPS, env steps per second, learning rate), ``losses/`` (policy, value, entropy, approx_kl,
clipfrac, explained variance), ``eval/`` (coverage on held-out seeds); with a curriculum
``charts/curriculum_level``.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger

from policies.rl import RLCoordinator, save

from .envs import env_steps
from .evaluation import EpisodeResult, evaluation_episode, evaluation_jobs, reference_results
from .settings import Settings

# SB3's logger keys -> CleanRL's (sign: the entropy is logged, not SB3's entropy loss).
_NAMES: dict[str, tuple[str, float]] = {
    "train/policy_gradient_loss": ("losses/policy_loss", 1.0),
    "train/value_loss": ("losses/value_loss", 1.0),
    "train/entropy_loss": ("losses/entropy", -1.0),
    "train/approx_kl": ("losses/approx_kl", 1.0),
    "train/clip_fraction": ("losses/clipfrac", 1.0),
    "train/explained_variance": ("losses/explained_variance", 1.0),
    "train/loss": ("losses/loss", 1.0),
    "train/learning_rate": ("charts/learning_rate", 1.0),
    "rollout/ep_rew_mean": ("charts/episodic_return", 1.0),
    "rollout/ep_len_mean": ("charts/episodic_length", 1.0),
    "time/fps": ("charts/SPS", 1.0),
}


class CleanRLLogger(Logger):
    """SB3's logger writing CleanRL's scalar names (``_NAMES``); other keys pass unchanged."""

    def record(self, key: str, value: Any, exclude: Any = None) -> None:
        name, sign = _NAMES.get(key, (key, 1.0))
        if sign != 1.0 and isinstance(value, (int, float, np.floating)):
            value = sign * value
        super().record(name, value, exclude)


@dataclass(frozen=True)
class Resumed:
    """Where a resumed run stood at its checkpoint, so that its logs go on from there: the
    training wall time [s] and the decision points (``train.envs.env_steps``)."""

    wall_s: float = 0.0
    env_steps: int = 0


class CsvLog:
    """Rows appended to a CSV file (the header written once)."""

    def __init__(self, path: Path, fields: Iterable[str]) -> None:
        self.path, self.fields = path, list(fields)

    def write(self, rows: Iterable[dict[str, Any]]) -> None:
        new = not self.path.exists()
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.fields)
            if new:
                writer.writeheader()
            for row in rows:
                writer.writerow({k: row.get(k) for k in self.fields})


class Curriculum(BaseCallback):
    """The curriculum's level, ``min(1, timesteps / (fraction * total))``: from 0 at the start
    to 1 once ``fraction`` of the ``total`` timesteps are done, set on every env copy before
    each rollout (``env_method("set_curriculum", level)``, which ``CentralEnv`` passes on to
    its ``MultiMapEnv``; it applies from each copy's next episode) and logged as
    ``charts/curriculum_level``."""

    def __init__(self, fraction: float, total_timesteps: int) -> None:
        super().__init__()
        self.fraction, self.total = float(fraction), int(total_timesteps)
        self.level = 0.0

    def level_at(self, timesteps: int) -> float:
        """The level after ``timesteps`` timesteps."""
        if self.fraction <= 0.0:
            return 1.0
        return min(1.0, timesteps / (self.fraction * self.total))

    def _on_training_start(self) -> None:
        self._set()

    def _on_rollout_start(self) -> None:
        self._set()

    def _on_step(self) -> bool:
        return True

    def _set(self) -> None:
        self.level = self.level_at(self.num_timesteps)
        self.training_env.env_method("set_curriculum", self.level)
        self.logger.record("charts/curriculum_level", self.level)


class EpisodeLog(BaseCallback):
    """Training episodes' coverage (``episodes.csv``, ``charts/episode_coverage``) and the
    env's speed (``charts/env_steps``, ``charts/env_steps_per_s``)."""

    FIELDS = ("timesteps", "env_steps", "wall_s", "map", "coverage", "time_s", "return")

    def __init__(self, settings: Settings, out: Path, resumed: Resumed = Resumed()) -> None:
        super().__init__()
        self.settings = settings
        self.resumed = resumed
        # ppo: every robot's slot reports the same (team) episode; keep robot_0's.
        self.stride = settings.num_robots if settings.algorithm == "ppo" else 1
        self.csv = CsvLog(out / "episodes.csv", self.FIELDS)
        self._coverage: list[float] = []

    def _on_training_start(self) -> None:
        self._start_wall = time.perf_counter()
        self._start_steps = self._steps()

    def _on_step(self) -> bool:
        rows = []
        for i, (done, info) in enumerate(
            zip(self.locals["dones"], self.locals["infos"], strict=True)
        ):
            final = info.get("final")
            if not done or i % self.stride or final is None:
                continue
            self._coverage.append(final["coverage"])
            rows.append(
                {
                    "timesteps": self.num_timesteps,
                    "wall_s": self._wall(),
                    "env_steps": self._steps(),
                    "return": info.get("episode", {}).get("r"),
                    **final,
                }
            )
        if rows:
            self.csv.write(rows)
        return True

    def _on_rollout_end(self) -> None:
        steps = self._steps()
        wall = self._wall()
        self.logger.record("charts/env_steps", steps)
        rate = (steps - self._start_steps) / max(wall - self.resumed.wall_s, 1e-9)
        self.logger.record("charts/env_steps_per_s", rate)
        if self._coverage:
            self.logger.record("charts/episode_coverage", float(np.mean(self._coverage)))
            print(
                f"[train] {self.num_timesteps} timesteps, {steps} env steps, {wall:.0f} s: "
                f"{len(self._coverage)} episodes, coverage {np.mean(self._coverage):.1%}",
                flush=True,
            )
            self._coverage = []

    def _wall(self) -> float:
        return time.perf_counter() - self._start_wall + self.resumed.wall_s

    def _steps(self) -> int:
        return env_steps(
            self.settings, self.training_env, self.num_timesteps, self.resumed.env_steps
        )


class Checkpoints(BaseCallback):
    """``checkpoints/model_<timesteps>.zip`` every ``settings.checkpoint_every`` timesteps (the
    rl model format), recording the training wall time (``wall_s``) and the decision points
    (``env_steps``) so far, where a resumed run goes on from."""

    def __init__(
        self,
        settings: Settings,
        folder: Path,
        metadata: dict[str, Any],
        resumed: Resumed = Resumed(),
    ) -> None:
        super().__init__()
        self.settings, self.folder, self.metadata = settings, folder, metadata
        self.every, self.resumed = settings.checkpoint_every, resumed
        self.folder.mkdir(parents=True, exist_ok=True)

    def _on_training_start(self) -> None:
        self._start_wall = time.perf_counter()
        self._next = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            save(self.model, checkpoint_path(self.folder, self.num_timesteps), self.stand())
        return True

    def stand(self) -> dict[str, Any]:
        """The metadata of a model saved now: the run's, and where training stands."""
        return {
            **self.metadata,
            "timesteps": self.num_timesteps,
            "wall_s": time.perf_counter() - self._start_wall + self.resumed.wall_s,
            "env_steps": env_steps(
                self.settings, self.training_env, self.num_timesteps, self.resumed.env_steps
            ),
        }


def checkpoint_path(folder: Path, timesteps: int) -> Path:
    """``folder/model_<timesteps>.zip``, zero-padded so that names sort by timesteps."""
    return folder / f"model_{timesteps:010d}.zip"


def latest_checkpoint(folder: Path) -> Path | None:
    """The checkpoint with the most timesteps in ``folder`` (None when there is none)."""
    found = sorted(folder.glob("model_*.zip"))
    return found[-1] if found else None


class Evaluation(BaseCallback):
    """The current policy as a coordinator on the held-out episodes, every ``eval_every``
    timesteps and at the end: ``eval/coverage``, ``eval/coverage_mean``, ``eval/t90_s``
    (means), ``eval/coverage/<map>``, and the rows of ``eval.csv`` (its ``train_*`` columns:
    where training was)."""

    FIELDS = (
        "train_timesteps",
        "train_env_steps",
        "train_wall_s",
        *EpisodeResult.__dataclass_fields__,
    )

    def __init__(self, settings: Settings, out: Path, resumed: Resumed = Resumed()) -> None:
        super().__init__()
        self.settings = settings
        self.resumed = resumed
        self.jobs = evaluation_jobs(settings.eval_maps, settings.eval_episodes, settings.eval_seed)
        self.env_settings = settings.env_settings()
        self.csv = CsvLog(out / "eval.csv", self.FIELDS)
        self.baselines_csv = CsvLog(out / "baselines.csv", EpisodeResult.__dataclass_fields__)

    def _on_training_start(self) -> None:
        self._start_wall = time.perf_counter()
        every = self.settings.eval_every
        self._next = (self.num_timesteps // every + 1) * every if every else None
        self._last: int | None = None
        if self.settings.eval_baselines and not self.baselines_csv.path.exists():
            self.run_baselines()

    def run_baselines(self) -> None:
        """The scripted coordinators on the evaluation episodes, once per run."""
        results = reference_results(self.settings.eval_baselines, self.jobs, self.env_settings)
        self.baselines_csv.write(r.row() for r in results)
        for name in self.settings.eval_baselines:
            mine = [r.coverage for r in results if r.method == name]
            print(f"[eval] baseline {name}: coverage {np.mean(mine):.1%}", flush=True)

    def _on_step(self) -> bool:
        if self._next is not None and self.num_timesteps >= self._next:
            self._next += self.settings.eval_every
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if self._last != self.num_timesteps:
            self.evaluate()
            self.logger.dump(self.num_timesteps)

    def evaluate(self) -> list[EpisodeResult]:
        self._last = self.num_timesteps
        coordinator = RLCoordinator.from_model(self.model, deterministic=True)
        results = [
            evaluation_episode(coordinator, "rl", m, seed, self.env_settings)
            for m, seed in self.jobs
        ]
        steps = env_steps(
            self.settings, self.training_env, self.num_timesteps, self.resumed.env_steps
        )
        wall = time.perf_counter() - self._start_wall + self.resumed.wall_s
        self.csv.write(
            {
                "train_timesteps": self.num_timesteps,
                "train_env_steps": steps,
                "train_wall_s": wall,
                **r.row(),
            }
            for r in results
        )
        self.logger.record("eval/coverage", float(np.mean([r.coverage for r in results])))
        self.logger.record("eval/coverage_mean", float(np.mean([r.coverage_mean for r in results])))
        self.logger.record(
            "eval/t90_s",
            float(np.nanmean([r.t90_s for r in results]))
            if any(np.isfinite(r.t90_s) for r in results)
            else float("nan"),
        )
        for m in self.settings.eval_maps:
            self.logger.record(
                f"eval/coverage/{m}", float(np.mean([r.coverage for r in results if r.map == m]))
            )
        print(
            f"[eval] {self.num_timesteps} timesteps: coverage "
            f"{np.mean([r.coverage for r in results]):.1%}, time-averaged "
            f"{np.mean([r.coverage_mean for r in results]):.1%}",
            flush=True,
        )
        return results
