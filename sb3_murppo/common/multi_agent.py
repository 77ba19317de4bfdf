"""What every algorithm of the plugin shares: team layout, team metrics, load checks, export.

Slots of the vector env are ``copy * m + agent`` (``envs.make_vec_env``). The team
metrics answer the paper's figures: per-UAV episode reward (Figure 6), localization
rate (Figure 7), plus the localization error and first localized step (SPEC 4).
"""

from __future__ import annotations

import io
import math
import pathlib
import zipfile
from collections import deque
from typing import Any

import numpy as np
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.utils import safe_mean
from stable_baselines3.common.vec_env import VecEnv


def infer_n_agents(env: VecEnv | None, n_agents: int | None) -> int | None:
    """m from the argument or the env's ``n_agents`` attribute (``envs.make_vec_env`` sets it)."""
    found = getattr(env, "n_agents", None) if env is not None else None
    if n_agents is not None and found is not None and n_agents != found:
        raise ValueError(f"n_agents={n_agents} does not match the env's team of n_agents={found} UAVs")
    m = n_agents if n_agents is not None else found
    if env is not None and m is None:
        raise ValueError("cannot tell the team size: pass n_agents= or use a per-agent vec env from "
                         "envs.make_vec_env (it has an n_agents attribute)")
    if m is not None and (not isinstance(m, (int, np.integer)) or m < 1):
        raise ValueError(f"n_agents={m!r} is invalid: an integer >= 1")
    if env is not None and env.num_envs % m:
        raise ValueError(f"the env has {env.num_envs} slots, not whole copies of a team of n_agents={m}: "
                         "slots must be ordered copy * m + agent")
    return None if m is None else int(m)


class TeamEpisodeStats:
    """Per-UAV and team episode metrics from the vec env's final-step infos.

    Reads SB3's ``VecMonitor`` ``episode`` info (per-slot return) and the env's
    ``episode_localization_rate`` / ``episode_mean_error`` / ``first_localized_step``.
    Keeps the last ``window`` episodes for logging and the whole ``history`` for analysis.
    """

    def __init__(self, n_agents: int, window: int = 100):
        self.n_agents = n_agents
        self.window = window
        self.uav_rewards = [deque(maxlen=window) for _ in range(n_agents)]
        self.team_rewards: deque = deque(maxlen=window)
        self.localization_rates: deque = deque(maxlen=window)
        self.localization_errors: deque = deque(maxlen=window)
        self.first_localized: deque = deque(maxlen=window)
        self.history: list[dict[str, Any]] = []
        self.episodes = 0

    def update(self, infos: list[dict], dones: np.ndarray, num_timesteps: int) -> int:
        """Record every team whose episode ended this step; returns how many ended."""
        m = self.n_agents
        finished = 0
        for start in range(0, len(dones), m):
            if not dones[start]:
                continue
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
            logger.record("rollout/localization_error", safe_mean(list(self.localization_errors)))
        first = [f for f in self.first_localized if not math.isnan(f)]
        if first:
            logger.record("rollout/first_localized_step", safe_mean(first))
        logger.record("rollout/episodes", self.episodes)


class MultiAgentMixin:
    """Team-aware pieces shared by MURPPO, IPPO, MAPPO and MAA2C (put first in the bases)."""

    n_agents: int

    def _agent_index(self) -> np.ndarray:
        return np.arange(self.n_envs) % self.n_agents

    def _setup_team_stats(self) -> None:
        self._team_stats = TeamEpisodeStats(self.n_agents, window=self._stats_window_size)

    @property
    def team_stats(self) -> TeamEpisodeStats:
        return self._team_stats

    def dump_logs(self, iteration: int = 0) -> None:
        self._team_stats.record(self.logger)
        super().dump_logs(iteration)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_team_stats"]

    def export_uav_policies(self, folder: str | pathlib.Path) -> list[pathlib.Path]:
        """One TorchScript file per UAV, ``obs (9,) → (move, scan)``, plus ``manifest.json``."""
        from sb3_murppo.common.export import export_uav_policies

        return export_uav_policies(self.policy, folder, self.n_agents,
                                   metadata={"algorithm": type(self).__name__})

    def set_env(self, env, force_reset: bool = True) -> None:
        if getattr(env, "n_agents", self.n_agents) != self.n_agents:
            raise ValueError(f"this {type(self).__name__} model is for a team of n_uavs={self.n_agents} UAVs; "
                             f"the env has n_uavs={env.n_agents}")
        super().set_env(env, force_reset=force_reset)

    @classmethod
    def load(cls, path: str | pathlib.Path | io.BufferedIOBase, env: VecEnv | None = None, **kwargs: Any):
        """SB3's ``load`` with clear errors for a missing or corrupt file and a team/observation mismatch."""
        if isinstance(path, (str, pathlib.Path)):
            candidate = pathlib.Path(path)
            if not candidate.exists() and candidate.with_suffix(".zip").exists():
                candidate = candidate.with_suffix(".zip")
            if not candidate.exists():
                raise FileNotFoundError(f"no {cls.__name__} model file at {path}")
            path = candidate
        try:
            data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
        except (ValueError, zipfile.BadZipFile, EOFError, KeyError, RuntimeError) as error:
            raise ValueError(f"{path} is not a readable {cls.__name__} model file (corrupt or not an SB3 "
                             f"zip): {error}") from error
        if data is None or "n_agents" not in data:
            raise ValueError(f"{path} is not a {cls.__name__} model file of this plugin (no n_agents saved)")
        if env is not None:
            env_agents = getattr(env, "n_agents", data["n_agents"])
            if env_agents != data["n_agents"]:
                raise ValueError(f"{path} holds a model for a team of n_uavs={data['n_agents']} UAVs; "
                                 f"the env has n_uavs={env_agents}")
            saved, given = data["observation_space"].shape, env.observation_space.shape
            if saved != given:
                raise ValueError(f"{path} holds a model for observations of shape {saved}; the env's observations "
                                 f"have shape {given}")
        if isinstance(path, io.BufferedIOBase):
            path.seek(0)
        try:
            return super().load(path, env=env, **kwargs)
        except (zipfile.BadZipFile, EOFError, RuntimeError) as error:
            raise ValueError(f"{path} is not a readable {cls.__name__} model file (corrupt): {error}") from error
