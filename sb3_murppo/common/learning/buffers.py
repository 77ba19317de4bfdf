"""Rollout buffer with per-branch log-probabilities and per-UAV minibatches.

SB3's ``RolloutBuffer`` keeps the joint ``log π_old(a|s)`` (the sum over branches); the
MURPPO loss needs ``log π_old(a_move|s)`` and ``log π_old(a_scan|s)`` separately (eqs.
23-24, Algorithm 1 line 4), so this subclass also stores them. Returns and advantages are
SB3's: with ``gae_lambda = 0`` its GAE is exactly the TD(0) advantage of eq. (20),
``A_t = r_t + γ V(s_{t+1}) − V(s_t)``.

:meth:`DualBranchRolloutBuffer.get_per_agent` regroups the slots (``copy * m + agent``)
by UAV and yields agent-major minibatches ``(m, B, ...)``, each UAV's rows drawn from its
own samples by its own random generator (docs/model.md §9: each UAV is trained only on
its own samples, and its minibatches do not depend on the other UAVs). For a recurrent actor
(docs/model.md §9.7) the buffer also keeps the GRU state each step started from, and the
minibatches are whole sequences of ``sequence_length`` consecutive steps of one env copy.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer


class AgentMajorSamples(NamedTuple):
    """One minibatch, every tensor agent-major: (m, B, ...)."""

    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob_move: th.Tensor
    old_log_prob_scan: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    policy_chosen: th.Tensor
    """bool (m, B): the executed action was the policy's own draw (not the hold's or an ε draw's)."""
    actor_memory: th.Tensor | None = None
    """Recurrent actor only: (m, C, memory_size), the GRU state at the start of each of the C sequences."""
    episode_starts: th.Tensor | None = None
    """Recurrent actor only: bool (m, C·L), where an episode began (the rows are C sequences of L steps)."""


def check_sequence_length(sequence_length: int, n_steps: int, batch_size: int) -> None:
    """A recurrent actor's update replays whole sequences: ``sequence_length`` must divide both sizes."""
    if n_steps % sequence_length or batch_size % sequence_length:
        raise ValueError(f"sequence_length={sequence_length} is invalid: it must divide n_steps={n_steps} and "
                         f"batch_size={batch_size} (the update replays whole sequences)")


