"""What every algorithm of the plugin shares: team layout, team metrics, load checks, export.

Slots of the vector env are ``copy * m + agent`` (``envs.make_vec_env``). The team
metrics answer the paper's figures: per-UAV episode reward (Figure 6), localization
rate (Figure 7), plus the localization error and first localized step (docs/model.md §4).
"""

from __future__ import annotations

import io
import math
import pathlib
import sys
import zipfile
from collections import deque
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import FloatSchedule, obs_as_tensor, safe_mean, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv

from sb3_murppo.common.files import atomic_write


def as_schedule(value: float | Schedule, name: str) -> Schedule:
    """A number >= 0 or a callable of the remaining progress, as an SB3 schedule.

    rl-zoo3 style strings (``lin_<x>``) are read where YAML is read, by the rl-zoo integration
    (:meth:`sb3_murppo.zoo.TeamExperimentManager._preprocess_schedules`), not by the algorithms.
    """
    if callable(value):
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
        raise ValueError(f"{name}={value!r} is invalid: a number >= 0 or a schedule (a callable of the remaining "
                         "progress, e.g. stable_baselines3.common.utils.LinearSchedule; 'lin_<x>' strings are "
                         "for rl-zoo3 YAML files)")
    return FloatSchedule(float(value))


def check_positive_int(value: Any, name: str) -> None:
    """``name`` must be an integer >= 1 (a bool is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}={value!r} is invalid: an integer >= 1")


def check_clip_range(value: Any, name: str = "clip_range") -> None:
    """A PPO clip range: a number > 0 or a schedule."""
    if not callable(value) and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0):
        raise ValueError(f"{name}={value!r} is invalid: a number > 0 or a schedule")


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
    """Team-aware pieces shared by MURPPO, IPPO, MAPPO and MAA2C (put first in the bases).

    The rollout loop is SB3's ``collect_rollouts`` with three hooks: ``_rollout_step``
    (how actions are chosen and what the buffer stores), a batched truncation bootstrap
    (the policies evaluate whole teams, never one slot alone) and ``_on_episodes_finished``.
    Learning rates: the policy's optimizer has an ``actor`` and a ``critic`` param group,
    set from ``lr_schedule`` and ``critic_lr_schedule``; schedule progress is clamped at 0.
    """

    n_agents: int
    critic_learning_rate: float | str | Schedule | None = None

    def _resolve_team_size(self) -> None:
        """m from the env (or the saved value), passed to the policy; raises if neither is known.

        Also records the algorithm's name, saved with the model (``sb3_murppo.protocol`` reads it)."""
        self.algorithm = type(self).__name__.lower()
        if self.env is not None:
            self.n_agents = infer_n_agents(self.env, self.n_agents)
        if self.n_agents is None:
            raise ValueError(f"{type(self).__name__} needs an env or n_agents to build its networks")
        self.policy_kwargs["n_agents"] = self.n_agents

    def _minibatch_seed(self) -> int:
        """Seed of the minibatch order: the run seed, or fresh entropy when unseeded."""
        return self.seed if self.seed is not None else int(np.random.SeedSequence().entropy % (2**32))

    # ------------------------------------------------------------ schedules
    def _setup_critic_schedule(self) -> None:
        self.critic_lr_schedule = (self.lr_schedule if self.critic_learning_rate is None
                                   else as_schedule(self.critic_learning_rate, "critic_learning_rate"))

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        """Progress clamped at 0: rl-zoo's ``lin_`` schedules go negative past ``total_timesteps``."""
        super()._update_current_progress_remaining(num_timesteps, total_timesteps)
        self._current_progress_remaining = max(self._current_progress_remaining, 0.0)

    def _update_learning_rate(self, optimizers) -> None:
        """Actor group at α(progress), critic group at β(progress) (SB3 sets one rate for all groups)."""
        progress = self._current_progress_remaining
        actor_rate, critic_rate = self.lr_schedule(progress), self.critic_lr_schedule(progress)
        self.logger.record("train/learning_rate", actor_rate)
        self.logger.record("train/learning_rate_actor", actor_rate)
        self.logger.record("train/learning_rate_critic", critic_rate)
        for group in self.policy.optimizer.param_groups:
            group["lr"] = critic_rate if group.get("name") == "critic" else actor_rate
        if not isinstance(optimizers, list):
            optimizers = [optimizers]
        for optimizer in optimizers:
            if optimizer is not self.policy.optimizer:
                update_learning_rate(optimizer, actor_rate)

    # -------------------------------------------------------------- rollouts
    def _rollout_step(self, obs_tensor: th.Tensor) -> tuple[np.ndarray, th.Tensor, th.Tensor, dict[str, Any]]:
        """Actions (N, 2) to execute, V(s) (N,), joint log π(a|s) (N,), extra buffer ``add`` kwargs."""
        actions, values, log_probs = self.policy(obs_tensor)
        return actions.cpu().numpy(), values.flatten(), log_probs, {}

    def _on_episodes_finished(self, n_finished: int) -> None:
        """Called after a step on which ``n_finished`` team episodes ended."""

    def _bootstrap_truncation(self, rewards: np.ndarray, dones: np.ndarray, infos: list[dict]) -> None:
        """r += γ V(s_T) where the episode was truncated at T (SB3 issue #633), batched over slots."""
        truncated = [i for i, done in enumerate(dones)
                     if done and infos[i].get("TimeLimit.truncated", False) and
                     infos[i].get("terminal_observation") is not None]
        if not truncated:
            return
        terminal = np.array(self._last_obs, copy=True)
        for i in truncated:
            terminal[i] = infos[i]["terminal_observation"]
        with th.no_grad():
            values = self.policy.predict_values(obs_as_tensor(terminal, self.device)).cpu().numpy().ravel()
        rewards[truncated] += self.gamma * values[truncated]

    def collect_rollouts(self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer,
                         n_rollout_steps: int) -> bool:
        """SB3's rollout loop (``OnPolicyAlgorithm.collect_rollouts``) with the hooks above and team metrics."""
        assert self._last_obs is not None, "No previous observation was provided"
        self.policy.set_training_mode(False)
        n_steps = 0
        rollout_buffer.reset()
        callback.on_rollout_start()
        while n_steps < n_rollout_steps:
            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)
                actions, values, log_probs, extra = self._rollout_step(obs_tensor)
            new_obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            finished = self._team_stats.update(infos, dones, self.num_timesteps)
            if finished:
                self._on_episodes_finished(finished)
            n_steps += 1
            self._bootstrap_truncation(rewards, dones, infos)
            rollout_buffer.add(self._last_obs, actions, rewards, self._last_episode_starts, values, log_probs,
                               **extra)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with th.no_grad():
            values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _setup_learn(self, *args: Any, **kwargs: Any):
        """SB3's set-up, without the empty ``tempdir/SB3-<time>`` folder its logger makes on every run that
        writes no log files: the same stdout-or-nothing logger, with no folder."""
        if not self._custom_logger and self.tensorboard_log is None:
            formats = [HumanOutputFormat(sys.stdout)] if self.verbose >= 1 else []
            self.set_logger(Logger(folder=None, output_formats=formats))
        return super()._setup_learn(*args, **kwargs)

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
        return [*super()._excluded_save_params(), "_team_stats", "critic_lr_schedule"]

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, exclude=None, include=None) -> None:
        """SB3's ``save``, atomic for a path: written to a temporary file in the same folder, then moved
        over the target with ``os.replace``, so a failed save (a full disk) leaves the old file whole."""
        if not isinstance(path, (str, pathlib.Path)):
            return super().save(path, exclude=exclude, include=include)
        target = pathlib.Path(path)
        if target.suffix == "":
            target = target.with_suffix(".zip")  # SB3's own rule
        atomic_write(target, lambda partial: super(MultiAgentMixin, self).save(partial, exclude=exclude,
                                                                               include=include))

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
        saved_algorithm = data.get("algorithm")
        if saved_algorithm is not None and saved_algorithm != cls.__name__.lower():
            raise ValueError(f"{path} holds a {saved_algorithm.upper()} model; load it with "
                             f"{saved_algorithm.upper()}.load, not {cls.__name__}.load")
        saved_policy = data.get("policy_class")
        expected = cls.policy_aliases.get("MlpPolicy")
        if isinstance(saved_policy, type) and expected is not None and not issubclass(saved_policy, expected):
            saved = data.get("algorithm", saved_policy.__name__)
            raise ValueError(f"{path} holds a {saved} model ({saved_policy.__name__}); {cls.__name__}.load reads "
                             f"{expected.__name__} models: load it with the algorithm that saved it")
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
