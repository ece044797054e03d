"""The settings of a training run, in one dataclass; each field's docstring is its ``--help``.

``parse(argv)`` turns ``python -m train ppo|central [--option value ...]`` into ``Settings``;
field ``foo_bar`` is the option ``--foo-bar``. A list field takes several values
(``--map procedural hospital``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import textwrap
from dataclasses import dataclass, field
from typing import Any

from acslam_env.cli_errors import program_name
from acslam_env.cli_settings import parse_env_settings
from acslam_env.errors import ConfigError
from acslam_env.wrappers.multi_map import REWARDS, parse_map_spec

ALGORITHM_NAMES = ("ppo", "central")
# Names a settings.json held before a setting was renamed, read as today's
# (``Settings.from_saved``).
RENAMED = {"way": "algorithm"}


@dataclass
class Settings:
    """Settings of ``python -m train``."""

    algorithm: str = "ppo"
    """ppo: decentralised PPO, one shared policy for every robot over the ParallelEnv through
    SuperSuit; central: MaskablePPO on the server's env (acslam_env.wrappers.CentralEnv), one
    step per served robot"""
    map: list[str] = field(default_factory=lambda: ["procedural"])
    """maps to train on, one drawn per episode: a preset, PRESET:SEED, PRESET:random (a fresh
    layout every episode), procedural (= small:random) or a map_server yaml"""
    robots: list[int] = field(default_factory=lambda: [3])
    """number of robots (num_robots); central: several counts (--robots 2 3 4 5 6), one drawn
    per episode (MultiMapEnv(robots=...)), evaluation with the largest; ppo: one count (its
    SuperSuit vec env needs a fixed set of agents)"""
    coordination: str = "async"
    """async: decide when any robot is idle; sync: when all are"""
    timesteps: int = 100_000
    """training samples (SB3 timesteps) in all: robot decisions for ppo (robots per env step,
    busy robots included), served-robot assignments for central"""
    seed: int = 0
    """seed of the run (env episodes, network initialisation)"""
    out: str = "runs/train"
    """output folder: settings.json, model.zip, checkpoints/, tb/ (TensorBoard), eval.csv,
    episodes.csv, baselines.csv, progress.csv, learning_curve.png"""
    resume: bool = False
    """continue the run in --out from its latest checkpoint (the final model.zip is one too),
    with its saved settings (--timesteps may raise the total); its CSV logs are cut back to
    that checkpoint"""
    overwrite: bool = False
    """delete the files of the run in --out (settings.json, model.zip, checkpoints/, tb/, the
    CSV logs, ...) and train afresh; without it (or --resume) an --out holding a run is
    refused"""
    max_time_s: float = 300.0
    """episode length [s] of simulated time (max_time_s)"""
    max_candidates: int = 32
    """size of the candidate table K (the model's spaces depend on it)"""
    map_crop_px: int = 0
    """side [px] of the egocentric map crop given to the policy (obs_map_crop_px); 0: none"""
    hand_points: bool = False
    """central: each served robot first chooses how many points to hand the server (which
    charges server time per point under the ahmed2024 profile), then its goal among them
    (CentralEnv(hand_points=True))"""
    bc_episodes: int = 0
    """central with --hand-points: record this many episodes of acslam's choices
    (train/imitation.py) as a Minari dataset in --out/minari and clone them (policy and value)
    before PPO; 0: start PPO from scratch"""
    bc_epochs: int = 50
    """epochs of behaviour cloning over that dataset"""
    reward: str = "coverage"
    """coverage: percentage points of the reachable free area (map-size free); coverage_time:
    those weighted by the share of the episode left (the return is the time-averaged
    coverage); area: the env's m²"""
    env: list[str] = field(default_factory=list)
    """more env settings as NAME=VALUE (VALUE read as JSON, else as a string, as python -m
    evaluate does), e.g. slam=perfect server_capacity=2 odometry_alphas=[0.1,0.2,0.3,0.4]"""
    num_envs: int = 2
    """env copies (each with its robots for ppo), stepped in turn in this process"""
    subprocesses: bool = False
    """central: step each env copy in its own process (SB3's SubprocVecEnv), so the copies
    run in parallel on several cores"""
    n_steps: int = 128
    """steps per env (per vec slot) in each rollout"""
    batch_size: int = 256
    """minibatch size"""
    n_epochs: int = 10
    """epochs over each rollout"""
    learning_rate: float = 3e-4
    """Adam learning rate"""
    anneal_lr: bool = True
    """anneal the learning rate linearly to 0"""
    gamma: float = 0.99
    """discount per decision point"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_coef: float = 0.2
    """PPO clip range"""
    ent_coef: float = 0.01
    """entropy bonus coefficient"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """gradient norm clip"""
    hidden: int = 64
    """width of the candidate-scoring network's layers"""
    checkpoint_every: int = 10_000
    """save a checkpoint every this many timesteps"""
    eval_every: int = 15_000
    """evaluate on held-out seeds every this many timesteps (and at the end); 0: only at the
    end"""
    eval_maps: list[str] = field(default_factory=lambda: ["hospital"])
    """maps of the evaluation episodes (same spec syntax as --map; PRESET:random takes its
    layout from the episode's seed); the default, hospital, is a kind of building procedural
    training never sees, and big enough that the methods differ by max_time_s"""
    eval_episodes: int = 2
    """evaluation episodes per map"""
    eval_seed: int = 1000
    """seed of the first evaluation episode (held out: training draws its own)"""
    eval_baselines: list[str] = field(default_factory=lambda: ["random", "frontier"])
    """scripted coordinators run once on the evaluation episodes, drawn as reference lines"""
    curriculum_fraction: float = 0.0
    """central: a curriculum over the first this share of --timesteps, its level rising
    linearly from 0 (the smallest robot count on the smallest maps) to 1 (everything; from
    then on), set on every env copy before each rollout (MultiMapEnv.set_curriculum); 0: no
    curriculum"""
    threads: int = 1
    """torch CPU threads"""

    def __post_init__(self) -> None:
        # A single count (a saved run's settings.json, Settings(robots=3)) is a list of one.
        if isinstance(self.robots, int) and not isinstance(self.robots, bool):
            self.robots = [self.robots]

    @property
    def robot_counts(self) -> tuple[int, ...]:
        """The distinct robot counts of ``--robots``, ascending."""
        return tuple(sorted(set(self.robots)))

    @property
    def num_robots(self) -> int:
        """The largest robot count: the env setting of evaluation (and the only one of ppo)."""
        return max(self.robots)

    @classmethod
    def from_saved(cls, saved: dict[str, Any]) -> Settings:
        """The settings a run's ``settings.json`` records (its ``"settings"``), under today's
        names (an older file's ``way`` is ``algorithm``: ``RENAMED``); names no longer known
        are left out."""
        fields = {f.name for f in dataclasses.fields(cls)}
        named = {RENAMED.get(k, k): v for k, v in saved.items()}
        return cls(**{k: v for k, v in named.items() if k in fields})

    def validate(self) -> None:
        """Raise ConfigError naming the first bad setting."""
        if self.algorithm not in ALGORITHM_NAMES:
            raise ConfigError(
                f"algorithm is {self.algorithm!r}; allowed: {', '.join(ALGORITHM_NAMES)}"
            )
        if self.reward not in REWARDS:
            raise ConfigError(f"reward is {self.reward!r}; allowed: {', '.join(REWARDS)}")
        if not self.robots or not all(
            isinstance(n, int) and not isinstance(n, bool) for n in self.robots
        ):
            raise ConfigError(f"--robots takes one or more integers, got {self.robots!r}")
        if min(self.robots) < 1:
            raise ConfigError(f"--robots must be >= 1, got {min(self.robots)}")
        if len(self.robot_counts) > 1 and self.algorithm != "central":
            raise ConfigError(
                f"--robots {' '.join(map(str, self.robot_counts))}: several "
                "robot counts are for central training; ppo's SuperSuit vec env "
                "needs a fixed set of agents: give one count"
            )
        if not 0.0 <= self.curriculum_fraction <= 1.0:
            raise ConfigError(
                f"--curriculum-fraction must lie in [0, 1], got {self.curriculum_fraction}"
            )
        if self.curriculum_fraction and self.algorithm != "central":
            raise ConfigError(
                "--curriculum-fraction is for central training (its env copies "
                "take the level through env_method)"
            )
        for name in (
            "timesteps",
            "num_envs",
            "n_steps",
            "batch_size",
            "n_epochs",
            "hidden",
            "checkpoint_every",
            "eval_episodes",
            "threads",
            "max_candidates",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(
                    f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}"
                )
        for name in ("eval_every", "map_crop_px", "seed", "eval_seed", "bc_episodes", "bc_epochs"):
            if getattr(self, name) < 0:
                raise ConfigError(
                    f"--{name.replace('_', '-')} must be >= 0, got {getattr(self, name)}"
                )
        if self.subprocesses and self.algorithm != "central":
            raise ConfigError(
                "--subprocesses is for central training; ppo steps its SuperSuit "
                "vec env in this process"
            )
        if self.bc_episodes and not (self.algorithm == "central" and self.hand_points):
            raise ConfigError(
                "--bc-episodes clones acslam on the server's env: it needs "
                "central training with --hand-points"
            )
        if not self.map:
            raise ConfigError("--map needs at least one map spec")
        if self.resume and self.overwrite:
            raise ConfigError(
                "--resume continues the run in --out, --overwrite deletes it: give one of them"
            )
        for option, specs in (("--map", self.map), ("--eval-maps", self.eval_maps)):
            for spec in specs:
                try:
                    parse_map_spec(spec)
                except ConfigError as err:
                    raise ConfigError(f"{option}: {err}") from None
        self.env_settings()

    def env_settings(self) -> dict[str, Any]:
        """The env settings of the run (every map): robots (the largest count),
        coordination, ... and ``--env``."""
        settings: dict[str, Any] = {
            "num_robots": self.num_robots,
            "coordination": self.coordination,
            "max_time_s": self.max_time_s,
            "max_candidates": self.max_candidates,
            "obs_map_crop_px": self.map_crop_px,
        }
        settings.update(parse_env_settings(self.env))
        return settings


def field_docs(cls: type) -> dict[str, str]:
    """Each field's docstring (the string literal after it in the class body)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, after in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def parser() -> argparse.ArgumentParser:
    """The command line of ``python -m train ppo|central``."""
    p = argparse.ArgumentParser(
        prog=program_name("train"),
        description="Train an RL coordinator on acslam_env (Stable-Baselines3). "
        "`python -m train plot DIR` draws a run's learning curve.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    docs = field_docs(Settings)
    for f in dataclasses.fields(Settings):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if f.name == "algorithm":
            p.add_argument("algorithm", choices=ALGORITHM_NAMES, help=docs[f.name])
            continue
        flag = "--" + f.name.replace("_", "-")
        if isinstance(default, bool):
            p.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=default, help=docs[f.name]
            )
        elif isinstance(default, list):
            p.add_argument(
                flag,
                nargs="*" if f.name in ("env", "eval_baselines") else "+",
                type=int if f.name == "robots" else str,
                default=default,
                help=docs[f.name],
            )
        else:
            p.add_argument(flag, type=type(default), default=default, help=docs[f.name])
    return p


def parse(argv: list[str] | None = None) -> tuple[Settings, set[str]]:
    """Settings from the command line, and the names of the options given explicitly."""
    p = parser()
    namespace = p.parse_args(argv)
    defaults = p.parse_args([namespace.algorithm])
    given = {k for k, v in vars(namespace).items() if v != getattr(defaults, k)}
    settings = Settings(**vars(namespace))
    settings.validate()
    return settings, given