class DualBranchRolloutBuffer(RolloutBuffer):
    """``RolloutBuffer`` + per-branch old log-probs + per-UAV minibatches.

    :param n_uavs: m; ``n_envs`` must be a multiple of it (slot = copy * m + agent).
    :param memory_size: a recurrent actor's GRU width (0: a feedforward actor, nothing more is stored).
    The other parameters are SB3's ``RolloutBuffer``'s.
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space,
                 device: th.device | str = "auto", gae_lambda: float = 1.0, gamma: float = 0.99, n_envs: int = 1,
                 n_uavs: int = 1, memory_size: int = 0):
        if n_envs % n_uavs:
            raise ValueError(f"n_envs={n_envs} slots is not whole copies of a team of n_uavs={n_uavs}")
        self.n_uavs = n_uavs
        self.memory_size = memory_size
        super().__init__(buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs)

    def reset(self) -> None:
        self.log_probs_branches = np.zeros((self.buffer_size, self.n_envs, 2), dtype=np.float32)
        self.policy_chosen = np.ones((self.buffer_size, self.n_envs), dtype=bool)
        self.actor_memory = np.zeros((self.buffer_size, self.n_envs, self.memory_size), dtype=np.float32)
        super().reset()

    def add(self, obs, action, reward, episode_start, value, log_prob, log_prob_branches=None,
            policy_chosen=None, actor_memory=None) -> None:
        """SB3's ``add`` plus ``log_prob_branches`` (n_envs, 2): log π_old of the executed move and scan,
        ``policy_chosen`` (n_envs,) bool: the policy drew the executed action (default: all True), and for a
        recurrent actor ``actor_memory`` (n_envs, memory_size): the GRU state this step started from."""
        if log_prob_branches is None:
            raise ValueError("DualBranchRolloutBuffer.add needs log_prob_branches (n_envs, 2) = "
                             "(log π(a_move|s), log π(a_scan|s))")
        if self.memory_size:
            if actor_memory is None:
                raise ValueError(f"DualBranchRolloutBuffer.add needs actor_memory (n_envs, {self.memory_size}): "
                                 "the buffer was made for a recurrent actor")
            self.actor_memory[self.pos] = np.asarray(actor_memory, dtype=np.float32).reshape(self.n_envs, -1)
        self.log_probs_branches[self.pos] = np.asarray(log_prob_branches, dtype=np.float32).reshape(self.n_envs, 2)
        self.policy_chosen[self.pos] = True if policy_chosen is None else np.asarray(policy_chosen, dtype=bool)
        super().add(obs, action, reward, episode_start, value, log_prob)

    def agent_major(self, array: np.ndarray) -> np.ndarray:
        """(T, copies·m, ...) → (m, T·copies, ...): each UAV's samples in one row."""
        steps, slots = array.shape[:2]
        grouped = array.reshape(steps, slots // self.n_uavs, self.n_uavs, *array.shape[2:])
        grouped = np.moveaxis(grouped, 2, 0)
        return grouped.reshape(self.n_uavs, steps * (slots // self.n_uavs), *array.shape[2:])

    def _sample_fields(self) -> dict[str, np.ndarray]:
        """The per-sample arrays of a minibatch, (T, copies·m, ...), by :class:`AgentMajorSamples` field."""
        return {
            "observations": self.observations,
            "actions": self.actions.astype(np.int64),
            "old_values": self.values,
            "old_log_prob_move": self.log_probs_branches[..., 0],
            "old_log_prob_scan": self.log_probs_branches[..., 1],
            "advantages": self.advantages,
            "returns": self.returns,
            "policy_chosen": self.policy_chosen,
        }

    def agent_sequences(self, array: np.ndarray, sequence_length: int) -> np.ndarray:
        """(T, copies·m, ...) → (m, copies·T/L, L, ...): each UAV's samples as sequences of L consecutive
        steps of one env copy (copy-major, then time)."""
        steps, slots = array.shape[:2]
        grouped = array.reshape(steps, slots // self.n_uavs, self.n_uavs, *array.shape[2:])
        grouped = np.moveaxis(grouped, (2, 1), (0, 1))  # (m, copies, T, ...)
        return grouped.reshape(self.n_uavs, -1, sequence_length, *array.shape[2:])

    def get_per_agent(self, batch_size: int, generators: list[np.random.Generator],
                      sequence_length: int | None = None) -> Generator[AgentMajorSamples, None, None]:
        """Agent-major minibatches of ``batch_size`` samples per UAV, one pass over the buffer.

        UAV i's rows are ``generators[i].permutation(S)`` of its own ``S = T · copies`` samples. With
        ``sequence_length`` L (a recurrent actor), whole sequences are drawn instead:
        ``generators[i].permutation(C)`` of its ``C = copies · T / L`` sequences, ``batch_size / L`` of
        them per minibatch, each sequence's rows consecutive (:meth:`agent_sequences`).
        """
        assert self.full, "the rollout buffer is not full"
        if len(generators) != self.n_uavs:
            raise ValueError(f"get_per_agent needs one generator per UAV ({self.n_uavs}), got {len(generators)}")
        if sequence_length is not None:
            yield from self._get_sequences(batch_size, generators, sequence_length)
            return
        # Each field once as a tensor of all UAVs' samples in a row, (m·S, ...); a minibatch is then one
        # index_select per field (a copy, so the same floats as indexing the arrays, at a fraction of the
        # cost of numpy's two-dimensional fancy indexing once the team is a stack of seeds).
        fields = {name: self.to_torch(self.agent_major(value)).flatten(0, 1)
                  for name, value in self._sample_fields().items()}
        samples = fields["advantages"].shape[0] // self.n_uavs
        order = np.stack([rng.permutation(samples) for rng in generators])  # (m, S)
        rows = th.as_tensor(order + np.arange(self.n_uavs)[:, None] * samples, device=self.device)
        for start in range(0, samples, batch_size):
            index = rows[:, start:start + batch_size]
            yield AgentMajorSamples(**{name: value.index_select(0, index.flatten()).view(*index.shape, *value.shape[1:])
                                       for name, value in fields.items()})

    def _get_sequences(self, batch_size: int, generators: list[np.random.Generator], sequence_length: int
                       ) -> Generator[AgentMajorSamples, None, None]:
        check_sequence_length(sequence_length, self.buffer_size, batch_size)
        fields = {**self._sample_fields(), "episode_starts": self.episode_starts.astype(bool)}
        fields = {name: self.agent_sequences(value, sequence_length) for name, value in fields.items()}
        first_memory = self.agent_sequences(self.actor_memory, sequence_length)[:, :, 0]  # (m, C, memory_size)
        sequences = first_memory.shape[1]
        order = np.stack([rng.permutation(sequences) for rng in generators])  # (m, C)
        rows = np.arange(self.n_uavs)[:, None]
        per_batch = batch_size // sequence_length
        for start in range(0, sequences, per_batch):
            index = order[:, start:start + per_batch]
            batch = {name: self.to_torch(value[rows, index].reshape(self.n_uavs, -1, *value.shape[3:]))
                     for name, value in fields.items()}
            yield AgentMajorSamples(**batch, actor_memory=self.to_torch(first_memory[rows, index]))
