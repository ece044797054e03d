"""IPPO and MAPPO on the AC-SLAM ParallelEnv through TorchRL.

    python -m train.marl --algo mappo --map small --robots 2 --max-time-s 120 \\
        --frames 2000 --out runs/mappo
    python -m train.marl --algo ippo --frames 2000 --out runs/ippo
    python -m train.marl --help

Each robot is an agent of one TorchRL group, ``"robot"``; one actor network with shared
parameters acts for every robot from its own observation (the ``FlatLayout`` vector: the
candidate table row by row, then the robot's ``self`` vector), and a masked categorical samples
from the env's ``action_mask``, so an action the env does not allow is never sampled (a busy
robot, WAIT only, has log-prob 0 and entropy 0: no policy gradient, as in ``python -m train
ppo``). The two algorithms differ in the critic only:

- **IPPO** (independent PPO; de Witt et al. 2020, "Is Independent Learning All You Need in the
  StarCraft Multi-Agent Challenge?", arXiv:2011.09533): each robot's value from its own
  observation (``MultiAgentMLP(centralised=False)``).
- **MAPPO** (Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent
  Games", NeurIPS Datasets and Benchmarks, arXiv:2103.01955): a centralised critic, trained
  with global information and not needed to act. ``--critic-input state`` (default) gives each
  robot's value the env's global ``state()`` (merged map at ``state_map_px``², every robot's
  pose, goal and idle flag) beside its own observation, the paper's "agent-specific global
  state"; ``--critic-input obs`` concatenates every robot's observation
  (``MultiAgentMLP(centralised=True)``), TorchRL's multi-agent PPO tutorial.

The loss is TorchRL's ``ClipPPOLoss`` (Schulman et al. 2017, arXiv:1707.06347) with GAE
(Schulman et al. 2016, arXiv:1506.02438) on every robot's team reward; data come from a
``torchrl.collectors.Collector`` (TorchRL 0.15's name for the former
``SyncDataCollector``) over ``torchrl.envs.PettingZooWrapper(..., use_mask=True,
return_state=True)``. The env's rewards are the same for every robot (a team reward); episodes
end for all robots together. A frame is one env step (one decision point; every robot acts).

Why TorchRL directly and not BenchMARL (built on TorchRL, with the same MAPPO / IPPO): a custom
PettingZoo env in BenchMARL is a new ``TaskClass`` (an env factory and about ten spec methods:
group map, observation, state, action, action-mask and info specs, max steps) plus a Hydra yaml
registered under its task tree (as read in BenchMARL's source; it was not installed here), and
its ``Experiment`` owns the training loop. Here the env is
wrapped once by ``PettingZooWrapper``, the loop is on this page, and the same builders
(``make_env``, ``make_actor``, ``make_critic``, ``make_loss``, ``ppo_update``) serve the Ray
collectors of ``train.ray_rollouts``.

Output (``--out``): ``policy.pt`` (``{"actor": state_dict, "critic": state_dict}``),
``settings.json`` (these settings and the spaces the networks were built for) and
``progress.csv`` (one row per batch: frames, frames/s, mean episode return, final coverage,
losses). ``load_actor(out)`` rebuilds the trained actor. An --out that holds a run already is
refused, naming what differs, unless ``--overwrite`` (there is no resume).

Needs the ``marl`` extra (``pip install -e ".[marl]"``: torchrl, tensordict; torch comes with
them).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import PettingZooWrapper, RewardSum, TransformedEnv
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from acslam_env.cli_errors import run_command
from acslam_env.cli_settings import parse_env_settings
from acslam_env.errors import ConfigError
from acslam_env.wrappers import FlatLayout, MultiMapEnv

from .run_folder import claim, setting_differences
from .settings import field_docs

__all__ = [
    "GROUP",
    "OBS",
    "MarlSettings",
    "ScalarInfos",
    "StateCritic",
    "batch_stats",
    "load_actor",
    "local_collector",
    "make_actor",
    "make_critic",
    "make_env",
    "make_loss",
    "parse",
    "ppo_update",
    "train",
]

GROUP = "robot"  # TorchRL groups agents "robot_0", "robot_1", ... under this name
# FlatLayout's {"observation", "action_mask"}: PettingZooWrapper moves the mask to
# ("robot", "action_mask") and keeps the rest of the Dict under ("robot", "observation").
OBS = (GROUP, "observation", "observation")
ALGOS = ("ippo", "mappo")
# The actor is not recurrent: no InitTracker / primer transforms for the collector to add
# (without this, TorchRL 0.15 warns that v0.16 will add them).
COLLECTOR_KWARGS = {"auto_register_policy_transforms": False}
CRITIC_INPUTS = ("state", "obs")


@dataclass
class MarlSettings:
    """Settings of ``python -m train.marl``."""

    algo: str = "mappo"
    """ippo: each robot's critic sees its own observation; mappo: a centralised critic (see
    --critic-input)"""
    critic_input: str = "state"
    """mappo's critic input: state (the env's global state() beside the robot's own
    observation) or obs (every robot's observation, concatenated)"""
    map: list[str] = field(default_factory=lambda: ["small"])
    """maps to train on, one drawn per episode (as python -m train): a preset, PRESET:SEED,
    PRESET:random, procedural or a map_server yaml"""
    robots: int = 2
    """number of robots (num_robots)"""
    coordination: str = "async"
    """async: decide when any robot is idle; sync: when all are"""
    max_time_s: float = 120.0
    """episode length [s] of simulated time (max_time_s)"""
    max_candidates: int = 32
    """size of the candidate table K (the networks' sizes depend on it)"""
    reward: str = "coverage"
    """coverage: percentage points of the reachable free area; coverage_time: those weighted
    by the share of the episode left; area: the env's m² (acslam_env.wrappers.MultiMapEnv)"""
    env: list[str] = field(default_factory=list)
    """more env settings as NAME=VALUE (VALUE read as JSON, else as a string)"""
    frames: int = 2000
    """env steps (decision points) to train on, in all"""
    frames_per_batch: int = 200
    """env steps collected per PPO update"""
    epochs: int = 4
    """epochs over each batch"""
    minibatch_size: int = 50
    """env steps per minibatch (each with every robot)"""
    lr: float = 3e-4
    """Adam learning rate"""
    gamma: float = 0.99
    """discount per decision point"""
    lmbda: float = 0.95
    """GAE lambda"""
    clip_epsilon: float = 0.2
    """PPO clip range"""
    entropy_coef: float = 0.01
    """entropy bonus weight"""
    max_grad_norm: float = 1.0
    """gradient clipping norm"""
    hidden: int = 128
    """units per hidden layer of the actor and the critic (two layers each)"""
    torch_threads: int = 1
    """CPU threads of torch in the learner's process (torch.set_num_threads): the networks are
    small and the env steps cost most; on a busy 2-core machine one update of 200 frames took
    0.25 s with 1 thread and 8.2 s with 2. Ray sets each Ray worker's OMP_NUM_THREADS to its
    CPUs (--cpus-per-worker)"""
    seed: int = 0
    """seed of the run (env episodes, network initialisation, sampling in this process)"""
    out: str = "runs/marl"
    """output folder: policy.pt, settings.json, progress.csv; one that holds them already is
    refused (train.run_folder) unless --overwrite"""
    overwrite: bool = False
    """delete policy.pt, settings.json and progress.csv in --out first, and train afresh"""

    def validate(self) -> None:
        """Raise ``ConfigError`` (a ``ValueError``) naming a bad setting."""
        if self.algo not in ALGOS:
            raise ConfigError(f"--algo must be one of {', '.join(ALGOS)}; got {self.algo!r}")
        if self.critic_input not in CRITIC_INPUTS:
            raise ConfigError(
                f"--critic-input must be one of {', '.join(CRITIC_INPUTS)}; "
                f"got {self.critic_input!r}"
            )
        for name in (
            "frames",
            "frames_per_batch",
            "epochs",
            "minibatch_size",
            "hidden",
            "robots",
            "torch_threads",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(
                    f"--{name.replace('_', '-')} must be >= 1; got {getattr(self, name)}"
                )
        if self.minibatch_size > self.frames_per_batch:
            raise ConfigError(
                f"--minibatch-size ({self.minibatch_size}) must be <= "
                f"--frames-per-batch ({self.frames_per_batch})"
            )

    def env_settings(self) -> dict[str, Any]:
        """The keywords of ``MultiMapEnv`` / ``acslam_env.parallel_env``."""
        return {
            "num_robots": self.robots,
            "coordination": self.coordination,
            "max_time_s": self.max_time_s,
            "max_candidates": self.max_candidates,
            **parse_env_settings(self.env),
        }


# --------------------------------------------------------------------------------- env
class ScalarInfos(BaseParallelWrapper):
    """Keep the numeric entries of each agent's infos (``coverage``, ``time_s``, ...).

    ``PettingZooWrapper`` turns every info entry into a tensor of a fixed shape read at the
    first reset; the env's ``events`` (a list of dicts), ``candidates_xy_m`` (K', 2) and
    ``map`` (a string) are not such tensors, so they are left out.
    """

    KEYS = ("coverage", "explored_m2", "time_s")

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return observations, self._scalar(infos)

    def step(self, actions: Mapping[str, Any]):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return observations, rewards, terminations, truncations, self._scalar(infos)

    def state(self):
        return self.env.state()

    @property
    def state_space(self):
        return self.env.state_space

    def _scalar(self, infos: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, float]]:
        return {agent: {k: float(info[k]) for k in self.KEYS} for agent, info in infos.items()}


def acslam_parallel_env(settings: MarlSettings) -> ParallelEnv:
    """The PettingZoo env the networks see: ``FlatLayout`` over ``MultiMapEnv``, numeric
    infos only."""
    inner = MultiMapEnv(maps=settings.map, reward=settings.reward, **settings.env_settings())
    return ScalarInfos(FlatLayout(inner))


def make_env(settings: MarlSettings, seed: int | None = None) -> TransformedEnv:
    """The TorchRL env: ``PettingZooWrapper`` with the agent mask and the global state, and
    each robot's episode return summed under ``("robot", "episode_reward")``."""
    env = PettingZooWrapper(
        acslam_parallel_env(settings),
        use_mask=True,
        return_state=True,
        categorical_actions=True,
        seed=settings.seed if seed is None else seed,
    )
    if list(env.group_map) != [GROUP]:
        raise ConfigError(f"expected one agent group {GROUP!r}; got {env.group_map}")
    return TransformedEnv(
        env, RewardSum(in_keys=[(GROUP, "reward")], out_keys=[(GROUP, "episode_reward")])
    )


# --------------------------------------------------------------------------------- networks
def _sizes(env: TransformedEnv) -> tuple[int, int, int, int]:
    """(robots, observation size, actions, state size) from the env's specs."""
    obs = env.observation_spec[OBS]
    action = env.full_action_spec[GROUP, "action"]
    return obs.shape[0], obs.shape[-1], int(action.space.n), env.observation_spec["state"].shape[-1]


def make_actor(env: TransformedEnv, settings: MarlSettings) -> ProbabilisticActor:
    """One shared MLP maps each robot's observation to action logits; ``MaskedCategorical``
    over the env's ``action_mask`` samples the action and its log-prob."""
    n_agents, n_obs, n_actions, _ = _sizes(env)
    net = MultiAgentMLP(
        n_agent_inputs=n_obs,
        n_agent_outputs=n_actions,
        n_agents=n_agents,
        centralised=False,
        share_params=True,
        depth=2,
        num_cells=settings.hidden,
        activation_class=nn.Tanh,
    )
    module = TensorDictModule(net, in_keys=[OBS], out_keys=[(GROUP, "logits")])
    return ProbabilisticActor(
        module,
        spec=env.full_action_spec[GROUP, "action"],
        in_keys={"logits": (GROUP, "logits"), "mask": (GROUP, "action_mask")},
        out_keys=[(GROUP, "action")],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=(GROUP, "action_log_prob"),
    )


class StateCritic(nn.Module):
    """MAPPO's agent-specific global state: each robot's value from the env's global state
    (shared by all robots) beside its own observation, one MLP for every robot."""

    def __init__(self, n_state: int, n_obs: int, n_agents: int, hidden: int) -> None:
        super().__init__()
        self.mlp = MultiAgentMLP(
            n_agent_inputs=n_state + n_obs,
            n_agent_outputs=1,
            n_agents=n_agents,
            centralised=False,
            share_params=True,
            depth=2,
            num_cells=hidden,
            activation_class=nn.Tanh,
        )

    def forward(self, state: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        # state (..., S), observation (..., n_agents, O) -> value (..., n_agents, 1)
        shared = state.unsqueeze(-2).expand(*observation.shape[:-1], state.shape[-1])
        return self.mlp(torch.cat([shared, observation], dim=-1))


def make_critic(env: TransformedEnv, settings: MarlSettings) -> TensorDictModule:
    """The value of each robot, ``("robot", "state_value")``: IPPO from its own observation,
    MAPPO from the global state (or every robot's observation)."""
    n_agents, n_obs, _, n_state = _sizes(env)
    out = [(GROUP, "state_value")]
    if settings.algo == "mappo" and settings.critic_input == "state":
        return TensorDictModule(
            StateCritic(n_state, n_obs, n_agents, settings.hidden),
            in_keys=["state", OBS],
            out_keys=out,
        )
    net = MultiAgentMLP(
        n_agent_inputs=n_obs,
        n_agent_outputs=1,
        n_agents=n_agents,
        centralised=settings.algo == "mappo",
        share_params=True,
        depth=2,
        num_cells=settings.hidden,
        activation_class=nn.Tanh,
    )
    return TensorDictModule(net, in_keys=[OBS], out_keys=out)


def make_loss(
    actor: ProbabilisticActor, critic: TensorDictModule, settings: MarlSettings
) -> ClipPPOLoss:
    """``ClipPPOLoss`` on the group's keys, with GAE as its value estimator."""
    loss = ClipPPOLoss(
        actor_network=actor,
        critic_network=critic,
        clip_epsilon=settings.clip_epsilon,
        entropy_coeff=settings.entropy_coef,
        normalize_advantage=True,
    )
    loss.set_keys(
        reward=(GROUP, "reward"),
        action=(GROUP, "action"),
        sample_log_prob=(GROUP, "action_log_prob"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
        advantage=(GROUP, "advantage"),
        value_target=(GROUP, "value_target"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=settings.gamma, lmbda=settings.lmbda)
    return loss


# --------------------------------------------------------------------------------- learning
def ppo_update(
    loss: ClipPPOLoss,
    optimiser: torch.optim.Optimizer,
    batch: TensorDictBase,
    settings: MarlSettings,
    generator: torch.Generator,
) -> dict[str, float]:
    """GAE on ``batch`` (time is its last batch dimension), then ``--epochs`` passes of
    shuffled minibatches; the mean of each loss term."""
    with torch.no_grad():
        loss.value_estimator(
            batch,
            params=loss.critic_network_params,
            target_params=loss.target_critic_network_params,
        )
    flat = batch.reshape(-1)
    sums: dict[str, float] = {}
    steps = 0
    for _ in range(settings.epochs):
        order = torch.randperm(flat.shape[0], generator=generator)
        for start in range(0, flat.shape[0] - settings.minibatch_size + 1, settings.minibatch_size):
            terms = loss(flat[order[start : start + settings.minibatch_size]])
            total = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
            optimiser.zero_grad()
            total.backward()
            nn.utils.clip_grad_norm_(loss.parameters(), settings.max_grad_norm)
            optimiser.step()
            for key in ("loss_objective", "loss_critic", "loss_entropy", "entropy"):
                sums[key] = sums.get(key, 0.0) + float(terms[key].detach())
            steps += 1
    return {k: v / max(steps, 1) for k, v in sums.items()}


def batch_stats(batch: TensorDictBase) -> dict[str, float | int]:
    """Episodes that ended in ``batch``: their number, mean return (per robot: the team's) and
    mean final coverage."""
    done = batch["next", "done"].squeeze(-1)  # (..., T)
    returns = batch["next", GROUP, "episode_reward"].mean(dim=(-2, -1))[done]
    coverage = batch["next", GROUP, "info", "coverage"].mean(dim=-1)[done]
    return {
        "episodes": int(done.sum()),
        "episode_return": float(returns.mean()) if done.any() else float("nan"),
        "final_coverage": float(coverage.mean()) if done.any() else float("nan"),
    }


def local_collector(
    env: TransformedEnv, actor: ProbabilisticActor, settings: MarlSettings
) -> Collector:
    """One env stepped in this process: batches of ``--frames-per-batch`` env steps."""
    return Collector(
        env,
        actor,
        frames_per_batch=settings.frames_per_batch,
        total_frames=settings.frames,
        device="cpu",
        **COLLECTOR_KWARGS,
    )


def train(settings: MarlSettings, make_collector: Callable[..., Any] = local_collector) -> Path:
    """Train, with batches from ``make_collector(env, actor, settings)`` (``env``: this
    process's copy, which sizes the networks): a TorchRL collector, or anything that iterates
    over batches and has ``update_policy_weights_()`` and ``shutdown()``; write ``--out``;
    return its path."""
    settings.validate()
    out = Path(settings.out)
    claim(out, MARL_FILES, settings.overwrite, _differences(settings, out))
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(settings.seed)  # TorchRL's modules initialise from torch's generator
    torch.set_num_threads(settings.torch_threads)
    env = make_env(settings)
    actor, critic = make_actor(env, settings), make_critic(env, settings)
    loss = make_loss(actor, critic, settings)
    optimiser = torch.optim.Adam(loss.parameters(), lr=settings.lr)
    generator = torch.Generator().manual_seed(settings.seed)
    collector = make_collector(env, actor, settings)
    print(_hyperparameter_table(settings))
    rows: list[dict[str, Any]] = []
    frames, start, tick = 0, time.perf_counter(), time.perf_counter()
    for batch in collector:  # (T,) from one env, (collectors, T) from several
        collect_s = time.perf_counter() - tick
        terms = ppo_update(loss, optimiser, batch, settings, generator)
        collector.update_policy_weights_()  # the collector's actor copies take the new weights
        frames += batch.numel()
        row = {
            "frames": frames,
            "collect_frames_per_s": batch.numel() / collect_s,
            "frames_per_s": frames / (time.perf_counter() - start),
            **batch_stats(batch),
            **terms,
        }
        rows.append(row)
        print(
            " ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
            ),
            flush=True,
        )
        tick = time.perf_counter()
    collector.shutdown()
    save(out, settings, env, actor, critic, rows)
    env.close()
    print(
        f"saved {out / 'policy.pt'}: {frames} frames in {time.perf_counter() - start:.1f} s, "
        f"{frames / (time.perf_counter() - start):.1f} frames/s"
    )
    return out


# --------------------------------------------------------------------------------- output
MARL_FILES = ("policy.pt", "settings.json", "progress.csv")  # what save() writes


def _differences(settings: MarlSettings, out: Path) -> list[str] | None:
    """How ``settings`` differ from the run's in ``out`` (None: no readable settings.json)."""
    try:
        saved = json.loads((out / "settings.json").read_text())["settings"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return setting_differences(dataclasses.asdict(settings), saved, ignored=("out", "overwrite"))


def save(
    out: Path,
    settings: MarlSettings,
    env: TransformedEnv,
    actor: nn.Module,
    critic: nn.Module,
    rows: list[dict[str, Any]],
) -> None:
    """``policy.pt``, ``settings.json`` and ``progress.csv`` in ``out``."""
    n_agents, n_obs, n_actions, n_state = _sizes(env)
    torch.save({"actor": actor.state_dict(), "critic": critic.state_dict()}, out / "policy.pt")
    meta = {
        "settings": dataclasses.asdict(settings),
        "spaces": {
            "robots": n_agents,
            "observation": n_obs,
            "actions": n_actions,
            "state": n_state,
        },
        "torchrl_group": GROUP,
    }
    (out / "settings.json").write_text(json.dumps(meta, indent=2) + "\n")
    if rows:
        with open(out / "progress.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


def load_actor(out: str | Path) -> tuple[ProbabilisticActor, MarlSettings]:
    """The trained actor of a ``python -m train.marl`` output folder, and its settings."""
    out = Path(out)
    meta = json.loads((out / "settings.json").read_text())
    names = {f.name for f in dataclasses.fields(MarlSettings)}  # a Ray run saves more
    settings = MarlSettings(**{k: v for k, v in meta["settings"].items() if k in names})
    env = make_env(settings)
    actor = make_actor(env, settings)
    actor.load_state_dict(torch.load(out / "policy.pt", weights_only=True)["actor"])
    env.close()
    return actor, settings


def _hyperparameter_table(settings: MarlSettings) -> str:
    rows = "\n".join(f"|{k}|{v}|" for k, v in dataclasses.asdict(settings).items())
    return f"|param|value|\n|-|-|\n{rows}"


# --------------------------------------------------------------------------------- command line
def parser(
    cls: type = MarlSettings,
    prog: str = "python -m train.marl",
    description: str = "IPPO / MAPPO on acslam_env through TorchRL.",
) -> argparse.ArgumentParser:
    """A command line with one option per dataclass field (its docstring is the help)."""
    p = argparse.ArgumentParser(
        prog=prog, description=description, formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    docs = {}
    for base in reversed(cls.__mro__[:-1]):  # a subclass's fields after its bases'
        docs.update(field_docs(base))
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        flag = "--" + f.name.replace("_", "-")
        if isinstance(default, bool):
            p.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=default, help=docs.get(f.name)
            )
        elif isinstance(default, list):
            p.add_argument(
                flag, nargs="*" if f.name == "env" else "+", default=default, help=docs.get(f.name)
            )
        else:
            p.add_argument(flag, type=type(default), default=default, help=docs.get(f.name))
    return p


def parse(
    argv: list[str] | None = None, cls: type[MarlSettings] = MarlSettings, **options: str
) -> MarlSettings:
    """Settings of ``cls`` from the command line (validated); ``options``: the ``parser``'s
    ``prog`` and ``description``."""
    settings = cls(**vars(parser(cls, **options).parse_args(argv)))
    settings.validate()
    return settings


def main(argv: list[str] | None = None) -> int:
    """``python -m train.marl ARGV``; a bad setting prints ``error: ...`` and returns 2."""

    def command() -> None:
        train(parse(argv))

    return run_command(command)


if __name__ == "__main__":
    sys.exit(main())
