"""Team episode metrics recorded during training: the paper's figures, from the vec env's infos.

Per-UAV episode reward (Figure 6), localization rate (Figure 7), plus the localization error and
the first localized step (docs/model.md §4). Slots of the vector env are ``copy * m + agent``.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from stable_baselines3.common.utils import safe_mean


class TeamEpisodeStats:
    """Per-UAV and team episode metrics from the vec env's final-step infos.

    Reads SB3's ``VecMonitor`` ``episode`` info (per-slot return) and the env's
    ``episode_localization_rate`` / ``episode_mean_error`` / ``first_localized_step``.
    Keeps the last ``window`` episodes for logging and the whole ``history`` for analysis.
    """

    def __init__(self, n_uavs: int, window: int = 100):
        self.n_uavs = n_uavs
        self.window = window
        self.uav_rewards = [deque(maxlen=window) for _ in range(n_uavs)]
        self.team_rewards: deque = deque(maxlen=window)
        self.localization_rates: deque = deque(maxlen=window)
        self.localization_errors: deque = deque(maxlen=window)
        self.first_localized: deque = deque(maxlen=window)
        self.history: list[dict[str, Any]] = []
        self.episodes = 0

    def update(self, infos: list[dict], dones: np.ndarray, num_timesteps: int) -> int:
        """Record every team whose episode ended this step; returns how many ended."""
        m = self.n_uavs
        finished = 0
        for start in (np.flatnonzero(dones[::m]) * m).tolist():  # a team's slots end together
            team = infos[start : start + m]
            rewards = [float(info["episode"]["r"]) if "episode" in info else math.nan for info in team]
            rate = team[0].get("episode_localization_rate")
            error = team[0].get("episode_mean_error")
            first = team[0].get("first_localized_step")
            for agent, reward in enumerate(rewards):
                self.uav_rewards[agent].append(reward)
            self.team_rewards.append(sum(rewards))
            if rate is not None:
                self.localization_rates.append(rate)
            if error is not None:
                self.localization_errors.append(error)
            self.first_localized.append(first if first is not None else math.nan)
            self.history.append({"episode": self.episodes, "timesteps": num_timesteps, "localization_rate": rate,
                                 "localization_error": error, "first_localized_step": first,
                                 "team_reward": sum(rewards), **{f"reward_uav_{i}": r for i, r in enumerate(rewards)}})
            self.episodes += 1
            finished += 1
        return finished

    def record(self, logger) -> None:
        """Log the window means with SB3's key grammar."""
        if not self.team_rewards:
            return
        for agent, rewards in enumerate(self.uav_rewards):
            logger.record(f"rollout/ep_rew_mean/uav_{agent}", safe_mean(list(rewards)))
        logger.record("rollout/team_rew_mean", safe_mean(list(self.team_rewards)))
        if self.localization_rates:
            logger.record("rollout/localization_rate", safe_mean(list(self.localization_rates)))
        if self.localization_errors:
            # to the micrometre: noise-free ranging trilaterates exactly, and 2e-13 m of float rounding
            # reads as a measurement in the tables
            logger.record("rollout/localization_error", round(float(safe_mean(list(self.localization_errors))), 6))
        first = [f for f in self.first_localized if not math.isnan(f)]
        if first:
            logger.record("rollout/first_localized_step", safe_mean(first))
        logger.record("rollout/episodes", self.episodes)
