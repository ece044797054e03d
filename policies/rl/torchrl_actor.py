"""The actor of a ``python -m train.marl`` / ``python -m train.ray_rollouts`` output, rebuilt
with torch alone, for ``policies.rl.RLCoordinator`` (imported only when such a model is loaded).

The output folder holds ``policy.pt`` (``{"actor": state_dict, "critic": state_dict}``) and
``settings.json`` (the run's settings and the sizes its networks were built for). The actor is
TorchRL's ``MultiAgentMLP(centralised=False, share_params=True, depth=2,
activation_class=nn.Tanh)`` over each robot's ``FlatLayout`` observation vector (K·8 + 8 [+ P²]
floats), giving the logits of the K + 1 actions that a ``MaskedCategorical`` samples from
over the ``action_mask``. With shared parameters and no centralisation that is one plain MLP
applied to each robot's own vector: its parameters are saved under
``module.0.module.params.{0,2,4}.{weight,bias}``, the ``Linear`` layers of
``nn.Sequential(Linear, Tanh, Linear, Tanh, Linear)``, and ``load_actor`` loads them into such
a ``Sequential``.

Why not ``train.marl.load_actor``: ``train`` is not installed with the package (it runs from a
checkout), it needs torchrl, and it builds the training env (its maps, SLAM and all) only to
read sizes the weights already give. Rebuilt here, loading a model needs torch only (the
``rl`` or ``marl`` extra). ``tests/test_marl.py`` checks that these logits are the trained
actor's, so a change of the network in ``train.marl`` shows there.
"""

from __future__ import annotations

import itertools
import os
from typing import cast

import numpy as np
import torch
from torch import nn

from policies.rl.errors import ModelFileError

__all__ = ["PARAMS_PREFIX", "MarlActor", "load_actor"]

# Where MultiAgentMLP(share_params=True) keeps its one MLP's parameters in the actor's
# state_dict (ProbabilisticActor -> TensorDictModule -> MultiAgentMLP.params).
PARAMS_PREFIX = "module.0.module.params."


class MarlActor:
    """The trained actor's network: observation vectors (B, O) -> logits (B, K + 1).

    Attributes:
        net: the ``nn.Sequential`` of ``Linear`` and ``Tanh`` layers, in eval mode.
        device: where it runs.
        observation_size: O, the ``FlatLayout`` vector it takes.
        actions: K + 1, the actions it scores (the last: WAIT).
    """

    def __init__(self, net: nn.Sequential, device: str | torch.device = "cpu") -> None:
        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.observation_size = cast(nn.Linear, net[0]).in_features
        self.actions = cast(nn.Linear, net[-1]).out_features

    def probabilities(self, observation: np.ndarray, mask: np.ndarray) -> torch.Tensor:
        """(B, K + 1) action probabilities of ``observation`` (B, O), 0 wherever ``mask``
        (B, K + 1) is 0: the trained ``MaskedCategorical``'s."""
        x = torch.as_tensor(np.asarray(observation, dtype=np.float32), device=self.device)
        allowed = torch.as_tensor(np.asarray(mask), device=self.device).bool()
        with torch.no_grad():
            logits = self.net(x).masked_fill(~allowed, -torch.inf)
        return torch.softmax(logits, dim=-1)

    def __repr__(self) -> str:
        return f"MarlActor({self.observation_size} -> {self.actions}, {self.net})"


def load_actor(path: str | os.PathLike, device: str = "cpu") -> MarlActor:
    """The actor saved in ``path`` (a ``policy.pt``).

    Raises:
        ModelFileError: not a torch file, no ``actor`` in it, or not the shared-parameter MLP
            of ``train.marl`` (another network, or one set of parameters per robot).
    """
    where = repr(str(path))
    try:
        saved = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises many types for a damaged or foreign file
        raise ModelFileError(
            f"rl: {where} could not be read as a torch file: {type(err).__name__}: {err}"
        ) from err
    if not isinstance(saved, dict) or not isinstance(saved.get("actor"), dict):
        raise ModelFileError(
            f"rl: {where} has no 'actor' state_dict (python -m train.marl "
            "saves {'actor': ..., 'critic': ...})"
        )
    params = {
        k[len(PARAMS_PREFIX) :]: v for k, v in saved["actor"].items() if k.startswith(PARAMS_PREFIX)
    }
    layers = sorted({int(k.split(".")[0]) for k in params if k.split(".")[0].isdigit()})
    expected = {f"{i}.{p}" for i in layers for p in ("weight", "bias")}
    shapes = [tuple(params[f"{i}.weight"].shape) for i in layers if f"{i}.weight" in params]
    if (
        not layers
        or layers != list(range(0, 2 * len(layers), 2))
        or set(params) != expected
        or any(len(s) != 2 for s in shapes)
        or any(a[0] != b[1] for a, b in itertools.pairwise(shapes))
    ):
        raise ModelFileError(
            f"rl: {where} is not the actor of python -m train.marl: expected one MLP shared "
            f"by every robot, {PARAMS_PREFIX}{{0,2,4}}.weight/bias with 2-D weights; got "
            f"{sorted(saved['actor'])[:6]} with shapes {shapes}"
        )
    modules: list[nn.Module] = []
    for n, (out_features, in_features) in enumerate(shapes):
        if n:
            modules.append(nn.Tanh())
        modules.append(nn.Linear(in_features, out_features))
    net = nn.Sequential(*modules)
    net.load_state_dict(params)
    return MarlActor(net, device)
