"""``rl``: trained models as coordinators, and their files.

    coordinator = policies.make("rl", path="runs/ppo/model.zip")   # PPO or MaskablePPO, detected
    coordinator = policies.make("rl", path="runs/mappo")           # a train.marl output folder
    coordinator.reset(env)            # checks the model against this env (any K)
    actions = coordinator.act(obs, infos)

=================  ============================================================================
module             holds
=================  ============================================================================
``coordinator``    ``RLCoordinator``: the three kinds of model (PPO, MaskablePPO, TorchRL) acting
``model_file``     the SB3 model zip and its ``acslam.json`` (``save``, ``load_model``,
                   ``read_metadata``); a TorchRL output folder's metadata
``network``        ``CandidatePolicy`` / ``MaskableCandidatePolicy``: the Deep Sets network that
                   scores each candidate (imports torch and SB3)
``torchrl_actor``  ``MarlActor``: a ``train.marl`` actor rebuilt with torch alone
``errors``         ``ModelFileNotFoundError``, ``ModelFileError``, ``ModelMismatchError``
=================  ============================================================================

Errors: a missing file is a ``ModelFileNotFoundError`` naming the path; a file that is not a
model of this kind is a ``ModelFileError`` saying why; a model that cannot run on the env (more
robots than it trained with, other observation keys; another K only for a network over the
flattened observation) is a ``ModelMismatchError`` at ``reset(env)``. Loading needs the ``rl``
extra (``pip install 'acslam-env[rl]'``; a TorchRL model needs only its torch, which the ``marl``
extra brings too); importing ``policies`` (or ``policies.rl``) does not import torch:
``network`` and ``torchrl_actor`` are imported only when a model is built or loaded.
"""

from __future__ import annotations

from policies.rl.coordinator import RLCoordinator
from policies.rl.errors import ModelFileError, ModelFileNotFoundError, ModelMismatchError
from policies.rl.model_file import (
    FORMAT,
    KINDS,
    METADATA_NAME,
    is_torchrl_output,
    load_model,
    read_marl_metadata,
    read_metadata,
    save,
)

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
