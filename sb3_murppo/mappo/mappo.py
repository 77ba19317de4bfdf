"""MAPPO baseline (Yu et al., "The Surprising Effectiveness of PPO in Cooperative Multi-Agent Games", 2022).

Paper: https://arxiv.org/abs/2103.01955; reference implementation: github.com/marlbenchmark/on-policy.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_murppo.common.centralized.algorithm import CentralizedCriticMixin
from sb3_murppo.common.centralized.batches import per_agent_mean, team_minibatches
from sb3_murppo.common.centralized.policies import SharedActorCentralCriticPolicy
from sb3_murppo.common.learning import validation
from sb3_murppo.common.learning.losses import clipped_surrogate


class MAPPO(CentralizedCriticMixin, PPO):
    """Multi-Agent PPO: shared actor, centralized critic on ``state()``, GAE, value normalization.

    The standard clipped PPO loss with one joint ratio; MultiDiscrete log-probabilities are
    summed over the two branches (SB3's ``MultiCategoricalDistribution``). Minibatches are
    sets of whole team-steps so the critic sees each team's global state.

    :param policy: ``"MlpPolicy"`` (= :class:`SharedActorCentralCriticPolicy`).
    :param env: a per-agent vec env (``envs.make_vec_env``).
    :param learning_rate: actor learning rate (reference implementation: 5e-4).
    :param critic_learning_rate: critic learning rate (reference: 5e-4); None = the actor's.
    :param n_steps: steps per slot per rollout.
    :param batch_size: team-steps per minibatch (each has m slots).
    :param n_epochs: passes per update (reference: 15 for SMAC; 10 here).
    :param gamma: discount (0.9, the task's γ of Table 3, the same for every algorithm).
    :param gae_lambda: GAE λ (0.95).
    :param clip_range: PPO clip ε (0.2).
    :param ent_coef: entropy coefficient (0.01).
    :param vf_coef: value coefficient (1.0).
    :param max_grad_norm: gradient-norm clip (10, as the reference).
    :param value_normalization: standardize value targets by running statistics.
    :param agent_id_input: append a one-hot agent id to the shared actor's input.
    :param n_uavs: m; None = read from ``env.n_uavs``.
    The remaining parameters are SB3's ``PPO``'s.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": SharedActorCentralCriticPolicy}

    def __init__(self, policy: str | type[SharedActorCentralCriticPolicy], env: GymEnv | str | None,
                 learning_rate: float | Schedule = 5e-4, critic_learning_rate: float | Schedule | None = 5e-4,
                 n_steps: int = 100, batch_size: int = 100, n_epochs: int = 10, gamma: float = 0.9,
                 gae_lambda: float = 0.95, clip_range: float | Schedule = 0.2, ent_coef: float = 0.01,
                 vf_coef: float = 1.0, max_grad_norm: float = 10.0, value_normalization: bool = True,
                 agent_id_input: bool = False, n_uavs: int | None = None, normalize_advantage: bool = True,
                 stats_window_size: int = 100, tensorboard_log: str | None = None,
                 policy_kwargs: dict[str, Any] | None = None, verbose: int = 0, seed: int | None = None,
                 device: th.device | str = "auto", _init_setup_model: bool = True):
        validation.check_flags(value_normalization=value_normalization, agent_id_input=agent_id_input,
                               normalize_advantage=normalize_advantage)
        validation.check_batch_size(batch_size, normalize_advantage, "team-steps per minibatch")
        validation.check_sb3_arguments(policy_kwargs, stats_window_size)
        validation.check_positive_int(n_steps, "n_steps")
        validation.check_positive_int(n_epochs, "n_epochs")
        validation.check_hyperparameters(
            learning_rate=learning_rate, critic_learning_rate=critic_learning_rate, gamma=gamma, gae_lambda=gae_lambda,
            ent_coef=ent_coef, vf_coef=vf_coef, max_grad_norm=max_grad_norm, clip_range=clip_range)
        self._init_team(env, n_uavs, critic_learning_rate, value_normalization, agent_id_input)
        super().__init__(policy, env, learning_rate=validation.as_schedule(learning_rate, "learning_rate")
                         if isinstance(learning_rate, str) else learning_rate, n_steps=n_steps,
                         batch_size=batch_size, n_epochs=n_epochs, gamma=gamma, gae_lambda=gae_lambda,
                         clip_range=clip_range, normalize_advantage=normalize_advantage, ent_coef=ent_coef,
                         vf_coef=vf_coef, max_grad_norm=max_grad_norm, stats_window_size=stats_window_size,
                         tensorboard_log=tensorboard_log, policy_kwargs=dict(policy_kwargs or {}), verbose=verbose,
                         seed=seed, device=device, _init_setup_model=False)
        if _init_setup_model:
            self._setup_model()

    def _update(self) -> None:
        """PPO's update skeleton over shuffled minibatches of whole team-steps."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        self._update_value_normalizer()
        clip_range = self.clip_range(self._current_progress_remaining)
        logs: dict[str, list[th.Tensor]] = {}
        m = self.n_uavs
        for _ in range(self.n_epochs):
            for batch in team_minibatches(self.rollout_buffer, m, self.batch_size, self._minibatch_rng):
                values, log_prob, entropy = self.policy.evaluate_actions(batch.observations, batch.actions)
                values = values.flatten()
                advantages = batch.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                log_ratio = log_prob - batch.old_log_prob  # joint: log π(a_move) + log π(a_scan)
                ratio = th.exp(log_ratio)
                policy_loss = -clipped_surrogate(ratio, advantages, clip_range).mean()
                entropy_loss = -entropy.mean()
                value_loss = 0.5 * (self._value_targets(batch.returns) - values).pow(2).mean()
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                self._gradient_step(loss)
                with th.no_grad():
                    approx_kl = per_agent_mean((th.exp(log_ratio) - 1) - log_ratio, m)
                    clip_fraction = ((ratio - 1).abs() > clip_range).float().mean()
                for name, value in (("loss", loss), ("policy_loss", policy_loss), ("entropy_loss", entropy_loss),
                                    ("value_loss", value_loss), ("approx_kl", approx_kl),
                                    ("clip_fraction", clip_fraction)):
                    logs.setdefault(name, []).append(value.detach())
            self._n_updates += 1
        self._record_common(logs)
        self.logger.record("train/clip_fraction", float(th.stack(logs["clip_fraction"]).mean()))
        self.logger.record("train/clip_range", clip_range)

