"""Minibatches of whole team-steps for the centralized-critic baselines.

A team-step is one copy of the environment at one time step: its m slots
(``copy * m + agent``) stay together so the critic can rebuild the global state. This is
how MAPPO's reference implementation samples (by time step and environment, all agents).
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import RolloutBufferSamples


def team_major(array: np.ndarray, n_uavs: int) -> np.ndarray:
    """(T, copies·m, ...) → (T·copies, m, ...): one row per team-step."""
    steps, slots = array.shape[:2]
    return array.reshape(steps * (slots // n_uavs), n_uavs, *array.shape[2:])


def team_minibatches(buffer: RolloutBuffer, n_uavs: int, teams_per_batch: int | None,
                     rng: np.random.Generator | None) -> Generator[RolloutBufferSamples, None, None]:
    """SB3 ``RolloutBufferSamples`` whose rows are whole teams in slot order.

    ``teams_per_batch=None`` yields the whole rollout once, in time order (A2C);
    otherwise a shuffled pass in batches of that many team-steps (PPO).
    """
    fields = {
        "observations": buffer.observations, "actions": buffer.actions, "old_values": buffer.values,
        "old_log_prob": buffer.log_probs, "advantages": buffer.advantages, "returns": buffer.returns,
    }
    fields = {name: team_major(value, n_uavs) for name, value in fields.items()}
    n_teams = fields["returns"].shape[0]
    order = np.arange(n_teams) if rng is None else rng.permutation(n_teams)
    size = n_teams if teams_per_batch is None else teams_per_batch
    for start in range(0, n_teams, size):
        index = order[start:start + size]
        data = {name: value[index].reshape(len(index) * n_uavs, *value.shape[2:]) for name, value in fields.items()}
        yield RolloutBufferSamples(
            observations=buffer.to_torch(data["observations"]),
            actions=buffer.to_torch(data["actions"]).long(),
            old_values=buffer.to_torch(data["old_values"]),
            old_log_prob=buffer.to_torch(data["old_log_prob"]),
            advantages=buffer.to_torch(data["advantages"]),
            returns=buffer.to_torch(data["returns"]),
        )


def per_agent_mean(values: th.Tensor, n_uavs: int) -> th.Tensor:
    """Mean over rows of each UAV, for slot-ordered rows of whole teams: (K·m,) → (m,)."""
    return values.reshape(-1, n_uavs).mean(dim=0)
