"""A Stable-Baselines3 policy that scores each candidate goal with one shared network.

The candidate table is a *set*: its rows are in an arbitrary (if deterministic) order and their
number varies with the map. So the policy is a Deep Sets network (Zaheer et al., NeurIPS 2017)
with a set-level context:

1. each candidate row i is turned into features f_i (below) and embedded, h_i = φ(f_i);
2. the context c = ρ(mean_valid h, max_valid h, σ(self features [, map embedding])) pools the
   embeddings over the rows that hold a candidate (``CandidateColumn.VALID``), so it does not
   depend on their order;
3. the logit of candidate i is ψ([h_i, c]); WAIT, when the action space has it (the
   decentralised env, ``Discrete(K + 1)``), has its own head ω(c), its bias starting at
   ``WAIT_PRIOR_LOGIT``; the value is v(c);
4. logits where ``obs["action_mask"]`` is 0 are set to -1e8, so the softmax runs over the
   allowed actions only.

Permuting the candidate rows permutes the probabilities the same way, and no weight depends on
K, so the same network scores any number of candidates on any map: rows with no candidate (VALID
0) enter nothing, so the scores of a table's rows are the same whether it is padded to K = 32 or
to 128, and a model trained with one K acts on an env with another (``probabilities``, which
``policies.rl.coordinator`` calls; SB3's own entry points keep the training K). The phase-0 head
of ``hand_points`` scores the counts ``HAND_COUNTS`` (0, 1, 2, 4, ...) by value, so a smaller
K offers a prefix of them.

Candidate features f_i (16), all 0 on empty rows: valid; unit direction (dx, dy) / d and
log(1 + d), d the straight-line distance [m] in the robot's heading frame; reachable, log(1 +
path length) and its excess over log(1 + d); the unknown fraction and its gap to the table's
largest; whether another robot exists, and log(1 + its distance); whether another robot has a
goal, and log(1 + its distance); own (the robot's own map has it); allowed (the mask); and log(1
+ path) minus the smallest such among the allowed candidates. Distances enter as log(1 + m) so a
policy trained on a 150 m² map sees hospital-sized distances (tens of metres) in a range it
knows. Self features (7): idle, elapsed share of the episode, log(1 + distance to its goal), the
goal's unit direction, log(1 + number of candidates), log(1 + number allowed). The estimated
world pose (x, y, yaw) is left out on purpose: it means nothing on another map.

Decentralised training (``python -m train ppo``) with this policy: a busy robot's mask allows
WAIT only, so its action distribution is a point mass: log π(WAIT) = 0 and the entropy is 0
*exactly* (the masked logits are constants, -1e8, and exp(-1e8) is 0 in float32), whatever the
weights. The PPO ratio of such a sample is 1 with zero gradient, and the entropy bonus has zero
gradient: busy robots' samples contribute **no policy gradient**, which is what "their actions
are ignored by the env" calls for, with no change to PPO. Their **value loss is kept**: the team
return that follows a state is a valid target for its value whoever is idle in it. (They still
enter the minibatch mean and std that PPO normalises advantages with: a common scale, not a
gradient.)

Two classes, one network: ``CandidatePolicy`` (an ``ActorCriticPolicy``, for PPO) and
``MaskableCandidatePolicy`` (a ``MaskableActorCriticPolicy``, for sb3-contrib's MaskablePPO,
which also applies the env's ``action_masks()`` on top of the observation's mask).
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.distributions import MaskableDistribution
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from acslam_env.frontiers.columns import CandidateColumn
from acslam_env.wrappers.central import hand_counts as counts_for

__all__ = [
    "CANDIDATE_INPUTS",
    "HANDED_INPUTS",
    "MASKED_LOGIT",
    "SELF_INPUTS",
    "SERVER_INPUTS",
    "WAIT_PRIOR_LOGIT",
    "CandidatePolicy",
    "CandidateScorer",
    "MaskableCandidatePolicy",
    "candidate_inputs",
    "handed_inputs",
    "self_inputs",
    "server_inputs",
]

CANDIDATE_INPUTS = 16
HANDED_INPUTS = 3
SELF_INPUTS = 7
SERVER_INPUTS = 5
# Logit of a masked action: exp(MASKED_LOGIT - any real logit) is exactly 0 in float32.
MASKED_LOGIT = -1e8
# Initial bias of the WAIT head: with ~10 allowed candidates an untrained policy WAITs about 0.5 %
# of the time instead of 1 / 11 (an idle robot that waits explores nothing; and a greedy,
# deterministic untrained policy would otherwise WAIT wherever its WAIT logit happens to be the
# largest, i.e. forever).
WAIT_PRIOR_LOGIT = -3.0


# ------------------------------------------------------------------------------ features
def candidate_inputs(table: th.Tensor, allowed: th.Tensor) -> th.Tensor:
    """Per-candidate inputs f_i (module docstring).

    Args:
        table: (B, K, 8) candidate table (columns: ``CandidateColumn``).
        allowed: (B, K) 1 where the action mask allows the candidate.
    Returns:
        (B, K, 16), zero on rows with no candidate.
    """
    valid = (table[..., CandidateColumn.VALID] > 0.5).float()
    dx, dy = table[..., CandidateColumn.DX], table[..., CandidateColumn.DY]
    dist = th.sqrt(dx * dx + dy * dy)
    inv = th.where(dist > 1e-6, 1.0 / dist.clamp_min(1e-6), th.zeros_like(dist))
    log_d = th.log1p(dist)
    path = table[..., CandidateColumn.PATH_M]
    reach = (path >= 0).float()
    log_path = th.log1p(path.clamp_min(0.0)) * reach
    unknown = table[..., CandidateColumn.UNKNOWN]
    unknown_gap = unknown - (unknown * valid).amax(dim=1, keepdim=True)
    robot, goal = table[..., CandidateColumn.ROBOT_M], table[..., CandidateColumn.GOAL_M]
    has_robot, has_goal = (robot >= 0).float(), (goal >= 0).float()
    ok = allowed.float() * valid
    # log(1 + path) relative to the best allowed one (0 where nothing is allowed).
    best = th.where(ok > 0, log_path, th.full_like(log_path, 1e4)).amin(dim=1, keepdim=True)
    best = th.where(best < 1e3, best, th.zeros_like(best))
    features = th.stack(
        [
            valid,
            dx * inv,
            dy * inv,
            log_d,
            reach,
            log_path,
            (log_path - log_d) * reach,
            unknown,
            unknown_gap,
            has_robot,
            th.log1p(robot.clamp_min(0.0)),
            has_goal,
            th.log1p(goal.clamp_min(0.0)),
            table[..., CandidateColumn.OWN],
            ok,
            (log_path - best) * ok,
        ],
        dim=-1,
    )
    return features * valid.unsqueeze(-1)


def handed_inputs(reward: th.Tensor, handed: th.Tensor) -> th.Tensor:
    """Per-candidate inputs of the server's answer (``CentralEnv`` with ``hand_points``):
    handed (0/1), the reward's place between the smallest (0) and largest (1) handed reward,
    and whether it is the largest; (B, K) reward and handed -> (B, K, 3), 0 off the handed
    rows. Scale-free: the D-optimality's magnitude depends on the graph's size."""
    on = handed > 0.5
    top = th.where(on, reward, th.full_like(reward, -th.inf)).amax(dim=1, keepdim=True)
    low = th.where(on, reward, th.full_like(reward, th.inf)).amin(dim=1, keepdim=True)
    spread = (top - low).nan_to_num(0.0, 0.0, 0.0)
    place = th.where(on & (spread > 0), (reward - low) / spread.clamp_min(1e-9), on.float())
    best = (on & (reward >= top)).float()
    return th.stack([on.float(), place * on.float(), best], dim=-1)


def server_inputs(server: th.Tensor, phase: th.Tensor | None) -> th.Tensor:
    """Inputs of the ``server`` key (B, 4) (time until free [s], robots waiting, cost per
    point and per request [s]) as log(1 + x), and the phase (0 without one) -> (B, 5)."""
    phase = th.zeros_like(server[:, :1]) if phase is None else phase
    return th.cat([th.log1p(server.clamp_min(0.0)), phase], dim=-1)


def self_inputs(own: th.Tensor, table: th.Tensor, allowed: th.Tensor) -> th.Tensor:
    """Robot-level inputs (module docstring): (B, 8) self vector, (B, K, 8) table and (B, K)
    allowed -> (B, 7)."""
    gx, gy = own[:, 5], own[:, 6]
    gd = th.sqrt(gx * gx + gy * gy)
    inv = th.where(gd > 1e-6, 1.0 / gd.clamp_min(1e-6), th.zeros_like(gd))
    valid = (table[..., CandidateColumn.VALID] > 0.5).float()
    n_valid = valid.sum(dim=1)
    n_allowed = (allowed.float() * valid).sum(dim=1)
    return th.stack(
        [
            own[:, 0],
            own[:, 7],
            th.log1p(gd),
            gx * inv,
            gy * inv,
            th.log1p(n_valid),
            th.log1p(n_allowed),
        ],
        dim=-1,
    )


# ------------------------------------------------------------------------------ network
class _MapEncoder(nn.Module):
    """(B, 1, P, P) map crop in [0, 1] -> (B, out) embedding; works for any P >= 8."""

    def __init__(self, out: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(1, 16, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d(4),
            nn.Flatten(),
            nn.Linear(32 * 16, out),
            nn.ReLU(),
        )

    def forward(self, image: th.Tensor) -> th.Tensor:
        return self.net(image)


class CandidateScorer(nn.Module):
    """The set network: observation tensors -> (masked logits, value).

    Args:
        has_wait: the action space ends with WAIT (``Discrete(K + 1)``), scored by its own head.
        use_map: the observation has a ``map`` crop, encoded by a small CNN into the context.
        hidden: width of every layer.
        use_server: the observation has the ``server`` key (``CentralEnv``).
        hand_counts: the number of counts of ``CentralEnv``'s ``hand_points`` (its phase-0
            actions, scored by a head on the context); 0: no phase 0.
    """

    def __init__(
        self,
        has_wait: bool,
        use_map: bool,
        hidden: int = 64,
        use_server: bool = False,
        hand_counts: int = 0,
    ) -> None:
        super().__init__()
        self.has_wait, self.use_map = has_wait, use_map
        self.use_server, self.hand_counts = use_server, hand_counts
        inputs = CANDIDATE_INPUTS + (HANDED_INPUTS if hand_counts else 0)
        self.phi = nn.Sequential(
            nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()
        )
        self.map_encoder = _MapEncoder(hidden) if use_map else None
        robot_inputs = (
            SELF_INPUTS + (hidden if use_map else 0) + (SERVER_INPUTS if use_server else 0)
        )
        self.sigma = nn.Sequential(nn.Linear(robot_inputs, hidden), nn.ReLU())
        self.hand_head = nn.Linear(hidden, hand_counts) if hand_counts else None
        self.rho = nn.Sequential(nn.Linear(3 * hidden, hidden), nn.ReLU())
        self.psi = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.wait_head = nn.Linear(hidden, 1) if has_wait else None
        self.value_head = nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        # Near-uniform first policy over the candidates (small last layers, as SB3's orthogonal
        # init with gain 0.01), WAIT unlikely (WAIT_PRIOR_LOGIT).
        for head in (cast(nn.Linear, self.psi[-1]), self.wait_head, self.hand_head):
            if head is not None:
                nn.init.orthogonal_(head.weight, gain=0.01)
                nn.init.zeros_(head.bias)
        if self.wait_head is not None:
            nn.init.constant_(self.wait_head.bias, WAIT_PRIOR_LOGIT)

    def forward(self, obs: dict[str, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
        """Observation tensors (batch first, floats) -> logits (B, A) with masked entries at
        ``MASKED_LOGIT``, A = K (+ 1 for WAIT), and values (B, 1)."""
        table, own, mask = obs["candidates"], obs["self"], obs["action_mask"]
        k = table.shape[1]
        allowed = mask[:, :k] > 0.5
        valid = (table[..., CandidateColumn.VALID] > 0.5).unsqueeze(-1)
        phase = obs.get("phase")
        inputs = candidate_inputs(table, allowed)
        if self.hand_head is not None:
            inputs = th.cat([inputs, handed_inputs(obs["reward"], obs["handed"])], dim=-1)
        h = self.phi(inputs)  # (B, K, H)
        count = valid.float().sum(dim=1).clamp_min(1.0)
        mean = (h * valid).sum(dim=1) / count
        top = th.where(valid, h, th.zeros_like(h)).amax(dim=1)  # h >= 0 (ReLU)
        robot = self_inputs(own, table, allowed)
        if self.map_encoder is not None:
            robot = th.cat([robot, self.map_encoder(obs["map"])], dim=-1)
        if self.use_server:
            robot = th.cat([robot, server_inputs(obs["server"], phase)], dim=-1)
        context = self.rho(th.cat([mean, top, self.sigma(robot)], dim=-1))  # (B, H)
        scores = self.psi(th.cat([h, context.unsqueeze(1).expand(-1, k, -1)], dim=-1))
        logits = scores.squeeze(-1)  # (B, K)
        if self.wait_head is not None:
            logits = th.cat([logits, self.wait_head(context)], dim=-1)  # (B, K + 1)
        if self.hand_head is not None:  # phase 0 scores the counts (those up to K apply)
            counts = th.full_like(logits, MASKED_LOGIT)
            known = min(self.hand_counts, k)
            counts[:, :known] = self.hand_head(context)[:, :known]
            logits = th.where(obs["phase"] > 0.5, logits, counts)  # a hand model has a phase
        permitted = mask[:, : logits.shape[1]] > 0.5
        # A row with nothing allowed (only a terminal observation can have one) stays
        # unmasked: uniform-ish rather than NaN.
        permitted = permitted | ~permitted.any(dim=1, keepdim=True)
        logits = th.where(permitted, logits, th.full_like(logits, MASKED_LOGIT))
        return logits, self.value_head(context)


class _PassThrough(BaseFeaturesExtractor):
    """Placeholder features extractor: the scorer reads the observation dict itself."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        super().__init__(observation_space, features_dim=1)

    def forward(self, observations: Any) -> th.Tensor:  # pragma: no cover - never called
        raise RuntimeError("the candidate policy reads observations through its scorer")


