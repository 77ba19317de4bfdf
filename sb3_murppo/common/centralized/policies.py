"""Shared-actor, centralized-critic policy for the MAPPO and MAA2C baselines (docs/model.md §10).

* Actor: one dual-branch network (the same Figure 3 shape as MURPPO's) whose parameters
  are shared by all UAVs (parameter sharing over the per-agent slots), optionally with
  a one-hot agent id appended to its input.
* Critic: centralized. It reads the global state, which docs/model.md §6 defines as the
  concatenation of all local observations, and outputs one value per UAV. The state
  reaches the policy through the per-agent view itself: batches are whole teams in slot
  order (``copy * m + agent``), so the policy rebuilds ``state()`` by concatenating each
  team's m rows. No extra observation part is needed, and actors never see it.
* Relative scan and move (docs/model.md §9.5, options): the shared actor's branches score turns and
  headings in the same frames as MURPPO's, with the same rule functions.
* Value normalization (MAPPO): the critic predicts standardized values; the algorithm
  keeps a running mean/std of the returns (SB3's ``RunningMeanStd``) and the policy
  de-standardizes ``predict_values``.

Batches must hold whole teams: the algorithms' minibatches are sets of team-steps.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import MultiCategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from envs.contract import check_team_size
from sb3_murppo.common.networks.action_rules import sample_branches, stack_branches
from sb3_murppo.common.networks.per_uav import BatchedLinear, BatchedTrunk
from sb3_murppo.common.networks.policy_parts import (
    RelativeFramesMixin,
    TwoGroupPolicyMixin,
    check_action_space,
    default_optimizer_kwargs,
    normalize_net_arch,
)


class SharedActorCentralCriticPolicy(RelativeFramesMixin, TwoGroupPolicyMixin, ActorCriticPolicy):
    """Parameter-shared dual-branch actor + centralized critic on the team's global state.

    :param n_uavs: m (slots are ``copy * m + agent``; batches are whole teams).
    :param net_arch: hidden sizes, a list for both or ``dict(pi=[...], vf=[...])``.
    :param activation_fn: activation after each LayerNorm (default ``nn.Tanh``).
    :param ortho_init: SB3's orthogonal initialisation.
    :param agent_id_input: append a one-hot agent id to the actor's input.
    :param value_normalization: the critic predicts standardized values (MAPPO's ValueNorm).
    :param relative_scan: score scan turns relative to the current heading (docs/model.md §9.5).
    :param relative_move: score headings relative to the bearing towards the nearest key-area centre
        (docs/model.md §9.5); ``key_area_centres`` and ``map_size`` are filled from the env by the algorithm.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule: Schedule,
                 n_uavs: int = 1, net_arch: list[int] | dict[str, list[int]] | None = None,
                 activation_fn: type[nn.Module] = nn.Tanh, ortho_init: bool = True, agent_id_input: bool = False,
                 value_normalization: bool = False, relative_scan: bool = False, relative_move: bool = False,
                 key_area_centres: list[tuple[float, float]] | None = None,
                 map_size: tuple[float, float] | None = None, optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
                 optimizer_kwargs: dict[str, Any] | None = None, **kwargs: Any):
        self.n_sectors = check_action_space(action_space, "the team policy")
        n_uavs = check_team_size(n_uavs)
        kwargs.pop("use_sde", None)
        kwargs.pop("share_features_extractor", None)
        self.n_uavs = n_uavs
        self.agent_id_input = agent_id_input
        self.value_normalization = value_normalization
        self.detection_hold = False  # the baselines have no domain-knowledge rule
        self._init_frames(relative_scan, relative_move, key_area_centres, map_size)
        net_arch = normalize_net_arch(net_arch)
        optimizer_kwargs = default_optimizer_kwargs(optimizer_class, optimizer_kwargs)
        super().__init__(observation_space, action_space, lr_schedule, net_arch=net_arch, activation_fn=activation_fn,
                         ortho_init=ortho_init, share_features_extractor=True, optimizer_class=optimizer_class,
                         optimizer_kwargs=optimizer_kwargs, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        m = self.n_uavs
        obs_dim = int(np.prod(self.observation_space.shape))
        self.state_dim = obs_dim * m
        actor_in = obs_dim + (m if self.agent_id_input else 0)
        # n_uavs=1 in the batched layers: one parameter set, shared by every UAV.
        self.actor_trunk = BatchedTrunk(1, actor_in, self.net_arch["pi"], self.activation_fn)
        n_moves, n_scans = (int(n) for n in self.action_space.nvec)
        self.move_branch = BatchedLinear(1, self.actor_trunk.out_features, n_moves, gain=0.01)
        self.scan_branch = BatchedLinear(1, self.actor_trunk.out_features, n_scans, gain=0.01)
        self.critic_trunk = BatchedTrunk(1, self.state_dim, self.net_arch["vf"], self.activation_fn)
        self.value_head = BatchedLinear(1, self.critic_trunk.out_features, m, gain=1.0)
        self.register_buffer("value_mean", th.zeros(()))
        self.register_buffer("value_std", th.ones(()))
        self.register_buffer("agent_ids", th.eye(m))
        self.action_dist = MultiCategoricalDistribution(list(self.action_space.nvec))
        self._register_move_frame()
        self._finish_build(lr_schedule)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return self._constructor_parameters_with(n_uavs=self.n_uavs, agent_id_input=self.agent_id_input,
                                                 value_normalization=self.value_normalization,
                                                 **self._frame_parameters())

    # ---------------------------------------------------------------- pieces
    def _check_teams(self, obs: th.Tensor) -> None:
        if obs.shape[0] % self.n_uavs:
            raise ValueError(f"a batch of {obs.shape[0]} observations is not whole teams: expected a multiple of "
                             f"n_uavs={self.n_uavs} in slot order copy * m + agent")

    def actor_input(self, obs: th.Tensor) -> th.Tensor:
        """(N, obs) → (1, N, obs [+ m]): local observation, plus the one-hot id if enabled."""
        self._check_teams(obs)
        x = obs.float()
        if self.agent_id_input:
            ids = self.agent_ids.repeat(obs.shape[0] // self.n_uavs, 1)
            x = th.cat([x, ids], dim=-1)
        return x.unsqueeze(0)

    def global_state(self, obs: th.Tensor) -> th.Tensor:
        """(N, obs) in slot order → (N / m, m · obs): each team's state(), docs/model.md §6."""
        self._check_teams(obs)
        return obs.float().reshape(-1, self.state_dim)

    def distribution(self, obs: th.Tensor) -> MultiCategoricalDistribution:
        latent = self.actor_trunk(self.actor_input(obs))
        move_logits, scan_logits = self.absolute_logits(obs.float().unsqueeze(0), self.move_branch(latent),
                                                        self.scan_branch(latent))
        logits = th.cat([move_logits, scan_logits], dim=-1).squeeze(0)
        return self.action_dist.proba_distribution(action_logits=logits)

    def normalized_values(self, obs: th.Tensor) -> th.Tensor:
        """Critic output per slot (N,), standardized when value normalization is on."""
        values = self.value_head(self.critic_trunk(self.global_state(obs).unsqueeze(0))).squeeze(0)
        return values.reshape(-1)  # (teams, m) → slot order copy * m + agent

    def denormalize(self, values: th.Tensor) -> th.Tensor:
        return values * self.value_std + self.value_mean if self.value_normalization else values

    # ---------------------------------------------------- SB3's interface
    def forward(self, obs: th.Tensor, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        obs = self.extract_features(obs, self.pi_features_extractor)
        distribution = self.distribution(obs)
        actions = distribution.get_actions(deterministic=deterministic)
        values = self.denormalize(self.normalized_values(obs)).unsqueeze(-1)
        return actions, values, distribution.log_prob(actions)

    def get_distribution(self, obs: th.Tensor) -> MultiCategoricalDistribution:
        return self.distribution(self.extract_features(obs, self.pi_features_extractor))

    def predict_values(self, obs: th.Tensor) -> th.Tensor:
        obs = self.extract_features(obs, self.vf_features_extractor)
        return self.denormalize(self.normalized_values(obs)).unsqueeze(-1)

    def evaluate_actions(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Values are the critic's raw (standardized, if normalization is on) output."""
        obs = self.extract_features(obs, self.pi_features_extractor)
        distribution = self.distribution(obs)
        return (self.normalized_values(obs).unsqueeze(-1), distribution.log_prob(actions.long()),
                distribution.entropy())

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self.team_actions(observation, deterministic=deterministic)[0]

    def team_actions(self, observations: th.Tensor, state: None = None, deterministic: bool = False,
                     uniform: th.Tensor | None = None) -> tuple[th.Tensor, None]:
        """``predict``'s actions on slot-ordered tensors, for the batched evaluation: observations
        (teams·m, n) → actions (teams·m, 2); the actor has no state. ``uniform`` (teams·m, 2) drives the
        draws (inverse-CDF, ``sample_categorical``) instead of torch's generator."""
        distribution = self.distribution(observations.float())
        if deterministic or uniform is None:
            return distribution.get_actions(deterministic=deterministic), None
        # the Categoricals' logits are normalized log-probabilities already
        log_probs = stack_branches(*(branch.logits for branch in distribution.distribution))
        n_actions = (int(self.action_space.nvec[0]), int(self.action_space.nvec[1]))
        return sample_branches(log_probs, n_actions, uniform.unsqueeze(-1)), None
