"""``rl``: a trained model as a coordinator (``RLCoordinator``).

Three kinds of model, as the training commands make them:

- decentralised (``train ppo``, SB3 ``PPO``): one policy for every robot over the env's own
  observation, ``Discrete(K + 1)`` with WAIT. Every idle robot acts on its own observation, in
  priority order; in async mode the first ``server_capacity`` that choose a goal get it.
- centralised (``train central``, sb3-contrib ``MaskablePPO``): the server's policy over
  ``acslam_env.wrappers.CentralEnv``'s observation, ``Discrete(K)``. The idle robots that have a
  reachable candidate are served in priority order (all in sync mode, ``server_capacity`` in
  async mode), each seeing the goals given before it in the cycle, as in training.
- decentralised, TorchRL (``python -m train.marl`` or ``python -m train.ray_rollouts``, IPPO or
  MAPPO): ``path`` is the output folder (or its ``policy.pt``). The trained actor, one network
  shared by every robot, acts for each idle robot on its own observation (``FlatLayout``'s
  vector), masked as in training; then as ``train ppo``'s model: in async mode the first
  ``server_capacity`` robots that choose a goal get it. Only the actor is loaded (MAPPO's
  centralised critic is not needed to act), rebuilt with torch alone
  (``policies.rl.torchrl_actor`` says why), so neither torchrl nor the checkout's ``train`` is
  needed. The number of robots may differ from training's; K and the observation size may
  not (the actor is an MLP over the flattened observation).

Acts deterministically (the most probable action) unless ``deterministic=False``, when it
samples with its own seeded generator (torch's, seeded from ``seed`` at every ``reset``).

**Another K, fewer robots.** The candidate network of ``train ppo`` / ``train central``
(``policies.rl.network``) scores each row of the table with the same weights, so it runs on
the env's own table whatever its ``max_candidates``: a model trained with K = 128 acts on an
env with K = 32 (its scores of the rows present are the same either way; with ``hand_points``
it chooses among the counts up to the env's K), and on any robot count up to the largest it
trained with (the ``settings`` of its ``acslam.json``). What cannot be mapped is a
``ModelMismatchError`` at ``reset(env)`` naming the setting, the model's value and the env's,
and why: more robots than trained with, a map crop it did not see, another set of observation
keys or feature columns; for a network over the flattened observation (a TorchRL actor, an
SB3 model with another policy) also another K.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from gymnasium import spaces

from acslam_env.wrappers import FlatLayout, flat_space
from acslam_env.wrappers.central import (
    central_observation_space,
    hand_counts,
    hand_points,
    served_observation,
    server_vector,
    with_hand_keys,
)
from policies.base import Coordinator, Infos, Observations, allowed_candidates
from policies.rl.errors import ModelMismatchError
from policies.rl.model_file import EXTRA_HINT, is_torchrl_output, load_model, read_marl_metadata

if TYPE_CHECKING:
    import torch

__all__ = ["ROW_KEYS", "RLCoordinator"]

ROW_KEYS = frozenset({"candidates", "action_mask", "handed", "reward"})
"""Observation keys whose first axis is the candidate table's rows (K; K + 1 for the
decentralised ``action_mask``, WAIT last)."""


class RLCoordinator(Coordinator):
    """A trained model (``python -m train``, ``python -m train.marl``) as a coordinator.

    Args:
        path: the model's ``.zip``; or a ``train.marl`` / ``train.ray_rollouts`` output folder
            (or its ``policy.pt``).
        deterministic: take the most probable action (True); False: sample.
        seed: seed of the sampling generator (re-made at each ``reset``), when not
            deterministic.
        device: torch device to run the model on ("cpu").

    Raises:
        ModelFileNotFoundError, ModelFileError: see ``policies.rl``; ImportError: the rl
            extra (torch, for a TorchRL model) is not installed.
    """

    name = "rl"

    def __init__(
        self,
        path: str | os.PathLike,
        deterministic: bool = True,
        seed: int = 0,
        device: str = "cpu",
    ) -> None:
        super().__init__()
        self.path = str(path)
        self.deterministic = bool(deterministic)
        self.seed = int(seed)
        self.device = device
        if is_torchrl_output(path):
            policy, self.metadata = read_marl_metadata(path)
            try:
                from policies.rl.torchrl_actor import load_actor
            except ImportError as err:
                raise ImportError(
                    f"rl: loading {self.path!r} needs torch: {EXTRA_HINT} (or the marl extra)"
                ) from err
            self.model: Any = load_actor(policy, device=device)  # or SB3's PPO / MaskablePPO
        else:
            self.model, self.metadata = load_model(path, device=device)
        self._generator: torch.Generator | None = None

    @classmethod
    def from_model(cls, model: Any, deterministic: bool = True, seed: int = 0) -> RLCoordinator:
        """A coordinator over an in-memory model (the training script's evaluation)."""
        self = cls.__new__(cls)
        Coordinator.__init__(self)
        algorithm = type(model).__name__
        self.path, self.deterministic, self.seed, self.device = (
            "<in memory>",
            deterministic,
            seed,
            str(model.device),
        )
        self.model = model
        self.metadata = {
            "algorithm": algorithm,
            "kind": "central" if algorithm == "MaskablePPO" else "decentralised",
        }
        self._generator = None
        return self

    @property
    def central(self) -> bool:
        """Whether the model is the server's policy (MaskablePPO over ``CentralEnv``)."""
        return self.metadata["kind"] == "central"

    @property
    def torchrl(self) -> bool:
        """Whether the model is a ``train.marl`` actor (a ``torchrl_actor.MarlActor``)."""
        return self.metadata.get("library") == "torchrl"

    @property
    def hand_points(self) -> bool:
        """Whether the central model also chooses how many points each robot hands the
        server (``CentralEnv(hand_points=True)``: its observation has ``phase``)."""
        return "phase" in getattr(self.model.observation_space, "spaces", {})

    def _on_reset(self) -> None:
        (self._check_actor if self.torchrl else self._check_spaces)()
        import torch

        self._generator = torch.Generator(device=self.model.device)
        self._generator.manual_seed(self.seed)

    # ----------------------------------------------------------------------- choice
    def _choose(self, idle: list[str], observations: Observations, infos: Infos) -> dict[str, int]:
        return (self._choose_central if self.central else self._choose_decentralised)(
            idle, observations
        )

    def _choose_decentralised(self, idle: list[str], observations: Observations) -> dict:
        wait = self.env.wait_action
        rows = [observations[a] for a in idle]
        actions = self._actions(
            _stack([FlatLayout.flatten(o) for o in rows] if self.torchrl else rows)
        )
        goals: dict[str, int] = {}
        for agent, action in zip(idle, actions, strict=True):
            if len(goals) >= self.capacity:
                break
            if action != wait and observations[agent]["action_mask"][action]:
                self._assign(goals, agent, int(action))
        return goals

    def _choose_central(self, idle: list[str], observations: Observations) -> dict:
        """The server's cycle as ``CentralEnv`` steps it: each served robot in turn (with
        ``hand_points``: its count, the server's answer, then its goal)."""
        env = self.env
        xy = self.candidates_xy_m()
        servable = [a for a in idle if len(allowed_candidates(observations[a]))]
        waiting = len(servable)
        goals: dict[str, int] = {}
        pending: list[np.ndarray] = []
        for agent in servable[: self.capacity]:
            reachable = np.asarray(observations[agent]["action_mask"][:-1], dtype=np.int8)
            obs = served_observation(
                observations[agent],
                env.agent_index(agent),
                env.config.num_robots,
                xy,
                pending,
                server_vector(env, waiting),
            )
            if self.hand_points:
                counts = hand_counts(env.config.max_candidates)
                choice = int(self._actions(_stack([with_hand_keys(obs, reachable, None)]))[0])
                handed = hand_points(
                    env, agent, obs["candidates"], reachable, counts[min(choice, len(counts) - 1)]
                )
                if handed is None:  # nothing to choose from: it waits for the next cycle
                    waiting -= 1
                    continue
                obs["server"] = server_vector(env, waiting)  # the server's work grew
                obs = with_hand_keys(obs, reachable, handed)
            action = int(self._actions(_stack([obs]))[0])
            waiting -= 1
            if obs["action_mask"][action]:
                self._assign(goals, agent, action)
                pending.append(np.asarray(xy[action], dtype=np.float64))
        return goals

    @property
    def scores_rows(self) -> bool:
        """Whether the model is the candidate network (``policies.rl.network``): one score per
        candidate row, so it runs on a table of any K."""
        if self.torchrl:
            return False
        from policies.rl.network import CandidatePolicy, MaskableCandidatePolicy

        return isinstance(self.model.policy, (CandidatePolicy, MaskableCandidatePolicy))

    def _actions(self, batch: dict[str, np.ndarray]) -> np.ndarray:
        """Actions (B,) of the model for a batch of observations (the env's Dict layout; for
        a TorchRL actor ``FlatLayout``'s), masks applied: the most probable, or sampled."""
        import torch

        if self.torchrl:
            probs = self.model.probabilities(batch["observation"], batch["action_mask"])
        else:
            policy = self.model.policy
            policy.set_training_mode(False)
            with torch.no_grad():
                if self.scores_rows:  # the env's own table, whatever its K
                    probs = policy.probabilities(
                        {
                            key: torch.as_tensor(value, device=policy.device)
                            for key, value in batch.items()
                        }
                    )
                else:
                    tensors, _ = policy.obs_to_tensor(batch)
                    probs = policy.get_distribution(tensors).distribution.probs
        if self.deterministic:
            actions = probs.argmax(dim=-1)
        else:
            actions = torch.multinomial(probs, 1, generator=self._generator).squeeze(-1)
        return actions.cpu().numpy()

    # ----------------------------------------------------------------------- checks
    def _check_spaces(self) -> None:
        """Raise ModelMismatchError unless the model runs on this env: the same spaces, or for
        the candidate network the same spaces but for the number of table rows K, and at
        most the robots it trained with."""
        env = self.env
        cfg = env.config
        if self.central:
            expected = central_observation_space(
                cfg.max_candidates, cfg.obs_map_crop_px, self.hand_points
            )
            actions = cfg.max_candidates
        else:
            expected = env.observation_space(env.possible_agents[0])
            actions = cfg.max_candidates + 1
        model_obs, model_act = self.model.observation_space, self.model.action_space
        any_k = self.scores_rows
        problems = []
        trained = self.metadata.get("settings", {})
        model_k = _rows(model_obs, "candidates")
        if model_k is not None and model_k != cfg.max_candidates and not any_k:
            problems.append(
                f"max_candidates: the model was trained with {model_k}, the env has "
                f"{cfg.max_candidates} (its network takes the observation whole, "
                "so its size fixes K)"
            )
        model_map = _rows(model_obs, "map", axis=1) or 0
        if model_map != cfg.obs_map_crop_px:
            problems.append(
                f"obs_map_crop_px: the model was trained with {model_map}, the env "
                f"has {cfg.obs_map_crop_px}"
            )
        robots = trained.get("num_robots")
        if any_k and robots is not None and cfg.num_robots > robots:
            problems.append(
                f"num_robots: the model was trained with at most {robots} robots, "
                f"the env has {cfg.num_robots} (a scene it never saw)"
            )
        if any_k and self.hand_points and len(hand_counts(cfg.max_candidates)) > cfg.max_candidates:
            problems.append(
                f"max_candidates: the model hands points to the server, which "
                f"needs K >= 3 actions for its counts; the env has "
                f"{cfg.max_candidates}"
            )
        if not problems and any_k:
            problems += _row_space_differences(model_obs, model_act, expected, actions)
        elif not problems and (
            getattr(model_act, "n", None) != actions or not _same_dict_space(model_obs, expected)
        ):
            problems.append(
                f"spaces: the model has observation {model_obs} and action "
                f"{model_act}; this env needs {expected} and Discrete({actions})"
            )
        if problems:
            where = f" (trained on {trained})" if trained else ""
            raise ModelMismatchError(
                f"rl: model {self.path!r} ({self.metadata['kind']}, "
                f"{self.metadata['algorithm']}) does not fit this env"
                f"{where}: " + "; ".join(problems)
            )

    def _check_actor(self) -> None:
        """Raise ModelMismatchError unless the TorchRL actor takes this env's ``FlatLayout``
        vector and scores its K + 1 actions."""
        env = self.env
        cfg = env.config
        flat = flat_space(env.observation_space(env.possible_agents[0]))
        size = cast(spaces.Box, flat["observation"]).shape[0]
        model_k, model_size = self.model.actions - 1, self.model.observation_size
        problems = []
        if model_k != cfg.max_candidates:
            problems.append(
                f"max_candidates: the model was trained with {model_k}, the env has "
                f"{cfg.max_candidates}"
            )
        elif model_size != size:
            extra = model_size - 8 * (model_k + 1)  # the map crop's P² floats
            crop = math.isqrt(max(extra, 0))
            if crop * crop == extra and crop != cfg.obs_map_crop_px:
                problems.append(
                    f"obs_map_crop_px: the model was trained with {crop}, the env "
                    f"has {cfg.obs_map_crop_px}"
                )
            else:
                problems.append(
                    f"observation size: the model takes {model_size} floats, this "
                    f"env's FlatLayout vector has {size}"
                )
        if problems:
            trained = self.metadata.get("settings")
            where = f" (trained on {trained})" if trained else ""
            raise ModelMismatchError(
                f"rl: model {self.path!r} ({self.metadata['kind']}, "
                f"{self.metadata['algorithm']}, TorchRL) does not fit this "
                f"env{where}: " + "; ".join(problems)
            )

    def __repr__(self) -> str:
        return (
            f"RLCoordinator(path={self.path!r}, kind={self.metadata['kind']!r}, "
            f"deterministic={self.deterministic})"
        )


def _stack(observations: list[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {key: np.stack([np.asarray(o[key]) for o in observations]) for key in observations[0]}


def _rows(space: Any, key: str, axis: int = 0) -> int | None:
    spaces_ = getattr(space, "spaces", None)
    if not spaces_ or key not in spaces_:
        return None
    return int(spaces_[key].shape[axis])


def _row_space_differences(
    model_obs: Any, model_act: Any, expected: Any, actions: int
) -> list[str]:
    """What differs between the candidate network's spaces and the env's, the number of
    table rows K aside (the first axis of ``ROW_KEYS``, and the action count but for WAIT)."""
    sm, se = getattr(model_obs, "spaces", {}), expected.spaces
    problems = []
    if set(sm) != set(se):
        problems.append(
            f"observation keys: the model takes {sorted(sm)}, the env gives {sorted(se)}"
        )
    for key in sorted(set(sm) & set(se)):
        shape_m, shape_e = sm[key].shape, se[key].shape
        if key in ROW_KEYS:
            shape_m, shape_e = shape_m[1:], shape_e[1:]
        if shape_m != shape_e or sm[key].dtype != se[key].dtype:
            problems.append(
                f"observation {key!r}: the model takes {sm[key].dtype} "
                f"{sm[key].shape}, the env gives {se[key].dtype} {se[key].shape} "
                "(another set of features)"
            )
    model_k, env_k = sm["candidates"].shape[0], se["candidates"].shape[0]
    if getattr(model_act, "n", None) is None or model_act.n - model_k != actions - env_k:
        problems.append(
            f"actions: the model has {model_act} over K = {model_k} rows, the env "
            f"Discrete({actions}) over K = {env_k} (WAIT differs)"
        )
    return problems


def _same_dict_space(a: Any, b: Any) -> bool:
    """Same keys, shapes and dtypes (bounds are not compared: they carry no information)."""
    sa, sb = getattr(a, "spaces", None), getattr(b, "spaces", None)
    if sa is None or sb is None or set(sa) != set(sb):
        return False
    return all(sa[k].shape == sb[k].shape and sa[k].dtype == sb[k].dtype for k in sa)