def _check_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> bool:
    """Whether the spaces fit the policy; returns ``has_wait``. Raises ValueError otherwise."""
    if not isinstance(observation_space, spaces.Dict) or not {
        "candidates",
        "self",
        "action_mask",
    } <= set(observation_space.spaces):
        raise ValueError(
            "the candidate policy needs a Dict observation with 'candidates', "
            f"'self' and 'action_mask' (an acslam env), got {observation_space}"
        )
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(f"the candidate policy needs a Discrete action space, got {action_space}")
    k = _candidate_count(observation_space)
    if action_space.n not in (k, k + 1):
        raise ValueError(
            f"action space Discrete({action_space.n}) fits neither K = {k} "
            f"candidates nor K + 1 (with WAIT)"
        )
    return action_space.n == k + 1


def _candidate_count(observation_space: spaces.Dict) -> int:
    """K, the rows of the observation's ``candidates`` table; ValueError when it is no Box."""
    candidates = observation_space["candidates"]
    if not isinstance(candidates, spaces.Box):
        raise ValueError(f"the candidate policy needs a Box 'candidates' table, got {candidates}")
    return candidates.shape[0]


class _CandidateMixin(BasePolicy):
    """What both policy classes share: build the scorer, and run it for SB3's four entry
    points (forward, evaluate_actions, get_distribution, predict_values)."""

    scorer: CandidateScorer
    observation_space: spaces.Dict
    hidden: int

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule,
        hidden: int = 64,
        **kwargs: Any,
    ) -> None:
        self.hidden = int(hidden)  # before SB3's constructor, which calls _build
        kwargs.setdefault("features_extractor_class", _PassThrough)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build(self, lr_schedule) -> None:  # replaces SB3's mlp_extractor / action_net
        has_wait = _check_spaces(self.observation_space, self.action_space)
        keys = self.observation_space.spaces
        hand_counts = 0
        if "phase" in keys:
            hand_counts = len(counts_for(_candidate_count(self.observation_space)))
        self.scorer = CandidateScorer(
            has_wait,
            "map" in keys,
            self.hidden,
            use_server="server" in keys,
            hand_counts=hand_counts,
        )
        # SB3 types optimizer_class as type[Optimizer], whose __init__ takes no lr (SB3 ignores
        # the same call).
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _scores(self, obs: dict[str, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
        prepared = preprocess_obs(
            obs, self.observation_space, normalize_images=self.normalize_images
        )
        return self.scorer(prepared)

    def probabilities(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        """(B, A) action probabilities (the observation's mask applied) for a batch of
        observation tensors with a table of any K, A = K (+ 1 for WAIT): the scorer's, past
        SB3's checks and distributions, which are sized for the training K."""
        return th.distributions.Categorical(logits=self._scores(obs)[0]).probs

    def _constructor_extras(self, data: dict[str, Any]) -> dict[str, Any]:
        data.update(hidden=self.hidden)
        return data


class CandidatePolicy(_CandidateMixin, ActorCriticPolicy):
    """The candidate-scoring policy for SB3's ``PPO`` (module docstring).

    Args:
        observation_space: an acslam ``Dict`` observation space.
        action_space: ``Discrete(K + 1)`` (decentralised, with WAIT) or ``Discrete(K)``.
        lr_schedule: learning-rate schedule (SB3 gives it).
        hidden: width of every layer (64).
        **kwargs: other ``ActorCriticPolicy`` arguments (``optimizer_class``,
            ``optimizer_kwargs``, ``normalize_images``); the MLP ones are not used.
    """

    def _distribution(self, logits: th.Tensor) -> Distribution:
        return self.action_dist.proba_distribution(action_logits=logits)

    def forward(self, obs, deterministic: bool = False):
        logits, values = self._scores(obs)
        distribution = self._distribution(logits)
        actions = distribution.get_actions(deterministic=deterministic)
        return actions, values, distribution.log_prob(actions)

    def evaluate_actions(self, obs, actions: th.Tensor):
        logits, values = self._scores(obs)
        distribution = self._distribution(logits)
        return values, distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs) -> Distribution:
        return self._distribution(self._scores(obs)[0])

    def predict_values(self, obs) -> th.Tensor:
        return self._scores(obs)[1]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return self._constructor_extras(super()._get_constructor_parameters())


class MaskableCandidatePolicy(_CandidateMixin, MaskableActorCriticPolicy):
    """The candidate-scoring policy for sb3-contrib's ``MaskablePPO``; arguments as
    ``CandidatePolicy``. The env's ``action_masks`` are applied on top of the observation's."""

    def _distribution(
        self, logits: th.Tensor, action_masks: np.ndarray | th.Tensor | None
    ) -> MaskableDistribution:
        distribution = self.action_dist.proba_distribution(action_logits=logits)
        if action_masks is not None:
            distribution.apply_masking(action_masks)
        return distribution

    def forward(self, obs, deterministic: bool = False, action_masks=None):
        logits, values = self._scores(obs)
        distribution = self._distribution(logits, action_masks)
        actions = distribution.get_actions(deterministic=deterministic)
        return actions, values, distribution.log_prob(actions)

    def evaluate_actions(self, obs, actions: th.Tensor, action_masks=None):
        logits, values = self._scores(obs)
        distribution = self._distribution(logits, action_masks)
        return values, distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs, action_masks=None) -> MaskableDistribution:
        return self._distribution(self._scores(obs)[0], action_masks)

    def predict_values(self, obs) -> th.Tensor:
        return self._scores(obs)[1]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return self._constructor_extras(super()._get_constructor_parameters())
