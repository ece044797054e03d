"""The trained-model files a ``policies.rl.RLCoordinator`` loads: SB3 zips (save, load,
metadata) and ``python -m train.marl`` output folders (their metadata).

The SB3 model file is SB3's zip with one more member, ``acslam.json``: what the model was trained
on (``kind``, ``algorithm``, the env settings, the maps). ``save(model, path, metadata)`` writes
it. A zip without it (any SB3 PPO / MaskablePPO zip) is still loaded: the algorithm is read from
the saved policy class and the kind from the action space. A TorchRL output folder holds
``policy.pt`` and ``settings.json`` (its algorithm and settings; optional here: the weights
give the sizes); its actor is loaded by ``policies.rl.torchrl_actor``.

SB3 pickles the policy class by module path (``data["policy_class"]``, cloudpickle). A model
whose policy is this package's candidate network (``policies.rl.network``) is loaded with the
class where it lives now (SB3's ``custom_objects``), so models saved before the network moved
(``policies.rl_policy``, the committed ``models/*.zip``) load unchanged.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from acslam_env.cli_settings import parse_env_settings
from policies.rl.errors import ModelFileError, ModelFileNotFoundError

__all__ = [
    "EXTRA_HINT",
    "FORMAT",
    "KINDS",
    "MARL_FORMAT",
    "MARL_POLICY",
    "MARL_SETTINGS",
    "METADATA_NAME",
    "NETWORK_CLASSES",
    "NETWORK_MODULES",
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
EXTRA_HINT = "the rl extra is needed: pip install 'acslam-env[rl]'"
# The module paths the candidate network has been pickled under (before and after it moved), and
# its class for each algorithm: a model saved with one of them loads with the class of today.
NETWORK_MODULES = ("policies.rl_policy", "policies.rl.network")
NETWORK_CLASSES = {"PPO": "CandidatePolicy", "MaskablePPO": "MaskableCandidatePolicy"}


def save(model: Any, path: str | os.PathLike, metadata: Mapping[str, Any]) -> Path:
    """Save ``model`` (PPO or MaskablePPO) to ``path`` (``.zip`` added when missing) with
    ``metadata`` (JSON-serialisable: kind, settings, maps, ...) as ``acslam.json``.

    Written whole or not at all: into ``.NAME.partial.zip`` beside it, then renamed, so that a
    run killed while saving (SIGKILL) leaves no torn model for ``--resume`` to load."""
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    partial = path.with_name(f".{path.stem}.partial.zip")
    model.save(partial)
    algorithm = type(model).__name__
    kind = "central" if algorithm == "MaskablePPO" else "decentralised"
    record = {"format": FORMAT, "algorithm": algorithm, "kind": kind, **dict(metadata)}
    with zipfile.ZipFile(partial, "a") as archive:
        archive.writestr(METADATA_NAME, json.dumps(record, indent=2, default=str))
    os.replace(partial, path)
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
                raise ModelFileError(
                    f"rl: {str(path)!r} is a zip but not a Stable-Baselines3 "
                    "model (no 'data' / 'policy.pth' in it)"
                )
            if METADATA_NAME in names:
                record = json.loads(archive.read(METADATA_NAME))
                if record.get("format") != FORMAT:
                    raise ModelFileError(
                        f"rl: {str(path)!r} has model format "
                        f"{record.get('format')!r}; this version reads {FORMAT}"
                    )
                return record
            data = json.loads(archive.read("data"))
    except zipfile.BadZipFile:
        raise ModelFileError(
            f"rl: {str(path)!r} is not a model file (not a zip archive); "
            "give a .zip saved by python -m train or SB3's model.save"
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelFileError(
            f"rl: {str(path)!r} has a malformed {METADATA_NAME} or data member: {err}"
        ) from None
    policy = json.dumps(data.get("policy_class", ""))
    algorithm = "MaskablePPO" if "Maskable" in policy else "PPO"
    return {
        "format": None,
        "algorithm": algorithm,
        "kind": "central" if algorithm == "MaskablePPO" else "decentralised",
    }


def load_model(path: str | os.PathLike, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """Load a model file: (the PPO / MaskablePPO model, its metadata). Raises as
    ``read_metadata``, and ``ModelFileError`` when SB3 cannot load it."""
    record = read_metadata(path)
    if record["algorithm"] not in KINDS.values():
        raise ModelFileError(
            f"rl: {str(path)!r} holds a {record['algorithm']} model; "
            f"supported: {', '.join(KINDS.values())}"
        )
    try:
        from sb3_contrib import MaskablePPO
        from stable_baselines3 import PPO
    except ImportError as err:
        raise ImportError(
            f"rl: loading {str(path)!r} needs Stable-Baselines3: {EXTRA_HINT}"
        ) from err
    algorithm = MaskablePPO if record["algorithm"] == "MaskablePPO" else PPO
    try:
        model = algorithm.load(
            Path(path), device=device, custom_objects=_network_class(path, record["algorithm"])
        )
    except Exception as err:  # SB3 raises many types for a damaged or foreign zip
        raise ModelFileError(
            f"rl: {str(path)!r} could not be loaded as a "
            f"{record['algorithm']} model: {type(err).__name__}: {err}"
        ) from err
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
            hint = (
                (f"; {str(path / 'model.zip')!r} is there: give it for a python -m train model")
                if (path / "model.zip").is_file()
                else ""
            )
            raise ModelFileNotFoundError(
                f"rl: no {MARL_POLICY} in folder {str(path)!r} (a python -m train.marl / "
                f"train.ray_rollouts output folder holds {MARL_POLICY} and {MARL_SETTINGS})"
                f"{hint}"
            )
        raise ModelFileNotFoundError(f"rl: no model file at {str(path)!r}")
    record: dict[str, Any] = {
        "format": MARL_FORMAT,
        "library": "torchrl",
        "kind": "decentralised",
        "algorithm": "IPPO/MAPPO",
    }
    if not (folder / MARL_SETTINGS).is_file():
        return policy, record
    try:
        meta = json.loads((folder / MARL_SETTINGS).read_text())
        trained = dict(meta["settings"])
        settings = {
            "num_robots": trained["robots"],
            "coordination": trained["coordination"],
            "max_time_s": trained["max_time_s"],
            "max_candidates": trained["max_candidates"],
            **parse_env_settings(trained.get("env", [])),
        }
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as err:
        raise ModelFileError(
            f"rl: {str(folder / MARL_SETTINGS)!r} is not the settings.json "
            f"of python -m train.marl: {type(err).__name__}: {err}"
        ) from None
    record.update(
        algorithm=str(trained.get("algo", "")).upper() or "IPPO/MAPPO",
        settings=settings,
        maps=trained.get("map"),
        train_settings=trained,
        spaces=meta.get("spaces"),
    )
    return policy, record


def _network_class(path: str | os.PathLike, algorithm: str) -> dict[str, Any]:
    """SB3 ``custom_objects`` that load a model pickled with the candidate network under any
    of ``NETWORK_MODULES`` with ``policies.rl.network``'s class; {} for any other policy."""
    with zipfile.ZipFile(path) as archive:
        saved = json.loads(archive.read("data")).get("policy_class")
    if not isinstance(saved, dict) or saved.get("__module__") not in NETWORK_MODULES:
        return {}
    from policies.rl import network

    return {"policy_class": getattr(network, NETWORK_CLASSES[algorithm])}
