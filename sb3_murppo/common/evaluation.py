"""Team evaluation: the one episode loop for trained models and reference policies (docs/model.md §4).

Every score in the package comes from :func:`run_episode` on a plain ParallelEnv (one
copy): ``enjoy.py``, the training-time evaluation, the comparison and the evaluation
protocol (:mod:`sb3_murppo.protocol`) report the same per-episode fields with the same names:

* ``localization_rate``: fraction of the episode's T steps with I(t) = 1;
* ``localized``: whether the episode had at least one localized step;
* ``first_localization_step``: the first step t (1..T) with I(t) = 1, None if none;
* ``localization_error``: mean trilateration error over the localized steps (m), None if none;
* ``collisions``: blocked moves summed over the UAVs;
* ``team_reward`` and ``uav_rewards``: episode returns.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from envs.radiation_search import RadiationSearchEnv

Policy = Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]
EPISODE_FIELDS = ("localization_rate", "localized", "first_localization_step", "localization_error", "collisions",
                  "team_reward", "uav_rewards")


class ModelPolicy:
    """An SB3 model of this plugin as ``observations dict -> actions dict`` for one team.

    It passes the model's ``state`` from step to step (SB3's ``predict(obs, state, episode_start)``):
    ``None`` for a feedforward model, the GRU state of a recurrent actor (docs/model.md §9.7).
    :func:`run_episode` calls :meth:`reset` at every episode's start."""

    def __init__(self, model, env: RadiationSearchEnv, deterministic: bool = True):
        self.model, self.deterministic = model, deterministic
        self.agents = list(env.possible_agents)
        self.state = None

    def reset(self) -> None:
        self.state = None

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        batch = np.stack([observations[agent] for agent in self.agents])  # slot order of one copy
        actions, self.state = self.model.predict(batch, state=self.state, deterministic=self.deterministic)
        return {agent: actions[i].astype(np.int64) for i, agent in enumerate(self.agents)}


def model_policy(model, env: RadiationSearchEnv, deterministic: bool = True) -> ModelPolicy:
    """Wrap an SB3 model of this plugin as ``observations dict -> actions dict`` for one team (:class:`ModelPolicy`)."""
    return ModelPolicy(model, env, deterministic)


def run_episode(env: RadiationSearchEnv, policy: Policy, seed: int | None = None, frames: list | None = None
                ) -> dict[str, Any]:
    """One episode of ``policy``; returns the per-episode fields of the module docstring."""
    observations, infos = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()  # a policy with memory starts every episode afresh
    per_uav = dict.fromkeys(env.possible_agents, 0.0)
    collisions = 0
    if frames is not None:
        frames.append(env.render())
    while env.agents:
        observations, rewards, _, _, infos = env.step(policy(observations))
        for agent, reward in rewards.items():
            per_uav[agent] += reward
        collisions += sum(bool(infos[agent]["collided"]) for agent in env.possible_agents)
        if frames is not None:
            frames.append(env.render())
    last = infos[env.possible_agents[0]]
    first = last["first_localized_step"]
    return {"localization_rate": last["episode_localization_rate"], "localized": first is not None,
            "first_localization_step": first, "localization_error": last["episode_mean_error"],
            "collisions": collisions, "team_reward": float(sum(per_uav.values())), "uav_rewards": per_uav}


def summarize_episodes(episodes: list[dict[str, Any]], agents: list[str]) -> dict[str, Any]:
    """Means over episodes; the first-localization step and the error over the episodes that localized."""
    rates = [e["localization_rate"] for e in episodes]
    errors = [e["localization_error"] for e in episodes if e["localization_error"] is not None]
    firsts = [e["first_localization_step"] for e in episodes if e["first_localization_step"] is not None]
    return {
        "n_episodes": len(episodes),
        "localization_rate": float(np.mean(rates)),
        "localization_rate_per_episode": rates,
        "episodes_localized": len(firsts),
        "localized_episode_fraction": len(firsts) / len(episodes),
        "first_localization_step": float(np.mean(firsts)) if firsts else None,
        "first_localization_step_median": float(np.median(firsts)) if firsts else None,
        "localization_error": float(np.mean(errors)) if errors else None,
        "collisions": float(np.mean([e["collisions"] for e in episodes])),
        "team_reward": float(np.mean([e["team_reward"] for e in episodes])),
        "uav_rewards": {a: float(np.mean([e["uav_rewards"][a] for e in episodes])) for a in agents},
        "episodes": episodes,
    }


def evaluate_team(env: RadiationSearchEnv, policy: Policy, n_episodes: int, seed: int | None = 0,
                  frames: list | None = None, progress: bool = False) -> dict[str, Any]:
    """Run ``n_episodes`` episodes (episode k seeded ``seed + k``) and summarize them (:func:`summarize_episodes`)."""
    if not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(f"n_episodes={n_episodes!r} is invalid: an integer >= 1")
    iterator = range(n_episodes)
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="episodes", unit="ep")
    episodes = [run_episode(env, policy, seed=None if seed is None else seed + k, frames=frames) for k in iterator]
    return summarize_episodes(episodes, list(env.possible_agents))
