"""``rl``: a trained model as a coordinator, and the model file format.

    coordinator = policies.make("rl", path="runs/ppo/model.zip")   # PPO or MaskablePPO, detected
    coordinator = policies.make("rl", path="runs/mappo")           # a train.marl output folder
    coordinator.reset(env)            # checks the model's spaces against this env
    actions = coordinator.act(obs, infos)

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
  (``policies.rl_torchrl`` says why), so neither torchrl nor the checkout's ``train`` is
  needed. The number of robots may differ from training's; K and the observation size may
  not.

The SB3 model file is SB3's zip with one more member, ``acslam.json``: what the model was trained
on (``kind``, ``algorithm``, the env settings, the maps). ``save(model, path, metadata)`` writes
it. A zip without it (any SB3 PPO / MaskablePPO zip) is still loaded: the algorithm is read from
the saved policy class and the kind from the action space. A TorchRL output folder holds
``policy.pt`` and ``settings.json`` (its algorithm and settings; optional here: the weights
give the sizes).

Acts deterministically (the most probable action) unless ``deterministic=False``, when it
samples with its own seeded generator (torch's, seeded from ``seed`` at every ``reset``).

Errors: a missing file is a ``ModelFileNotFoundError`` naming the path; a file that is not a
model of this kind is a ``ModelFileError`` saying why; a model whose spaces do not fit the env
(another ``max_candidates``, a map crop it did not see, ...) is a ``ModelMismatchError`` at
``reset(env)`` naming the setting, the model's value and the env's. Loading needs the ``rl``
extra (``pip install 'acslam-env[rl]'``; a TorchRL model needs only its torch, which the
``marl`` extra brings too); importing ``policies`` does not import torch.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from acslam_env.cli_settings import parse_env_settings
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
from policies.rl_errors import ModelFileError, ModelFileNotFoundError, ModelMismatchError

__all__ = [
    "FORMAT",
    "KINDS",
    "METADATA_NAME",
    "ModelFileError",
    "ModelFileNotFoundError",
    "ModelMismatchError",
    "RLCoordinator",
    "is_torchrl_output",
    "load_model",
    "read_marl_metadata",
    "read_metadata",
    "save",
]

FORMAT = "acslam-rl/1"
METADATA_NAME = "acslam.json"
KINDS = {"decentralised": "PPO", "central": "MaskablePPO"}
# A python -m train.marl / train.ray_rollouts output folder.
MARL_POLICY = "policy.pt"
MARL_SETTINGS = "settings.json"
MARL_FORMAT = "train.marl"
_EXTRA_HINT = "the rl extra is needed: pip install 'acslam-env[rl]'"


# ------------------------------------------------------------------------------ file format
def save(model: Any, path: str | os.PathLike, metadata: Mapping[str, Any]) -> Path:
    """Save ``model`` (PPO or MaskablePPO) to ``path`` (``.zip`` added when missing) with
    ``metadata`` (JSON-serialisable: kind, settings, maps, ...) as ``acslam.json``."""
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    model.save(path)
    algorithm = type(model).__name__
    kind = "central" if algorithm == "MaskablePPO" else "decentralised"
    record = {"format": FORMAT, "algorithm": algorithm, "kind": kind, **dict(metadata)}
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr(METADATA_NAME, json.dumps(record, indent=2, default=str))
    return path


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The model's ``acslam.json`` (or what can be told without it: ``algorithm``, ``kind``).

    Raises:
        ModelFileNotFoundError: no file at ``path``.
        ModelFileError: not a zip, not an SB3 model, or an algorithm other than PPO /
            MaskablePPO.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelFileNotFoundError(f"rl: no model file at {str(path)!r}")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise ModelFileError(f"rl: {str(path)!r} is a zip but not a Stable-Baselines3 "
                                     "model (no 'data' / 'policy.pth' in it)")
            if METADATA_NAME in names:
                record = json.loads(archive.read(METADATA_NAME))
                if record.get("format") != FORMAT:
                    raise ModelFileError(f"rl: {str(path)!r} has model format "
                                         f"{record.get('format')!r}; this version reads {FORMAT}")
                return record
            data = json.loads(archive.read("data"))
    except zipfile.BadZipFile:
        raise ModelFileError(f"rl: {str(path)!r} is not a model file (not a zip archive); "
                             "give a .zip saved by python -m train or SB3's model.save") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelFileError(f"rl: {str(path)!r} has a malformed {METADATA_NAME} or data "
                             f"member: {err}") from None
    policy = json.dumps(data.get("policy_class", ""))
    algorithm = "MaskablePPO" if "Maskable" in policy else "PPO"
    return {"format": None, "algorithm": algorithm,
            "kind": "central" if algorithm == "MaskablePPO" else "decentralised"}


def load_model(path: str | os.PathLike, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """Load a model file: (the PPO / MaskablePPO model, its metadata). Raises as
    ``read_metadata``, and ``ModelFileError`` when SB3 cannot load it."""
    record = read_metadata(path)
    if record["algorithm"] not in KINDS.values():
        raise ModelFileError(f"rl: {str(path)!r} holds a {record['algorithm']} model; "
                             f"supported: {', '.join(KINDS.values())}")
    try:
        from sb3_contrib import MaskablePPO
        from stable_baselines3 import PPO
    except ImportError as err:
        raise ImportError(f"rl: loading {str(path)!r} needs Stable-Baselines3: {_EXTRA_HINT}") \
            from err
    algorithm = MaskablePPO if record["algorithm"] == "MaskablePPO" else PPO
    try:
        model = algorithm.load(path, device=device)
    except Exception as err:  # SB3 raises many types for a damaged or foreign zip
        raise ModelFileError(f"rl: {str(path)!r} could not be loaded as a "
                             f"{record['algorithm']} model: {type(err).__name__}: {err}") from err
    return model, record


def is_torchrl_output(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a TorchRL model (a folder, or a ``.pt`` file) rather than an
    SB3 zip."""
    path = Path(path)
    return path.is_dir() or path.suffix == ".pt"


