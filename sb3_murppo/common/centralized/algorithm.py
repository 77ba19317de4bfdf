"""Set-up and logging shared by the centralized-critic baselines (MAPPO, MAA2C)."""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv

from sb3_murppo.common.centralized.policies import SharedActorCentralCriticPolicy
from sb3_murppo.common.learning.multi_agent import MultiAgentMixin
from sb3_murppo.common.learning.validation import infer_n_uavs


class CentralizedCriticMixin(MultiAgentMixin):
    """Set-up shared by the centralized-critic baselines (MAPPO, MAA2C)."""

    policy: SharedActorCentralCriticPolicy

    def _init_team(self, env, n_uavs: int | None, critic_learning_rate, value_normalization: bool,
                   agent_id_input: bool) -> None:
        """Constructor attributes both baselines set before SB3's constructor runs."""
        self.n_uavs = infer_n_uavs(env if isinstance(env, VecEnv) else None, n_uavs)
        self.critic_learning_rate = critic_learning_rate
        self.value_normalization = value_normalization
        self.agent_id_input = agent_id_input
        self.return_rms = None

    def _setup_model(self) -> None:
        self._setup_team_model()
        super()._setup_model()
        self._finish_team_setup()

    def _setup_team_model(self) -> None:
        self._resolve_team_size()
        self._resolve_move_frame()
        self.policy_kwargs.setdefault("value_normalization", self.value_normalization)
        self.policy_kwargs.setdefault("agent_id_input", self.agent_id_input)

    def _finish_team_setup(self) -> None:
        self._setup_critic_schedule()
        self._setup_team_stats()
        self._minibatch_rng = np.random.default_rng([self._minibatch_seed(), 1_000_003])
        if not hasattr(self, "return_rms") or self.return_rms is None:
            self.return_rms = RunningMeanStd(shape=())

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_minibatch_rng"]

    def _update_value_normalizer(self) -> None:
        """Running mean/std of the returns (MAPPO's ValueNorm), copied into the policy's buffers."""
        if not self.policy.value_normalization:
            return
        self.return_rms.update(self.rollout_buffer.returns.reshape(-1).astype(np.float64))
        with th.no_grad():
            self.policy.value_mean.fill_(float(self.return_rms.mean))
            self.policy.value_std.fill_(float(np.sqrt(self.return_rms.var + 1e-8)))

    def _value_targets(self, returns: th.Tensor) -> th.Tensor:
        if self.policy.value_normalization:
            return (returns - self.policy.value_mean) / self.policy.value_std
        return returns

    def _gradient_step(self, loss: th.Tensor) -> None:
        """One optimizer step on ``loss`` with the whole-network gradient-norm clip (SB3's PPO/A2C order)."""
        self.policy.optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()

    def _record_common(self, logs: dict[str, list[th.Tensor]]) -> None:
        means = {name: th.stack(values).mean(dim=0).cpu().numpy() for name, values in logs.items()}
        self.logger.record("train/entropy_loss", float(means["entropy_loss"]))
        self.logger.record("train/policy_gradient_loss", float(means["policy_loss"]))
        self.logger.record("train/value_loss", float(means["value_loss"]))
        self.logger.record("train/loss", float(means["loss"]))
        self.logger.record("train/approx_kl", float(means["approx_kl"].mean()))
        for agent in range(self.n_uavs):
            self.logger.record(f"train/approx_kl/uav_{agent}", float(means["approx_kl"][agent]))
        values = self.rollout_buffer.values.flatten()
        returns = self.rollout_buffer.returns.flatten()
        self.logger.record("train/explained_variance", float(explained_variance(values, returns)))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
