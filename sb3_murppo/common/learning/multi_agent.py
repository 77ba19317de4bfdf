"""What every algorithm of the plugin shares while it trains: team size, learning-rate groups, the rollout loop.

Slots of the vector env are ``copy * m + agent`` (``envs.make_vec_env``). Argument checks live in
``validation``, the team metrics in ``episode_stats``, saving and loading in ``sb3_murppo.common.model_files``.
"""

from __future__ import annotations

import contextlib
import copy
import gc
import sys
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import obs_as_tensor, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv

from envs.config import first_line
from envs.contract import band_hold_of
from envs.rewards import key_area_centres
from sb3_murppo.common.learning.episode_stats import TeamEpisodeStats
from sb3_murppo.common.learning.validation import as_schedule, check_policy_arguments, check_positive_int, infer_n_uavs
from sb3_murppo.common.model_files.model_file import ModelFilesMixin


@contextlib.contextmanager
def objects_before_frozen():
    """``gc.freeze()`` for the block, ``gc.unfreeze()`` after it: the objects that exist when it starts (torch's,
    SB3's, the caller's) are left out of the collector's full passes until it ends.

    A training step makes many short-lived objects (an info dict per slot per step, a full one per slot at
    every episode end), so the collector runs often, and each full pass walks every object of the process:
    at 256 copies of the world the full passes cost about as much as the world's steps (docs/benchmarks.md).
    Objects made inside the block are collected as usual. Nothing happens where the caller froze objects
    already or turned the collector off: their choice stands.
    """
    if gc.get_freeze_count() or not gc.isenabled():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def available_memory_bytes() -> int | None:
    """The memory the kernel can give this process without swapping (Linux's ``MemAvailable``), or None where
    ``/proc/meminfo`` cannot tell. (The standard library has no portable call for it; psutil is not a
    dependency for one number.)"""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024  # the file counts kB
    except (OSError, ValueError, IndexError):
        return None
    return None


def array_bytes(holder: object) -> int:
    """The bytes of the numpy arrays an object holds as attributes (a rollout buffer's fields)."""
    return sum(value.nbytes for value in vars(holder).values() if isinstance(value, np.ndarray))


class NonFiniteTrainingError(RuntimeError):
    """An update produced a parameter that is not finite; the model holds the parameters from before it."""