def read_marl_metadata(path: str | os.PathLike) -> tuple[Path, dict[str, Any]]:
    """The ``policy.pt`` of a ``python -m train.marl`` / ``train.ray_rollouts`` output
    (``path``: the folder or its ``policy.pt``) and its metadata from ``settings.json``:
    ``algorithm`` (IPPO / MAPPO), ``kind`` ("decentralised"), ``settings`` (the env settings
    it was trained with), ``maps``, ``train_settings``, ``spaces``.

    Raises:
        ModelFileNotFoundError: no such folder or file, or no ``policy.pt`` in the folder.
        ModelFileError: a malformed ``settings.json``.
    """
    path = Path(path)
    folder, policy = (path, path / MARL_POLICY) if path.is_dir() else (path.parent, path)
    if not policy.is_file():
        if path.is_dir():
            hint = (f"; {str(path / 'model.zip')!r} is there: give it for a python -m train "
                    "model") if (path / "model.zip").is_file() else ""
            raise ModelFileNotFoundError(
                f"rl: no {MARL_POLICY} in folder {str(path)!r} (a python -m train.marl / "
                f"train.ray_rollouts output folder holds {MARL_POLICY} and {MARL_SETTINGS})"
                f"{hint}")
        raise ModelFileNotFoundError(f"rl: no model file at {str(path)!r}")
    record: dict[str, Any] = {"format": MARL_FORMAT, "library": "torchrl",
                              "kind": "decentralised", "algorithm": "IPPO/MAPPO"}
    if not (folder / MARL_SETTINGS).is_file():
        return policy, record
    try:
        meta = json.loads((folder / MARL_SETTINGS).read_text())
        trained = dict(meta["settings"])
        settings = {"num_robots": trained["robots"], "coordination": trained["coordination"],
                    "max_time_s": trained["max_time_s"],
                    "max_candidates": trained["max_candidates"],
                    **parse_env_settings(trained.get("env", []))}
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as err:
        raise ModelFileError(f"rl: {str(folder / MARL_SETTINGS)!r} is not the settings.json "
                             f"of python -m train.marl: {type(err).__name__}: {err}") from None
    record.update(algorithm=str(trained.get("algo", "")).upper() or "IPPO/MAPPO",
                  settings=settings, maps=trained.get("map"), train_settings=trained,
                  spaces=meta.get("spaces"))
    return policy, record


