"""A warm start for PPO: behaviour cloning of the paper's method on the server's env.

    python -m train central --hand-points --bc-episodes 20 ...   # record, clone, then PPO

1. ``AcslamExpert`` plays ``CentralEnv(hand_points=True)`` as ``acslam`` plays the server
   (Ahmed et al., MFI 2024): in phase 0 it hands the server as many points as its frontier
   management keeps (``policies.management.manage_frontiers``: PER_UNK, RAD, MIN_PTS, MAX_PTS on
   the merged map, the goals it assigned before left out), rounded up to a count the env offers;
   in phase 1 it takes the best of the server's rewards after the spread policy (eqs. 3-5,
   ``spread_update``) over every goal it assigned in the episode.
2. ``record`` runs it for some episodes through Minari's ``DataCollector`` (the Farama format
   for offline-RL datasets), so the dataset can be loaded with ``minari.load_dataset`` and
   reused by any offline-RL library.
3. ``clone`` fits the policy to the expert's actions (cross-entropy of the masked softmax) and
   its value head to the discounted returns of the expert's episodes, so that PPO starts from
   acslam's behaviour with a critic that already knows what that behaviour is worth (a critic
   learnt from scratch would drag the cloned policy away in the first updates).

The expert is acslam up to the env's handing model: its handed points are the env's (the most
unknown reachable ones, which is the order the management keeps them in), their number a
power of two at least the management's, so it may hand a few more points than acslam would.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from acslam_env.frontiers.columns import CandidateColumn
from acslam_env.wrappers import CentralEnv
from acslam_env.wrappers.central import hand_counts
from policies.management import (
    PAPER_MANAGEMENT,
    SAME_GOAL_DISTANCE_M,
    manage_frontiers,
    spread_update,
)

from .envs import multi_map_env
from .settings import Settings

DATASET_ID = "acslam/central-hand-points/acslam-v0"


class AcslamExpert:
    """acslam's choices in ``CentralEnv(hand_points=True)``; call ``reset()`` per episode."""

    def __init__(self) -> None:
        self.assigned_xy_m: list[np.ndarray] = []

    def reset(self) -> None:
        self.assigned_xy_m = []

    def __call__(self, env: CentralEnv, obs: dict[str, np.ndarray]) -> int:
        base = env.env.unwrapped
        xy = base.decision.candidates.xy_m
        mask = obs["action_mask"]
        if obs["phase"][0] < 0.5:
            table = obs["candidates"]
            reachable = (table[:, CandidateColumn.VALID] > 0.5) & (
                table[:, CandidateColumn.PATH_M] >= 0
            )
            return self._count(base, xy, np.flatnonzero(reachable), mask)
        rows = np.flatnonzero(mask)
        rewards = np.column_stack([obs["reward"][rows], xy[rows]])
        rewards = spread_update(rewards, self.assigned_xy_m)
        best = int(rows[int(np.argmax(rewards[:, 0]))])
        self.assigned_xy_m.append(np.asarray(xy[best], dtype=np.float64))
        return best

    def _count(self, base: Any, xy: np.ndarray, allowed: np.ndarray, mask: np.ndarray) -> int:
        """The phase-0 action: the smallest count that holds the management's points."""
        if self.assigned_xy_m and len(allowed):
            goals = np.asarray(self.assigned_xy_m)
            d2 = ((xy[allowed, None, :] - goals[None]) ** 2).sum(axis=-1)
            allowed = allowed[(d2 >= SAME_GOAL_DISTANCE_M**2).all(axis=1)]
        kept = (
            int(
                manage_frontiers(base.server.merged_map(), xy[allowed], PAPER_MANAGEMENT).keep.sum()
            )
            if len(allowed)
            else 0
        )
        counts = hand_counts(len(mask))
        choices = [i for i, c in enumerate(counts) if mask[i] and c >= max(kept, 1)]
        return choices[0] if choices else int(np.flatnonzero(mask)[-1])


def record(settings: Settings, episodes: int, out: Path) -> Any:
    """Run ``AcslamExpert`` for ``episodes`` episodes of the run's maps and env settings
    (seeds ``settings.seed + 500_000 + i``, apart from training's and evaluation's) and store
    them as the Minari dataset ``DATASET_ID`` under ``out`` (``MINARI_DATASETS_PATH``)."""
    import minari

    os.environ["MINARI_DATASETS_PATH"] = str(Path(out).resolve())
    env = minari.DataCollector(CentralEnv(multi_map_env(settings), hand_points=True))
    expert = AcslamExpert()
    central = env.unwrapped
    for i in range(episodes):
        obs, _ = env.reset(seed=settings.seed + 500_000 + i)
        expert.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(expert(central, obs))
            done = terminated or truncated
    if DATASET_ID in minari.list_local_datasets():
        minari.delete_dataset(DATASET_ID)
    with warnings.catch_warnings():  # no author, e-mail or permalink: a local dataset
        warnings.simplefilter("ignore", UserWarning)
        dataset = env.create_dataset(
            dataset_id=DATASET_ID,
            algorithm_name="acslam expert (train/imitation.py)",
            author="acslam-env",
            description="acslam's counts and goals on "
            "CentralEnv(hand_points=True), one episode per seed",
        )
    env.close()
    return dataset


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma G_{t+1} over one episode (no bootstrap at its end)."""
    out = np.zeros(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def clone(
    policy: Any,
    dataset: Any,
    gamma: float,
    epochs: int = 50,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> dict[str, float]:
    """Fit ``policy`` (a ``MaskableCandidatePolicy``) to the dataset's actions and returns.

    Loss: -log pi(a_expert | s) + 0.5 (V(s) - G)^2, G the discounted return (``gamma``), Adam
    over shuffled minibatches. Returns the last epoch's mean loss terms and the share of the
    expert's actions the policy's most probable action matches, on all the data."""
    keys = list(policy.observation_space.spaces)
    obs_parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    actions, returns = [], []
    for episode in dataset.iterate_episodes():
        for k in keys:
            obs_parts[k].append(np.asarray(episode.observations[k])[:-1])
        actions.append(np.asarray(episode.actions))
        returns.append(discounted_returns(np.asarray(episode.rewards, dtype=np.float64), gamma))
    obs = {k: np.concatenate(v) for k, v in obs_parts.items()}
    action = th.as_tensor(np.concatenate(actions), dtype=th.long)
    target = th.as_tensor(np.concatenate(returns), dtype=th.float32)
    n = len(action)
    optimizer = th.optim.Adam(policy.parameters(), lr=learning_rate)
    generator = np.random.default_rng(seed)
    policy.set_training_mode(True)
    totals = np.zeros(2)
    for _ in range(epochs):
        order = generator.permutation(n)
        totals[:] = 0.0
        for start in range(0, n, batch_size):
            rows = order[start : start + batch_size]
            batch, _ = policy.obs_to_tensor({k: v[rows] for k, v in obs.items()})
            values, log_prob, _ = policy.evaluate_actions(batch, action[rows])
            ce = -log_prob.mean()
            mse = ((values.flatten() - target[rows]) ** 2).mean()
            loss = ce + 0.5 * mse
            optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
            optimizer.step()
            totals += [ce.item() * len(rows), mse.item() * len(rows)]
    policy.set_training_mode(False)
    with th.no_grad():
        batch, _ = policy.obs_to_tensor(obs)
        probs = policy.get_distribution(batch).distribution.probs
        accuracy = float((probs.argmax(dim=-1) == action).float().mean())
    return {
        "samples": n,
        "cross_entropy": totals[0] / n,
        "value_mse": totals[1] / n,
        "accuracy": accuracy,
    }