class MultiAgentMixin(ModelFilesMixin):
    """Team-aware pieces shared by MURPPO, IPPO, MAPPO and MAA2C (put first in the bases).

    The rollout loop is SB3's ``collect_rollouts`` with three hooks: ``_rollout_step``
    (how actions are chosen and what the buffer stores), a batched truncation bootstrap
    (the policies evaluate whole teams, never one slot alone) and ``_on_episodes_finished``.
    Learning rates: the policy's optimizer has an ``actor`` and a ``critic`` param group,
    set from ``lr_schedule`` and ``critic_lr_schedule``; schedule progress is clamped at 0.
    """

    n_uavs: int
    critic_learning_rate: float | str | Schedule | None = None
    observation_kwargs: dict[str, Any] | None = None
    training_scenario: str | None = None  # the preset of the env it last trained on (saved: enjoy.py --model)

    def _resolve_team_size(self) -> None:
        """m from the env (or the saved value), passed to the policy; raises if neither is known.

        Also records the algorithm's name, the env options that shape the observation (``scan_memory``) and
        the env's scenario, all saved with the model: ``sb3_murppo.evaluation.protocol`` and ``enjoy.py`` read
        them to build a matching env."""
        self.algorithm = type(self).__name__.lower()
        config = getattr(self.env, "config", None)
        if config is not None:
            self.observation_kwargs = config.observation_kwargs()
            self.training_scenario = config.scenario
        if self.env is not None:
            self.n_uavs = infer_n_uavs(self.env, self.n_uavs)
        if self.n_uavs is None:
            raise ValueError(f"{type(self).__name__} needs an env or n_uavs to build its networks")
        self.policy_kwargs["n_uavs"] = self.n_uavs

    def _resolve_move_frame(self) -> None:
        """``relative_move`` (docs/model.md §9.5): the key-area centres and map size from the env's config,
        unless given or saved with the model."""
        if not self.policy_kwargs.get("relative_move") or "key_area_centres" in self.policy_kwargs:
            return
        config = getattr(self.env, "config", None)
        if config is None:
            raise ValueError("policy_kwargs relative_move=True needs key_area_centres and map_size, or the per-agent "
                             "vec env of envs.make_vec_env (it has a config) to read them from")
        self.policy_kwargs["key_area_centres"] = key_area_centres(config.key_areas)
        self.policy_kwargs.setdefault("map_size", (float(config.map_width), float(config.map_height)))

    def _get_policy_from_name(self, policy_name: str) -> type[BasePolicy]:
        """SB3's lookup of a policy by name, an unknown name refused naming the algorithm's names."""
        if policy_name not in self.policy_aliases:
            raise ValueError(f"policy={policy_name!r} is unknown for {type(self).__name__}: allowed are "
                             f"{sorted(self.policy_aliases)} or a policy class")
        return self.policy_aliases[policy_name]

    def _setup_model(self) -> None:
        """The algorithm's set-up, with a rollout buffer too large for this machine's memory refused by the fields
        that size it (:meth:`_buffer_fitting_memory`)."""
        if not (isinstance(self.policy_class, type) and issubclass(self.policy_class, BasePolicy)):
            raise ValueError(f"policy={self.policy_class!r} is invalid: one of {sorted(self.policy_aliases)} or a "
                             "policy class")
        check_policy_arguments(self.policy_class, self.policy_kwargs)
        with self._buffer_fitting_memory():
            super()._setup_model()

    @contextlib.contextmanager
    def _buffer_fitting_memory(self):
        """A rollout buffer's allocation inside, refused by the fields that size it where it does not fit in
        memory: numpy's ``MemoryError`` names only an array's shape, and where the system hands out memory on
        first touch (Linux's overcommit) an allocation larger than the machine's memory succeeds and the process
        is killed later, as the rollout fills the buffer. So the buffer's arrays are also weighed against the
        memory available (:func:`available_memory_bytes`) before any step is taken."""
        allowed = "allowed is a smaller n_steps or fewer copies (n_envs)"
        try:
            yield
        except MemoryError as error:
            raise ValueError(f"n_steps={self.n_steps} is invalid with {self.n_envs} slots: the rollout buffer does not "
                             f"fit in memory ({first_line(error)}); {allowed}") from None
        buffer = getattr(self, "rollout_buffer", None)
        needed, available = (array_bytes(buffer) if buffer is not None else 0), available_memory_bytes()
        if available is not None and needed > available:
            self.rollout_buffer = None  # let the lazily allocated arrays go before the error travels up
            raise ValueError(f"n_steps={self.n_steps} is invalid with {self.n_envs} slots: the rollout buffer needs "
                             f"{needed / 2**30:.1f} GiB, more than the {available / 2**30:.1f} GiB of memory this "
                             f"machine has available; {allowed}")

    def learn(self, total_timesteps: int, *args, **kwargs):
        """SB3's ``learn``, with ``total_timesteps`` checked first (SB3 takes a negative one silently), and the
        objects that exist before it out of the garbage collector's full passes while it runs
        (:func:`objects_before_frozen`)."""
        check_positive_int(total_timesteps, "total_timesteps")
        with objects_before_frozen():
            return super().learn(total_timesteps, *args, **kwargs)

    def _resolve_band_hold(self) -> None:
        """The detection hold with several emitters (docs/model.md §11): ``band_hold`` from the env's config,
        unless given or saved with the model; nothing with one emitter."""
        config = getattr(self.env, "config", None)
        if "band_hold" in self.policy_kwargs or config is None:
            return
        band_hold = band_hold_of(config)
        if band_hold is not None:
            self.policy_kwargs["band_hold"] = band_hold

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
        truncated = [i for i in np.flatnonzero(dones).tolist()
                     if infos[i].get("TimeLimit.truncated", False) and infos[i].get("terminal_observation") is not None]
        if not truncated:
            return
        terminal = np.array(self._last_obs, copy=True)
        for i in truncated:
            terminal[i] = infos[i]["terminal_observation"]
        with th.no_grad():
            values = self.policy.predict_values(obs_as_tensor(terminal, self.device)).cpu().numpy().ravel()
        rewards[truncated] += self.gamma * values[truncated]

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """SB3's episode and success buffers, read from the slots whose episode ended: SB3's ``Monitor`` and
        ``VecMonitor`` write ``episode`` there only, and SB3 keeps ``is_success`` only there. SB3's own loop
        calls ``info.get`` twice for every slot of every step (1,536 calls a step at 256 copies of 3 UAVs)."""
        if dones is None:
            super()._update_info_buffer(infos, dones)
            return
        for index in np.flatnonzero(dones).tolist():
            info = infos[index]
            episode, success = info.get("episode"), info.get("is_success")
            if episode is not None:
                self.ep_info_buffer.extend([episode])
            if success is not None:
                self.ep_success_buffer.append(success)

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

    def _update(self) -> None:
        raise NotImplementedError  # each algorithm's update (SB3's train)

    def train(self) -> None:
        """The algorithm's update (:meth:`_update`), guarded: where it leaves a parameter that is not finite
        (a NaN or infinite loss or gradient), the parameters, the optimizer state and the value statistics
        from before it are restored and :class:`NonFiniteTrainingError` is raised, so training stops with
        the last good model."""
        policy_state = {name: tensor.clone() for name, tensor in self.policy.state_dict().items()}
        optimizer_state = copy.deepcopy(self.policy.optimizer.state_dict())
        return_rms = copy.deepcopy(getattr(self, "return_rms", None))
        self._update()
        broken = [name for name, parameter in self.policy.named_parameters() if not th.isfinite(parameter).all()]
        if broken:
            self.policy.load_state_dict(policy_state)
            self.policy.optimizer.load_state_dict(optimizer_state)
            if return_rms is not None:
                self.return_rms = return_rms
            raise NonFiniteTrainingError(
                f"update {self._n_updates} at {self.num_timesteps} timesteps left non-finite parameters "
                f"({', '.join(broken[:3])}{', ...' if len(broken) > 3 else ''}): training stopped, the parameters "
                "from before that update are kept (check the env's rewards and the learning rates)")

    def _setup_learn(self, *args: Any, **kwargs: Any):
        """SB3's set-up, without the empty ``tempdir/SB3-<time>`` folder its logger makes on every run that
        writes no log files: the same stdout-or-nothing logger, with no folder."""
        if not self._custom_logger and self.tensorboard_log is None:
            formats = [HumanOutputFormat(sys.stdout)] if self.verbose >= 1 else []
            self.set_logger(Logger(folder=None, output_formats=formats))
        return super()._setup_learn(*args, **kwargs)

    def _agent_index(self) -> np.ndarray:
        return np.arange(self.n_envs) % self.n_uavs

    def _setup_team_stats(self) -> None:
        self._team_stats = TeamEpisodeStats(self.n_uavs, window=self._stats_window_size)

    @property
    def team_stats(self) -> TeamEpisodeStats:
        return self._team_stats

    def dump_logs(self, iteration: int = 0) -> None:
        self._team_stats.record(self.logger)
        super().dump_logs(iteration)