# ------------------------------------------------------------------------------ coordinator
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
        ModelFileNotFoundError, ModelFileError: see the module docstring; ImportError: the rl
            extra (torch, for a TorchRL model) is not installed.
    """

    name = "rl"

    def __init__(self, path: str | os.PathLike, deterministic: bool = True, seed: int = 0,
                 device: str = "cpu") -> None:
        super().__init__()
        self.path = str(path)
        self.deterministic = bool(deterministic)
        self.seed = int(seed)
        self.device = device
        if is_torchrl_output(path):
            policy, self.metadata = read_marl_metadata(path)
            try:
                from policies.rl_torchrl import load_actor
            except ImportError as err:
                raise ImportError(f"rl: loading {self.path!r} needs torch: {_EXTRA_HINT} (or "
                                  "the marl extra)") from err
            self.model = load_actor(policy, device=device)
        else:
            self.model, self.metadata = load_model(path, device=device)
        self._generator = None

    @classmethod
    def from_model(cls, model: Any, deterministic: bool = True, seed: int = 0) -> RLCoordinator:
        """A coordinator over an in-memory model (the training script's evaluation)."""
        self = cls.__new__(cls)
        Coordinator.__init__(self)
        algorithm = type(model).__name__
        self.path, self.deterministic, self.seed, self.device = "<in memory>", deterministic, \
            seed, str(model.device)
        self.model = model
        self.metadata = {"algorithm": algorithm,
                         "kind": "central" if algorithm == "MaskablePPO" else "decentralised"}
        self._generator = None
        return self

    @property
    def central(self) -> bool:
        """Whether the model is the server's policy (MaskablePPO over ``CentralEnv``)."""
        return self.metadata["kind"] == "central"

    @property
    def torchrl(self) -> bool:
        """Whether the model is a ``train.marl`` actor (a ``policies.rl_torchrl.MarlActor``)."""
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
    def _choose(self, idle: list[str], observations: Observations,
                infos: Infos) -> dict[str, int]:
        return (self._choose_central if self.central else self._choose_decentralised)(
            idle, observations)

    def _choose_decentralised(self, idle: list[str], observations: Observations) -> dict:
        wait = self.env.wait_action
        rows = [observations[a] for a in idle]
        actions = self._actions(_stack([FlatLayout.flatten(o) for o in rows] if self.torchrl
                                       else rows))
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
            obs = served_observation(observations[agent], env.agent_index(agent),
                                     env.config.num_robots, xy, pending,
                                     server_vector(env, waiting))
            if self.hand_points:
                counts = hand_counts(env.config.max_candidates)
                choice = int(self._actions(_stack([with_hand_keys(obs, reachable, None)]))[0])
                handed = hand_points(env, agent, obs["candidates"], reachable,
                                     counts[min(choice, len(counts) - 1)])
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

    def _actions(self, batch: dict[str, np.ndarray]) -> np.ndarray:
        """Actions (B,) of the model for a batch of observations (the env's Dict layout; for
        a TorchRL actor ``FlatLayout``'s), masks applied: the most probable, or sampled."""
        import torch

        if self.torchrl:
            probs = self.model.probabilities(batch["observation"], batch["action_mask"])
        else:
            policy = self.model.policy
            policy.set_training_mode(False)
            tensors, _ = policy.obs_to_tensor(batch)
            with torch.no_grad():
                probs = policy.get_distribution(tensors).distribution.probs
        if self.deterministic:
            actions = probs.argmax(dim=-1)
        else:
            actions = torch.multinomial(probs, 1, generator=self._generator).squeeze(-1)
        return actions.cpu().numpy()

    # ----------------------------------------------------------------------- checks
    def _check_spaces(self) -> None:
        """Raise ModelMismatchError unless the model's spaces are this env's."""
        env = self.env
        cfg = env.config
        if self.central:
            expected = central_observation_space(cfg.max_candidates, cfg.obs_map_crop_px,
                                                 self.hand_points)
            actions = cfg.max_candidates
        else:
            expected = env.observation_space(env.possible_agents[0])
            actions = cfg.max_candidates + 1
        model_obs, model_act = self.model.observation_space, self.model.action_space
        problems = []
        trained = self.metadata.get("settings", {})
        model_k = _rows(model_obs, "candidates")
        if model_k is not None and model_k != cfg.max_candidates:
            problems.append(f"max_candidates: the model was trained with {model_k}, the env has "
                            f"{cfg.max_candidates}")
        model_map = _rows(model_obs, "map", axis=1) or 0
        if model_map != cfg.obs_map_crop_px:
            problems.append(f"obs_map_crop_px: the model was trained with {model_map}, the env "
                            f"has {cfg.obs_map_crop_px}")
        if not problems and (getattr(model_act, "n", None) != actions
                             or not _same_dict_space(model_obs, expected)):
            problems.append(f"spaces: the model has observation {model_obs} and action "
                            f"{model_act}; this env needs {expected} and Discrete({actions})")
        if problems:
            where = f" (trained on {trained})" if trained else ""
            raise ModelMismatchError(f"rl: model {self.path!r} ({self.metadata['kind']}, "
                                     f"{self.metadata['algorithm']}) does not fit this env"
                                     f"{where}: " + "; ".join(problems))

    def _check_actor(self) -> None:
        """Raise ModelMismatchError unless the TorchRL actor takes this env's ``FlatLayout``
        vector and scores its K + 1 actions."""
        env = self.env
        cfg = env.config
        size = flat_space(env.observation_space(env.possible_agents[0]))["observation"].shape[0]
        model_k, model_size = self.model.actions - 1, self.model.observation_size
        problems = []
        if model_k != cfg.max_candidates:
            problems.append(f"max_candidates: the model was trained with {model_k}, the env has "
                            f"{cfg.max_candidates}")
        elif model_size != size:
            extra = model_size - 8 * (model_k + 1)  # the map crop's P² floats
            crop = math.isqrt(max(extra, 0))
            if crop * crop == extra and crop != cfg.obs_map_crop_px:
                problems.append(f"obs_map_crop_px: the model was trained with {crop}, the env "
                                f"has {cfg.obs_map_crop_px}")
            else:
                problems.append(f"observation size: the model takes {model_size} floats, this "
                                f"env's FlatLayout vector has {size}")
        if problems:
            trained = self.metadata.get("settings")
            where = f" (trained on {trained})" if trained else ""
            raise ModelMismatchError(f"rl: model {self.path!r} ({self.metadata['kind']}, "
                                     f"{self.metadata['algorithm']}, TorchRL) does not fit this "
                                     f"env{where}: " + "; ".join(problems))

    def __repr__(self) -> str:
        return (f"RLCoordinator(path={self.path!r}, kind={self.metadata['kind']!r}, "
                f"deterministic={self.deterministic})")


def _stack(observations: list[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {key: np.stack([np.asarray(o[key]) for o in observations])
            for key in observations[0]}


def _rows(space: Any, key: str, axis: int = 0) -> int | None:
    spaces_ = getattr(space, "spaces", None)
    if not spaces_ or key not in spaces_:
        return None
    return int(spaces_[key].shape[axis])


def _same_dict_space(a: Any, b: Any) -> bool:
    """Same keys, shapes and dtypes (bounds are not compared: they carry no information)."""
    sa, sb = getattr(a, "spaces", None), getattr(b, "spaces", None)
    if sa is None or sb is None or set(sa) != set(sb):
        return False
    return all(sa[k].shape == sb[k].shape and sa[k].dtype == sb[k].dtype for k in sa)
