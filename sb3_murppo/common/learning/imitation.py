"""Warm start by behaviour cloning from a reference policy (``docs/model.md`` §9.6).

A per-UAV policy is first fitted to a hand-written teacher (``sweep`` by default) on
episodes of the training scenario: each UAV's actor by cross-entropy on both branches of
its own UAV's actions, each UAV's critic by regression on the teacher's discounted
returns, so reinforcement learning starts from a sensible policy *and* a critic that
already knows what that policy is worth. Steps the detection hold decides are left out of
the actor's fit (the hold, not the network, acts there), as in the MURPPO loss.

The teacher reads only what a UAV knows (``sweep``), unless ``oracle`` is asked for.
Demonstration episodes are seeded from ``DEMONSTRATION_SEED``, far from the evaluation
episodes (seeds 10000..), so the warm start never sees them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from envs.config import RadiationSearchConfig
from envs.contract import band_hold_of, check_positive_int, holds
from envs.radiation_search import RadiationSearchEnv
from envs.reference_policies import POLICIES, make_reference_policy

DEMONSTRATION_SEED = 2_000_000
WARM_START_KEYS = ("teacher", "episodes", "gradient_steps", "batch_size", "learning_rate")


@dataclass(frozen=True)
class WarmStart:
    """How to warm-start a policy by behaviour cloning; the keys of the algorithms' ``warm_start`` dict."""

    teacher: str = "sweep"
    """Reference policy to imitate: ``sweep`` (what a UAV knows) or ``oracle`` (privileged)."""
    episodes: int = 300
    """Demonstration episodes of the training scenario."""
    gradient_steps: int = 3000
    """Adam steps of the fit (actor and critic together)."""
    batch_size: int = 256
    """Samples per UAV per step."""
    learning_rate: float = 1e-3
    """Adam's learning rate for the fit (its own optimizer; the RL optimizer starts fresh)."""

    @classmethod
    def from_kwargs(cls, value: dict[str, Any] | None) -> WarmStart | None:
        """Validate a ``warm_start`` dict (None: no warm start); the errors name the key and what is allowed."""
        if value is None:
            return None
        if not isinstance(value, dict):
            raise ValueError(f"warm_start={value!r} is invalid: None or a dict with keys {WARM_START_KEYS}")
        unknown = sorted(set(value) - set(WARM_START_KEYS))
        if unknown:
            raise ValueError(f"warm_start has unknown key(s) {unknown}: allowed keys are {WARM_START_KEYS}")
        warm = cls(**value)
        if warm.teacher not in ("sweep", "oracle"):
            raise ValueError(f"warm_start teacher={warm.teacher!r} is invalid: allowed are 'sweep', 'oracle'")
        for name in ("episodes", "gradient_steps", "batch_size"):
            check_positive_int(getattr(warm, name), f"warm_start {name}")
        if not warm.learning_rate > 0:
            raise ValueError(f"warm_start learning_rate={warm.learning_rate!r} is invalid: a number > 0")
        return warm


