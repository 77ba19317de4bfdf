"""MURPPO's policy: one independent dual-branch actor and one critic per UAV (docs/model.md §9).

The vector env has one slot per UAV per copy, ``slot = copy * m + agent``. The policy
reshapes a slot batch ``(copies * m, 9)`` to agent-major ``(m, copies, 9)``, evaluates
all UAVs' networks in one batched pass (:mod:`sb3_murppo.common.networks.per_uav`) and reshapes
back, so it plugs into SB3's ``ActorCriticPolicy`` interface unchanged.

Actor (paper Figure 3): trunk ``(Linear → LayerNorm → activation) × 2`` then two branch
layers with their own parameters: move → 9 logits, scan → 9 logits. Critic (Figure 4):
``(Linear → LayerNorm → activation) × 2 → value``. For SB3's interface (``forward``,
``get_distribution``, ``predict``) the joint action distribution is SB3's
``MultiCategoricalDistribution`` over the concatenated logits. The MURPPO loss and the
rollout work on the per-branch ``log_softmax`` of the logits directly (the same law, see
:func:`normalized_log_probs`), which saves building two distribution objects per call.

:class:`RecurrentDualBranchPolicy` (``"MlpGruPolicy"``, docs/model.md §9.7) puts a per-UAV GRU cell between
the actor's trunk and its branches, as sb3-contrib's recurrent policies are their own classes; its state is the
policy's ``state`` in SB3's ``predict(obs, state, episode_start)``, and the rollout stores it so the update can
replay each sequence (:meth:`RecurrentDualBranchPolicy.evaluate_agent_actions`).

Detection hold (docs/model.md §9, domain knowledge after eq. 26): a UAV whose own observation says
it detected the source (``d̂/d_max < 1``) hovers and keeps its scan heading. It reads
only that UAV's observation, so it is part of the policy and applies in ``predict``,
evaluation and exported per-UAV policies alike.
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
from sb3_murppo.common.networks.action_rules import (
    apply_detection_hold,
    branch_log_probs,
    categorical_entropy,
    detection_held,
    normalized_log_probs,
    sample_branches,
)
from sb3_murppo.common.networks.per_uav import BatchedGRUCell, BatchedLinear, BatchedTrunk
from sb3_murppo.common.networks.policy_parts import (
    BandHoldMixin,
    RelativeFramesMixin,
    TwoGroupPolicyMixin,
    check_action_space,
    check_band_hold,
    check_observation_values,
    default_optimizer_kwargs,
    normalize_net_arch,
    refuse_misplaced_arguments,
)


def check_memory_size(memory_size) -> int:
    """The GRU width of a recurrent actor, or a ``ValueError`` naming ``memory_size``."""
    if isinstance(memory_size, bool) or not isinstance(memory_size, int) or memory_size < 1:
        raise ValueError(f"memory_size={memory_size!r} is invalid: an integer >= 1 (the GRU state's width)")
    return memory_size


class DualBranchPolicy(BandHoldMixin, RelativeFramesMixin, TwoGroupPolicyMixin, ActorCriticPolicy):
    """Independent per-UAV dual-branch actor-critics for ``MultiDiscrete([9, 9])``.

    :param observation_space: a per-UAV ``Box`` observation space.
    :param action_space: ``MultiDiscrete([9, 9])`` (move, scan).
    :param lr_schedule: actor learning-rate schedule (the algorithm sets both groups' rates).
    :param n_uavs: m, the number of UAVs (slots are ``copy * m + agent``).
    :param net_arch: hidden sizes: a list for both nets, or ``dict(pi=[...], vf=[...])``.
    :param activation_fn: activation after each LayerNorm (default ``nn.Tanh``, SB3's default;
        the paper does not name one).
    :param ortho_init: orthogonal initialisation (gains √2 hidden, 0.01 logits, 1 value), as SB3.
    :param detection_hold: apply the detection hold rule (see the module docstring).
    :param relative_scan: the scan branch scores turns of the beam relative to its current heading
        instead of absolute headings (``docs/model.md`` §9.5); the actions stay absolute.
    :param relative_move: the move branch scores headings relative to the bearing towards the nearest
        key-area centre instead of compass headings (``docs/model.md`` §9.5); the actions stay absolute.
    :param key_area_centres: the key-area centres in metres, ``[(x, y), ...]``, for ``relative_move``
        (MURPPO and IPPO fill them from their env's config; saved with the model).
    :param map_size: ``(map_width, map_height)`` in metres, for ``relative_move`` (filled likewise).
    :param band_hold: ``(n_sources, n_uavs, min_detecting)`` with several emitters: the detection hold acts only
        while a band the UAV detects needs it (``envs.contract.holds``, docs/model.md §11); None with one
        emitter (MURPPO and IPPO fill it from their env's config; saved with the model).
    :param optimizer_class: optimizer; one instance with an actor and a critic param group.
    :param optimizer_kwargs: extra optimizer arguments (default for Adam: SB3's ``eps=1e-5``, fused).
    """

    misplaced_arguments = {"recurrent_actor": "the recurrent actor is its own policy, policy='MlpGruPolicy' "
                                              "(RecurrentDualBranchPolicy, with policy_kwargs memory_size)"}
    """Arguments this policy does not take because they belong elsewhere, each with where: a ``policy_kwargs`` key
    among them is refused with that pointer (``policy_parts.refuse_misplaced_arguments``)."""

    recurrent_actor: bool = False  # a class's fact: RecurrentDualBranchPolicy's actor has a GRU state

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        n_uavs: int = 1,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        detection_hold: bool = True,
        relative_scan: bool = False,
        relative_move: bool = False,
        key_area_centres: list[tuple[float, float]] | None = None,
        map_size: tuple[float, float] | None = None,
        band_hold: tuple[int, int, int] | None = None,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        self.n_sectors = check_action_space(action_space, "DualBranchPolicy")
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"DualBranchPolicy needs a flat Box observation space, got {observation_space}")
        n_uavs = check_team_size(n_uavs)
        refuse_misplaced_arguments(type(self), kwargs)
        unsupported = sorted(k for k, v in kwargs.items() if k in ("use_sde", "share_features_extractor") and v)
        if unsupported:
            raise ValueError(f"DualBranchPolicy does not support {unsupported}: the actions are discrete and "
                             "every UAV has its own networks")
        kwargs.pop("use_sde", None)
        kwargs.pop("share_features_extractor", None)
        self.n_uavs = n_uavs
        self.detection_hold = detection_hold
        self.band_hold = check_band_hold(band_hold, observation_space)
        self._init_frames(relative_scan, relative_move, key_area_centres, map_size)
        net_arch = normalize_net_arch(net_arch)
        optimizer_kwargs = default_optimizer_kwargs(optimizer_class, optimizer_kwargs)
        super().__init__(observation_space, action_space, lr_schedule, net_arch=net_arch,
                         activation_fn=activation_fn, ortho_init=ortho_init, share_features_extractor=True,
                         optimizer_class=optimizer_class, optimizer_kwargs=optimizer_kwargs, **kwargs)

    # ---------------------------------------------------------------- build
    def _build(self, lr_schedule: Schedule) -> None:
        m = self.n_uavs
        obs_dim = int(np.prod(self.observation_space.shape))
        pi_sizes, vf_sizes = self.net_arch["pi"], self.net_arch["vf"]
        self.actor_trunk = BatchedTrunk(m, obs_dim, pi_sizes, self.activation_fn)
        latent_size = self._build_actor_memory(self.actor_trunk.out_features)
        n_moves, n_scans = (int(n) for n in self.action_space.nvec)
        self.move_branch = BatchedLinear(m, latent_size, n_moves, gain=0.01)
        self.scan_branch = BatchedLinear(m, latent_size, n_scans, gain=0.01)
        self.critic_trunk = BatchedTrunk(m, obs_dim, vf_sizes, self.activation_fn)
        self.value_head = BatchedLinear(m, self.critic_trunk.out_features, 1, gain=1.0)
        self.action_dist = MultiCategoricalDistribution(list(self.action_space.nvec))
        self._register_move_frame()
        self._register_band_hold()
        self._finish_build(lr_schedule)

    def _build_actor_memory(self, latent_size: int) -> int:
        """The layers between the actor's trunk and its branches (none here) and the branches' input width."""
        return latent_size

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return self._constructor_parameters_with(n_uavs=self.n_uavs, detection_hold=self.detection_hold,
                                                 band_hold=self.band_hold, **self._frame_parameters())

    # ------------------------------------------------------------ reshaping
    def to_agent_major(self, x: th.Tensor) -> th.Tensor:
        """(copies·m, ...) in slot order → (m, copies, ...)."""
        if x.shape[0] % self.n_uavs:
            raise ValueError(f"a batch of {x.shape[0]} observations is not whole copies of the team: "
                             f"expected a multiple of n_uavs={self.n_uavs} in slot order copy * m + agent")
        return x.reshape(-1, self.n_uavs, *x.shape[1:]).transpose(0, 1)

    def to_slot_major(self, x: th.Tensor) -> th.Tensor:
        """(m, copies, ...) → (copies·m, ...) in slot order."""
        return x.transpose(0, 1).reshape(-1, *x.shape[2:])

    # ------------------------------------------------------ agent-major nets
    def actor_latent(self, observations: th.Tensor, memory: th.Tensor | None = None
                     ) -> tuple[th.Tensor, th.Tensor | None]:
        """The features the branches read (m, B, k), and the new GRU state: None, this actor has none."""
        return self.actor_trunk(observations), None

    def branch_logits(self, observations: th.Tensor, latent: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Move and scan logits, each (m, B, 9), from the actor's features (in the absolute action frame)."""
        return self.absolute_logits(observations, self.move_branch(latent), self.scan_branch(latent))

    def agent_logits(self, observations: th.Tensor, memory: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor]:
        """Move and scan logits, each (m, B, 9), from agent-major observations (m, B, n) (and, for a recurrent
        actor, the GRU state before this step)."""
        observations = observations.float()
        latent, _ = self.actor_latent(observations, memory)
        return self.branch_logits(observations, latent)

    def agent_values(self, observations: th.Tensor) -> th.Tensor:
        """V(s), (m, B), from agent-major observations."""
        return self.value_head(self.critic_trunk(observations.float())).squeeze(-1)

    def agent_distribution(self, observations: th.Tensor, memory: th.Tensor | None = None
                           ) -> MultiCategoricalDistribution:
        """Joint distribution over (m·B) rows; ``.distribution`` = [move, scan] Categoricals."""
        move_logits, scan_logits = self.agent_logits(observations, memory)
        logits = th.cat([move_logits, scan_logits], dim=-1).reshape(-1, move_logits.shape[-1] + scan_logits.shape[-1])
        return self.action_dist.proba_distribution(action_logits=logits)

    def evaluate_agent_actions(self, observations: th.Tensor, actions: th.Tensor, memory: th.Tensor | None = None,
                               episode_starts: th.Tensor | None = None) -> dict[str, th.Tensor]:
        """Per-branch log π(a|s) and entropies and V(s) for agent-major batches, each (m, B).

        Computed from the normalized logits directly rather than through SB3's distribution
        objects (the same law, without building and validating two distributions per
        minibatch), with the functions the rollout samples with, so the first epoch's
        ratio π/π_old is 1 (exactly for a feedforward actor, to float rounding for a recurrent one).
        A recurrent actor reads the batch as sequences: ``memory`` and ``episode_starts`` as in
        :meth:`RecurrentDualBranchPolicy.sequence_latent`.
        """
        actions = actions.long()
        observations = observations.float()
        out = {"values": self.agent_values(observations)}
        latent = self._update_latent(observations, memory, episode_starts)
        both_logits = self.branch_logits(observations, latent)
        for column, (branch, logits) in enumerate(zip(("move", "scan"), both_logits)):
            log_probs = normalized_log_probs(logits)
            out[f"log_prob_{branch}"] = log_probs.gather(-1, actions[..., column:column + 1]).squeeze(-1)
            out[f"entropy_{branch}"] = categorical_entropy(log_probs)
        return out

    def _update_latent(self, observations: th.Tensor, memory: th.Tensor | None, episode_starts: th.Tensor | None
                       ) -> th.Tensor:
        """The actor's features for an update's minibatch (a feedforward actor: step by step)."""
        return self.actor_latent(observations)[0]

    def agent_actions(self, observations: th.Tensor, deterministic: bool = False, memory: th.Tensor | None = None,
                      uniform: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor | None]:
        """The one action sampler, for the rollout and for ``predict``: actions (m, B, 2), the normalized
        log-probabilities of both branches (m, B, 2, K; K = 9 with the paper's 8 sectors, ``branch_log_probs``),
        where the detection hold decided (m, B) and the new GRU state (m, B, memory_size; None for a feedforward
        actor; ``memory`` is the state before).

        Both branches' logits are normalized in one (m, B, 2, K) tensor and drawn by inverse-CDF
        sampling from torch's generator (``sample_categorical``: the law of ``Categorical.sample``,
        without building and validating SB3's distribution objects every step), or their argmax when
        ``deterministic``; then the detection hold (docs/model.md §9.3). ``uniform`` (m, B, 2, 1) replaces
        torch's generator for the draws (the evaluation's per-episode streams).
        """
        observations = observations.float()
        latent, memory = self.actor_latent(observations, memory)
        log_probs = branch_log_probs(*self.branch_logits(observations, latent))
        n_actions = (int(self.action_space.nvec[0]), int(self.action_space.nvec[1]))
        actions = log_probs.argmax(dim=-1) if deterministic else sample_branches(log_probs, n_actions, uniform)
        if self.detection_hold:
            held = detection_held(observations, self.hold_distance_fields, self.hold_team_fields,
                                  self.hold_team_at_most)
            actions = apply_detection_hold(observations, actions, n_sectors=self.n_sectors, holding=held)
        else:
            held = th.zeros(actions.shape[:-1], dtype=th.bool, device=actions.device)
        return actions, log_probs, held, memory

    def team_actions(self, observations: th.Tensor, state: th.Tensor | None = None, deterministic: bool = False,
                     uniform: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor | None]:
        """``predict``'s actions on slot-ordered tensors, for the batched evaluation: observations
        (copies·m, n) → actions (copies·m, 2) and the new GRU state (copies·m, memory_size; None for a
        feedforward actor; ``state`` None is h_0 = 0). ``uniform`` (copies·m, 2) drives the draws instead
        of torch's generator. Call it under ``th.no_grad()``."""
        observations = self.to_agent_major(observations.float())
        memory = self._team_memory(observations.shape[1], state)
        if uniform is not None:
            uniform = self.to_agent_major(uniform).unsqueeze(-1)
        actions, _, _, memory = self.agent_actions(observations, deterministic=deterministic, memory=memory,
                                                   uniform=uniform)
        return self.to_slot_major(actions), None if memory is None else self.to_slot_major(memory)

    def _team_memory(self, n_copies: int, state: th.Tensor | None) -> th.Tensor | None:
        """The GRU state ``team_actions`` starts from, agent-major: None, this actor has none."""
        return None

    # ---------------------------------------------------- SB3's interface
    def forward(self, obs: th.Tensor, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        observations = self.to_agent_major(self.extract_features(obs, self.pi_features_extractor))
        actions, log_probs, _, _ = self.agent_actions(observations, deterministic=deterministic)
        log_prob = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1).sum(dim=-1)  # joint: move + scan
        values = self.agent_values(observations)
        return (self.to_slot_major(actions), self.to_slot_major(values).unsqueeze(-1),
                self.to_slot_major(log_prob))

    def get_distribution(self, obs: th.Tensor) -> MultiCategoricalDistribution:
        """Joint distribution with rows in agent-major order (m·copies); see :meth:`to_agent_major`."""
        return self.agent_distribution(self.to_agent_major(self.extract_features(obs, self.pi_features_extractor)))

    def predict_values(self, obs: th.Tensor) -> th.Tensor:
        observations = self.to_agent_major(self.extract_features(obs, self.vf_features_extractor))
        return self.to_slot_major(self.agent_values(observations)).unsqueeze(-1)

    def evaluate_actions(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """SB3's signature on slot-ordered batches: values (N, 1), joint log-prob (N,), entropy (N,)."""
        out = self.evaluate_agent_actions(self.to_agent_major(self.extract_features(obs)),
                                          self.to_agent_major(actions))
        values = self.to_slot_major(out["values"]).unsqueeze(-1)
        log_prob = self.to_slot_major(out["log_prob_move"] + out["log_prob_scan"])
        entropy = self.to_slot_major(out["entropy_move"] + out["entropy_scan"])
        return values, log_prob, entropy

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self.team_actions(observation, deterministic=deterministic)[0]  # no values: predict needs none

    # --------------------------------------------------------------- export
    def uav_module(self, agent: int) -> nn.Module:
        """A plain ``nn.Module`` with UAV ``agent``'s actor weights: obs (B, n) → greedy actions (B, 2), the
        detection hold applied; a recurrent actor's takes and returns its GRU state too
        (:mod:`sb3_murppo.common.model_files.export`)."""
        from sb3_murppo.common.model_files.export import uav_actor

        return uav_actor(self, agent)


class RecurrentDualBranchPolicy(DualBranchPolicy):
    """:class:`DualBranchPolicy` with a per-UAV GRU cell between the actor's trunk and its branches
    (``docs/model.md`` §9.7): ``"MlpGruPolicy"``. The critic stays feedforward. It acts with
    ``predict(obs, state, episode_start)``, as sb3-contrib's ``RecurrentPPO``; MURPPO's rollout stores the
    state each step started from, and the update replays whole sequences of ``sequence_length`` steps.

    :param memory_size: the GRU state's width.

    The other parameters are :class:`DualBranchPolicy`'s.
    """

    recurrent_actor = True

    def __init__(self, *args: Any, memory_size: int = 64, **kwargs: Any):
        self.memory_size = check_memory_size(memory_size)
        super().__init__(*args, **kwargs)

    def _build_actor_memory(self, latent_size: int) -> int:
        self.actor_memory = BatchedGRUCell(self.n_uavs, latent_size, self.memory_size)
        return self.memory_size

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "memory_size": self.memory_size}

    def initial_memory(self, n_copies: int) -> th.Tensor:
        """The GRU state at an episode's start, zeros (m, copies, memory_size)."""
        return th.zeros(self.n_uavs, n_copies, self.memory_size, device=self.device)

    @staticmethod
    def restart_memory(memory: th.Tensor, episode_starts: th.Tensor) -> th.Tensor:
        """The GRU state (..., memory_size) zeroed where an episode starts (``episode_starts`` (...), bool):
        every episode begins from h_0 = 0 (docs/model.md §9.7), in the rollout, the update and ``predict``."""
        return memory * (~episode_starts.bool()).unsqueeze(-1).to(memory.dtype)

    def _check_memory(self, memory: th.Tensor | None, rows: int) -> None:
        if memory is None:
            raise ValueError("a recurrent policy needs its GRU state: act with predict(obs, state, "
                             "episode_start) (state None at an episode's start), or pass memory")
        if memory.shape != (self.n_uavs, rows, self.memory_size):
            raise ValueError(f"the GRU state has shape {tuple(memory.shape)}, expected "
                             f"{(self.n_uavs, rows, self.memory_size)} (n_uavs, copies, memory_size)")

    def actor_latent(self, observations: th.Tensor, memory: th.Tensor | None = None
                     ) -> tuple[th.Tensor, th.Tensor | None]:
        """The features the branches read (m, B, memory_size) and the new GRU state, from ``memory``
        (m, B, memory_size), the GRU state before this step."""
        latent = self.actor_trunk(observations)
        self._check_memory(memory, observations.shape[1])
        memory = self.actor_memory(latent, memory)
        return memory, memory

    def sequence_latent(self, observations: th.Tensor, memory: th.Tensor, episode_starts: th.Tensor) -> th.Tensor:
        """A recurrent actor's features over whole sequences (docs/model.md §9.7), for the update.

        ``observations`` (m, C·L, n) are C sequences of L consecutive steps each, ``memory`` (m, C, memory_size)
        the GRU state stored when each sequence's first step was taken, ``episode_starts`` (m, C·L) where an
        episode began (the state is zeroed there, as the rollout did). The GRU is unrolled over the L steps
        with gradients through the whole sequence (truncated backpropagation through time)."""
        n_sequences = memory.shape[1]
        self._check_memory(memory, n_sequences)
        latent = self.actor_trunk(observations)
        latent = latent.reshape(self.n_uavs, n_sequences, -1, latent.shape[-1])
        starts = episode_starts.reshape(self.n_uavs, n_sequences, -1)
        states = []
        for step in range(latent.shape[2]):  # a recurrence: one GRU step after the other
            memory = self.actor_memory(latent[:, :, step], self.restart_memory(memory, starts[:, :, step]))
            states.append(memory)
        return th.stack(states, dim=2).reshape(self.n_uavs, observations.shape[1], self.memory_size)

    def _update_latent(self, observations: th.Tensor, memory: th.Tensor | None, episode_starts: th.Tensor | None
                       ) -> th.Tensor:
        if memory is None or episode_starts is None:
            raise ValueError("a recurrent policy evaluates sequences: pass memory (m, C, memory_size) and "
                             "episode_starts (m, C·L)")
        return self.sequence_latent(observations, memory, episode_starts)

    def _team_memory(self, n_copies: int, state: th.Tensor | None) -> th.Tensor:
        return self.initial_memory(n_copies) if state is None else self.to_agent_major(state)

    def _stateless(self, what: str):
        raise ValueError(f"{what} has no GRU state to read: a recurrent policy acts with predict(obs, state, "
                         "episode_start) and its agent-major methods take memory")

    def forward(self, obs: th.Tensor, deterministic: bool = False):
        self._stateless("forward")

    def get_distribution(self, obs: th.Tensor):
        self._stateless("get_distribution")

    def evaluate_actions(self, obs: th.Tensor, actions: th.Tensor):
        self._stateless("evaluate_actions")

    def _predict(self, observation: th.Tensor, deterministic: bool = False):
        self._stateless("_predict")

    def predict(self, observation, state: np.ndarray | None = None, episode_start: np.ndarray | None = None,
                deterministic: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """SB3's ``predict``, reading and returning the GRU state (slot order, (copies·m, memory_size)) as
        ``state``, as sb3-contrib's ``RecurrentPPO`` does: ``state=None`` or ``episode_start`` True for a slot
        start that slot's episode afresh."""
        check_observation_values(observation, self.observation_space)
        self.set_training_mode(False)
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        slots = obs_tensor.shape[0]
        memory = (th.zeros(slots, self.memory_size, device=self.device) if state is None
                  else th.as_tensor(np.asarray(state), dtype=th.float32, device=self.device).reshape(slots, -1))
        if memory.shape != (slots, self.memory_size):
            raise ValueError(f"state has shape {tuple(memory.shape)}, expected {(slots, self.memory_size)} "
                             "(slots, memory_size): pass back the state predict returned, or None")
        if episode_start is not None:
            starts = th.as_tensor(np.asarray(episode_start, dtype=bool).reshape(slots), device=self.device)
            memory = self.restart_memory(memory, starts)
        with th.no_grad():
            actions, memory = self.team_actions(obs_tensor, memory, deterministic=deterministic)
        actions = actions.cpu().numpy().reshape((-1, *self.action_space.shape))
        state = memory.cpu().numpy()
        if not vectorized_env:
            actions = actions.squeeze(axis=0)
        return actions, state


MlpPolicy = DualBranchPolicy
MlpGruPolicy = RecurrentDualBranchPolicy
