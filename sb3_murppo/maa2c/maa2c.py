"""MAA2C baseline: multi-agent advantage actor-critic with a shared actor and a centralized critic.

The A2C counterpart of MAPPO as benchmarked by Papoudakis et al., "Benchmarking
Multi-Agent Deep Reinforcement Learning Algorithms in Cooperative Tasks" (NeurIPS 2021
Datasets and Benchmarks), https://arxiv.org/abs/2006.07869: n-step returns, entropy bonus,
one gradient step per rollout, on SB3's ``A2C`` loop.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_murppo.common.centralized.algorithm import CentralizedCriticMixin
from sb3_murppo.common.centralized.batches import per_agent_mean, team_minibatches
from sb3_murppo.common.centralized.policies import SharedActorCentralCriticPolicy
from sb3_murppo.common.learning import validation


class MAA2C(CentralizedCriticMixin, A2C):
    """Multi-agent A2C: shared actor, centralized critic on ``state()``, n-step returns.

    ``gae_lambda = 1`` over ``n_steps`` gives the n-step return bootstrapped from the critic
    (SB3's A2C). ``train/approx_kl/uav_i`` is the KL between the policy before and after the
    update on the rollout, per UAV, so Figure 8 can be drawn for every algorithm.

    :param policy: ``"MlpPolicy"`` (= :class:`SharedActorCentralCriticPolicy`).
    :param env: a per-agent vec env (``envs.make_vec_env``).
    :param learning_rate: actor learning rate (5e-4).
    :param critic_learning_rate: critic learning rate (5e-4); None = the actor's.
    :param n_steps: n of the n-step return (5).
    :param gamma: discount (0.9, the task's γ of Table 3).
    :param gae_lambda: 1.0 = n-step returns.
    :param ent_coef: entropy coefficient (0.01).
    :param vf_coef: value coefficient (0.5).
    :param max_grad_norm: gradient-norm clip (10).
    :param use_rms_prop: RMSprop (SB3's A2C default) or Adam.
    :param value_normalization: standardize value targets by running statistics (off by default).
    :param agent_id_input: append a one-hot agent id to the shared actor's input.
    :param n_uavs: m; None = read from ``env.n_uavs``.
    The remaining parameters are SB3's ``A2C``'s.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": SharedActorCentralCriticPolicy}

    def __init__(self, policy: str | type[SharedActorCentralCriticPolicy], env: GymEnv | str | None,
                 learning_rate: float | Schedule = 5e-4, critic_learning_rate: float | Schedule | None = 5e-4,
                 n_steps: int = 5, gamma: float = 0.9, gae_lambda: float = 1.0, ent_coef: float = 0.01,
                 vf_coef: float = 0.5, max_grad_norm: float = 10.0, rms_prop_eps: float = 1e-5,
                 use_rms_prop: bool = True, normalize_advantage: bool = False, value_normalization: bool = False,
                 agent_id_input: bool = False, n_uavs: int | None = None, stats_window_size: int = 100,
                 tensorboard_log: str | None = None, policy_kwargs: dict[str, Any] | None = None,
                 verbose: int = 0, seed: int | None = None, device: th.device | str = "auto",
                 _init_setup_model: bool = True):
        validation.check_positive_int(n_steps, "n_steps")
        validation.check_hyperparameters(
            learning_rate=learning_rate, critic_learning_rate=critic_learning_rate, gamma=gamma, gae_lambda=gae_lambda,
            ent_coef=ent_coef, vf_coef=vf_coef, max_grad_norm=max_grad_norm, rms_prop_eps=rms_prop_eps)
        validation.check_flags(use_rms_prop=use_rms_prop, normalize_advantage=normalize_advantage,
                               value_normalization=value_normalization, agent_id_input=agent_id_input)
        validation.check_sb3_arguments(policy_kwargs, stats_window_size)
        self._init_team(env, n_uavs, critic_learning_rate, value_normalization, agent_id_input)
        super().__init__(policy, env, learning_rate=validation.as_schedule(learning_rate, "learning_rate")
                         if isinstance(learning_rate, str) else learning_rate, n_steps=n_steps, gamma=gamma,
                         gae_lambda=gae_lambda, ent_coef=ent_coef, vf_coef=vf_coef, max_grad_norm=max_grad_norm,
                         rms_prop_eps=rms_prop_eps, use_rms_prop=use_rms_prop,
                         normalize_advantage=normalize_advantage, stats_window_size=stats_window_size,
                         tensorboard_log=tensorboard_log, policy_kwargs=dict(policy_kwargs or {}), verbose=verbose,
                         seed=seed, device=device, _init_setup_model=False)
        if _init_setup_model:
            self._setup_model()

    def _update(self) -> None:
        """A2C's single gradient step over the whole rollout, rows grouped by team-step."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        self._update_value_normalizer()
        logs: dict[str, list[th.Tensor]] = {}
        for batch in team_minibatches(self.rollout_buffer, self.n_uavs, None, None):
            values, log_prob, entropy = self.policy.evaluate_actions(batch.observations, batch.actions)
            values = values.flatten()
            advantages = batch.advantages
            if self.normalize_advantage:
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
            policy_loss = -(advantages * log_prob).mean()  # policy gradient with the n-step advantage
            value_loss = 0.5 * (self._value_targets(batch.returns) - values).pow(2).mean()
            entropy_loss = -entropy.mean()
            loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
            self._gradient_step(loss)
            with th.no_grad():  # KL(π_before ‖ π_after) on the rollout, per UAV (Figure 8)
                new_log_prob = self.policy.get_distribution(batch.observations).log_prob(batch.actions)
                log_ratio = new_log_prob - log_prob.detach()
                approx_kl = per_agent_mean((th.exp(log_ratio) - 1) - log_ratio, self.n_uavs)
            for name, value in (("loss", loss), ("policy_loss", policy_loss), ("entropy_loss", entropy_loss),
                                ("value_loss", value_loss), ("approx_kl", approx_kl)):
                logs.setdefault(name, []).append(value.detach())
        self._n_updates += 1
        self._record_common(logs)
