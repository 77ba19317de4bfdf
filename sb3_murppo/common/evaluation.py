"""Team evaluation: localization rate, error, first localized step and rewards (SPEC 4).

One loop for trained models and reference policies alike, on a plain ParallelEnv (one
copy), so ``enjoy.py``, the training-time evaluation and the benchmarks report the same
numbers the same way.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from envs.radiation_search import RadiationSearchEnv
from envs.reference_policies import run_episode

Policy = Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]


def model_policy(model, env: RadiationSearchEnv, deterministic: bool = True) -> Policy:
    """Wrap an SB3 model of this plugin as ``observations dict -> actions dict`` for one team."""
    agents = list(env.possible_agents)

    def act(observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        batch = np.stack([observations[agent] for agent in agents])  # slot order of one copy
        actions, _ = model.predict(batch, deterministic=deterministic)
        return {agent: actions[i].astype(np.int64) for i, agent in enumerate(agents)}

    return act


def evaluate_team(env: RadiationSearchEnv, policy: Policy, n_episodes: int, seed: int | None = 0,
                  frames: list | None = None, progress: bool = False) -> dict[str, Any]:
    """Run ``n_episodes`` episodes (episode k seeded ``seed + k``) and summarize them.

    :returns: means (``localization_rate``, ``localization_error`` over episodes that
        localized, ``first_localization_step`` over those, ``team_reward``, ``uav_rewards``)
        and the per-episode lists under ``episodes``.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes={n_episodes!r} is invalid: an integer >= 1")
    episodes = []
    iterator = range(n_episodes)
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="episodes", unit="ep")
    for k in iterator:
        episode_seed = None if seed is None else seed + k
        episodes.append(run_episode(env, policy, seed=episode_seed, frames=frames))
    rates = [e["localization_rate"] for e in episodes]
    errors = [e["localization_error"] for e in episodes if e["localization_error"] is not None]
    firsts = [e["first_localized_step"] for e in episodes if e["first_localized_step"] is not None]
    agents = list(env.possible_agents)
    return {
        "n_episodes": n_episodes,
        "localization_rate": float(np.mean(rates)),
        "localization_rate_per_episode": rates,
        "localization_error": float(np.mean(errors)) if errors else None,
        "first_localization_step": float(np.mean(firsts)) if firsts else None,
        "episodes_localized": len(firsts),
        "team_reward": float(np.mean([e["team_reward"] for e in episodes])),
        "uav_rewards": {a: float(np.mean([e["uav_rewards"][a] for e in episodes])) for a in agents},
        "episodes": episodes,
    }

