"""IPPO / MAPPO with rollouts collected by Ray actors: training beyond one machine.

    python -m train.ray_rollouts --workers 2 --algo mappo --map small --robots 2 \\
        --max-time-s 60 --frames 1000 --frames-per-batch 200 --out runs/mappo_ray
    python -m train.ray_rollouts --help

The learner is ``train.marl``'s (the same networks, ``ClipPPOLoss``, GAE, minibatch loop and
output folder); only the data come from elsewhere. TorchRL's Ray-backed collector,
``torchrl.collectors.distributed.RayCollector`` (``Collector(backend="ray", ...)`` builds the
same), starts ``--workers`` Ray actors, each a ``torchrl.collectors.Collector`` over its own
copy of the AC-SLAM env (``train.marl.make_env``, seeded ``--seed + 1000 · (i + 1)``) acting
with a copy of the actor, its episodes going on from one batch to the next. With ``sync=True``
each iteration waits for every worker and yields their ``--frames-per-batch / --workers`` env
steps each, stacked as a ``(workers, T)`` batch (GAE runs along T); the driver runs the PPO
update, and ``update_policy_weights_()`` sends the actor's new weights to every worker before
it collects again, so each batch comes from the policy the update starts from (on-policy, as in
``train.marl``). A run is reproducible from ``--seed``: the actor's ``MaskedCategorical``
samples from the torch generator of the process it runs in, so each worker's env factory
(``worker_env``, run in that worker's process) seeds that process's generator with the
worker's seed as it builds the env, and the batches are stacked in worker order.

Why not RLlib: its new API stack takes a PettingZoo ``ParallelEnv`` through
``ParallelPettingZooEnv``, but action masking needs a custom ``RLModule`` that reads the mask
out of a Dict observation, and ``ray[rllib]`` 2.61 pins ``gymnasium==1.2.2`` (pip would
downgrade the 1.4 this project was tested with); ``RayCollector`` reuses the masked actor, the
env wrapper and the learner of ``train.marl`` as they are.

Cluster: ``--address`` (default: none) starts a local Ray instance in this process
(``ray.init()``), with ``--num-cpus`` CPUs (default: all of this machine's). To run beyond one
machine:

1. on every machine, the same Python environment with this checkout (``pip install -e
   ".[marl,ray]"`` from a checkout at the same path, so that the workers can import
   ``acslam_env`` and ``train``);
2. on the head machine ``ray start --head --port=6379``; on each other machine
   ``ray start --address=HEAD_IP:6379`` (``ray status`` lists the nodes and their CPUs);
3. on the head machine, from the checkout: ``python -m train.ray_rollouts --address auto
   --workers 16 ...`` (``ray.init(address="auto")`` joins the running cluster instead of
   starting one); Ray places one worker per ``--cpus-per-worker`` CPUs wherever they are free.

The learner stays in the driver process; the env steps, which are what costs here (the SLAM
and the frontier detection of every robot), are spread over the cluster.

Needs the ``marl`` and ``ray`` extras (``pip install -e ".[marl,ray]"``).
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass
from pathlib import Path

import ray
import torch
from torchrl.collectors.distributed import RayCollector
from torchrl.envs import TransformedEnv
from torchrl.modules import ProbabilisticActor

from acslam_env.cli_errors import program_name, run_command
from acslam_env.errors import ConfigError

from . import marl
from .marl import COLLECTOR_KWARGS, MarlSettings, make_env, train

__all__ = ["RaySettings", "main", "ray_collector", "run", "start_ray", "worker_env", "worker_seed"]


@dataclass
class RaySettings(MarlSettings):
    """Settings of ``python -m train.ray_rollouts``."""

    workers: int = 2
    """Ray actors collecting rollouts, each with its own env copy"""
    cpus_per_worker: float = 1.0
    """CPUs Ray reserves for each worker"""
    worker_memory_mb: int = 1024
    """memory [MiB] Ray reserves for each worker"""
    address: str = ""
    """Ray cluster to join: empty starts a local one (ray.init()); auto joins the cluster
    started on this machine with ray start; or HOST:PORT"""
    num_cpus: int = 0
    """CPUs of the local Ray instance (0: all of this machine's); ignored with --address"""
    out: str = "runs/marl_ray"
    """output folder: policy.pt, settings.json, progress.csv"""

    def validate(self) -> None:
        super().validate()
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1; got {self.workers}")
        if self.frames_per_batch % self.workers:
            raise ConfigError(
                f"--frames-per-batch ({self.frames_per_batch}) must be a "
                f"multiple of --workers ({self.workers}): each worker "
                f"collects the same share"
            )
        if self.cpus_per_worker <= 0 or self.worker_memory_mb <= 0:
            raise ConfigError("--cpus-per-worker and --worker-memory-mb must be > 0")


def worker_seed(settings: MarlSettings, index: int) -> int:
    """The env seed of worker ``index`` (the driver's own env copy uses ``settings.seed``)."""
    return settings.seed + 1000 * (index + 1)


def worker_env(settings: MarlSettings, index: int) -> TransformedEnv:
    """Worker ``index``'s env (seeded ``worker_seed``), built in the worker's process; it also
    seeds that process's torch generator, which the actor's action sampling draws from (a Ray
    worker is a process of its own; TorchRL's ``EnvCreator`` also builds one copy in the
    driver to read the specs, where ``ray_collector`` keeps the driver's generator as it was)."""
    seed = worker_seed(settings, index)
    torch.manual_seed(seed)
    return make_env(settings, seed=seed)


def start_ray(settings: RaySettings) -> dict[str, float]:
    """Join (``--address``) or start (``ray.init()``) a Ray cluster; its resources."""
    if settings.address:
        ray.init(address=settings.address)
    else:
        ray.init(num_cpus=settings.num_cpus or None, include_dashboard=False)
    resources = ray.cluster_resources()
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    print(
        f"ray cluster: {len(nodes)} node(s), {resources.get('CPU', 0):g} CPUs, "
        f"{resources.get('GPU', 0):g} GPUs; resources {resources}",
        flush=True,
    )
    return resources


def ray_collector(
    env: TransformedEnv, actor: ProbabilisticActor, settings: RaySettings
) -> RayCollector:
    """``train.marl.train``'s collector factory: ``--workers`` Ray actors, each a
    ``Collector`` over its own env copy, yielding synchronous ``(workers, T)`` batches of
    ``--frames-per-batch`` env steps in all (``env``, the driver's copy, only sized the
    networks). Ray must be initialised."""
    del env
    make = [functools.partial(worker_env, settings, i) for i in range(settings.workers)]
    with torch.random.fork_rng(devices=[]):  # the driver's copies must not reseed it
        collector = RayCollector(
            make,
            actor,
            frames_per_batch=settings.frames_per_batch,
            total_frames=settings.frames,
            sync=True,
            num_collectors=settings.workers,
            remote_configs={
                "num_cpus": settings.cpus_per_worker,
                "num_gpus": 0,
                "memory": settings.worker_memory_mb * 2**20,
            },
            collector_kwargs={"device": "cpu", **COLLECTOR_KWARGS},
        )
    # Connects the weight sync and sends the actor's weights: later calls without an
    # argument send the same actor's current weights.
    collector.update_policy_weights_(actor)
    return collector


def run(settings: RaySettings) -> Path:
    """Start or join the cluster, train, shut Ray down."""
    settings.validate()
    start_ray(settings)
    try:
        return train(settings, make_collector=ray_collector)
    finally:
        ray.shutdown()


def parse(argv: list[str] | None = None) -> RaySettings:
    """Settings from the command line (validated)."""
    return marl.parse(
        argv,
        RaySettings,
        prog=program_name("train.ray_rollouts"),
        description="IPPO / MAPPO on acslam_env, rollouts from Ray actors "
        "(TorchRL's RayCollector), the PPO update in this process.",
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m train.ray_rollouts ARGV``; a bad setting prints ``error: ...`` and returns 2."""

    def command() -> None:
        run(parse(argv))

    return run_command(command)


if __name__ == "__main__":
    sys.exit(main())