def collect_demonstrations(config: RadiationSearchConfig, teacher: str, episodes: int, gamma: float
                           ) -> dict[str, np.ndarray]:
    """Run ``teacher`` for ``episodes`` episodes; agent-major arrays (m, N, ...).

    Returns observations, actions, discounted returns ``G_t = Σ_k γ^k r_{t+k}`` (truncated at T)
    and ``policy_chosen`` (False where the detection hold acted).
    """
    if teacher not in POLICIES or teacher == "random":
        raise ValueError(f"teacher={teacher!r} is invalid: allowed are 'sweep', 'oracle'")
    env = RadiationSearchEnv(config=config.replace(track_sensing_table=False))
    policy = make_reference_policy(teacher, env)
    agents = env.possible_agents
    observations, actions, returns = [], [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=DEMONSTRATION_SEED + k)
        episode_obs, episode_actions, episode_rewards = [], [], []
        while env.agents:
            act = policy(obs)
            episode_obs.append(np.stack([obs[a] for a in agents]))
            episode_actions.append(np.stack([np.asarray(act[a], dtype=np.int64) for a in agents]))
            obs, rewards, _, _, _ = env.step(act)
            episode_rewards.append(np.array([rewards[a] for a in agents]))
        rewards = np.stack(episode_rewards)  # (T, m)
        discounted = np.zeros_like(rewards)
        running = np.zeros(len(agents))
        for t in range(len(rewards) - 1, -1, -1):
            running = rewards[t] + gamma * running
            discounted[t] = running
        observations.append(np.stack(episode_obs))
        actions.append(np.stack(episode_actions))
        returns.append(discounted)
    obs_array = np.concatenate(observations).swapaxes(0, 1).astype(np.float32)  # (m, N, 9)
    return {"observations": obs_array,
            "actions": np.concatenate(actions).swapaxes(0, 1),
            "returns": np.concatenate(returns).swapaxes(0, 1).astype(np.float32),
            "policy_chosen": ~holds(obs_array, band_hold_of(config))}


def behaviour_clone(policy, demonstrations: dict[str, np.ndarray], warm: WarmStart, seed: int | None = None
                    ) -> dict[str, float]:
    """Fit a per-UAV dual-branch policy (``agent_logits``/``agent_values``) to the demonstrations.

    Actor: cross-entropy of both branches on the policy-chosen steps; critic: ½ (G − V)². Each UAV
    draws its minibatches from its own samples. Returns the final per-branch training accuracy
    (greedy action = teacher's action) and value loss.
    """
    device = policy.device
    observations = th.as_tensor(demonstrations["observations"], device=device)
    actions = th.as_tensor(demonstrations["actions"], device=device)
    returns = th.as_tensor(demonstrations["returns"], device=device)
    chosen = th.as_tensor(demonstrations["policy_chosen"], device=device)
    m, samples = observations.shape[:2]
    if m != policy.n_uavs:
        raise ValueError(f"demonstrations are for n_uavs={m} UAVs; the policy has n_uavs={policy.n_uavs}")
    optimizer = th.optim.Adam([*policy.actor_parameters(), *policy.critic_parameters()], lr=warm.learning_rate)
    generator = th.Generator(device="cpu").manual_seed(0 if seed is None else int(seed))
    rows = th.arange(m, device=device)[:, None]
    batch = min(warm.batch_size, samples)
    policy.set_training_mode(True)
    for _ in range(warm.gradient_steps):
        index = th.randint(0, samples, (m, batch), generator=generator).to(device)
        obs, act, ret, mask = observations[rows, index], actions[rows, index], returns[rows, index], chosen[rows, index]
        move_logits, scan_logits = policy.agent_logits(obs)
        weights = mask.float()
        cross_entropy = (th.nn.functional.cross_entropy(move_logits.transpose(1, 2), act[..., 0], reduction="none")
                         + th.nn.functional.cross_entropy(scan_logits.transpose(1, 2), act[..., 1], reduction="none"))
        actor_loss = ((cross_entropy * weights).sum(dim=1) / weights.sum(dim=1).clamp(min=1.0)).sum()
        value_loss = (0.5 * (ret - policy.agent_values(obs)).pow(2)).mean(dim=1).sum()
        optimizer.zero_grad()
        (actor_loss + value_loss).backward()
        optimizer.step()
    policy.set_training_mode(False)
    with th.no_grad():
        move_logits, scan_logits = policy.agent_logits(observations)
        keep = chosen
        accuracy_move = (move_logits.argmax(-1) == actions[..., 0])[keep].float().mean().item()
        accuracy_scan = (scan_logits.argmax(-1) == actions[..., 1])[keep].float().mean().item()
        value_loss = (0.5 * (returns - policy.agent_values(observations)).pow(2)).mean().item()
    return {"accuracy_move": accuracy_move, "accuracy_scan": accuracy_scan, "value_loss": value_loss,
            "samples_per_uav": int(samples)}
