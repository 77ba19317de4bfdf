"""MURPPO: Multi-UAV Reconnaissance PPO (Chen et al., Drones 2025, 9(3), 216; docs/model.md §9).

Paper: https://doi.org/10.3390/drones9030216 (sections 5.1-5.2, Algorithms 1-2).
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv

from sb3_murppo.common.learning.buffers import AgentMajorSamples, DualBranchRolloutBuffer, check_sequence_length
from sb3_murppo.common.learning.imitation import WarmStart, behaviour_clone, collect_demonstrations
from sb3_murppo.common.learning.losses import clipped_surrogate, masked_agent_mean
from sb3_murppo.common.learning.multi_agent import MultiAgentMixin
from sb3_murppo.common.learning.validation import (
    as_schedule,
    check_batch_size,
    check_flags,
    check_hyperparameters,
    check_positive_int,
    check_sb3_arguments,
    infer_n_uavs,
)
from sb3_murppo.common.networks.per_uav import clip_grad_norm_per_agent
from sb3_murppo.murppo.policies import DualBranchPolicy, MlpGruPolicy, MlpPolicy, RecurrentDualBranchPolicy

SelfMURPPO = TypeVar("SelfMURPPO", bound="MURPPO")

# Which rollout samples the actor loss uses (docs/model.md §9.4): only those whose action the
# policy drew, or every executed action (the behaviour before the revision of docs/model.md §9.4).
ACTOR_SAMPLES = ("chosen", "executed")


class MURPPO(MultiAgentMixin, PPO):
    """Multi-UAV Reconnaissance Proximal Policy Optimization.

    Every UAV has its own dual-branch actor and critic (:class:`DualBranchPolicy`, no shared
    parameters) trained only on its own samples, in one SB3 loop over a per-agent vector
    env (slot = copy · m + agent, ``envs.make_vec_env``). Per UAV i (eqs. 17-30):

    * TD(0) advantage ``A = r + γ V(s') − V(s)`` (eq. 20; ``gae_lambda = 0``), normalized
      per UAV over the minibatch with the population std (eq. 22);
    * one clipped surrogate per branch with its own ratio, ``π_new(a_move|s)/π_old(a_move|s)``
      and ``π_new(a_scan|s)/π_old(a_scan|s)`` (eqs. 23-24), summed (eq. 25);
    * entropy ``H_move + H_scan`` (eq. 29) with coefficient 0.01, value loss ``½ δ²`` (eq. 17)
      with coefficient 1.0 (eq. 30);
    * actor learning rate α and critic learning rate β (Table 3), each on its own schedule;
    * ε-greedy on the executed action, ε from 1.0, ×0.99 per finished episode, floor 0.1
      (eq. 26), and the detection hold (a policy rule, see :mod:`.policies`).

    Minibatches are drawn per UAV (``batch_size`` samples of each UAV's own data), and the
    gradient norm is clipped per UAV. The per-UAV losses are summed before one backward
    pass: with disjoint parameters ``∂(Σ_j L_j)/∂θ_i = ∂L_i/∂θ_i``, so this is m separate
    updates done in one batched pass.

    :param policy: ``"MlpPolicy"`` (= :class:`DualBranchPolicy`), ``"MlpGruPolicy"`` (= its recurrent form
        :class:`RecurrentDualBranchPolicy`, docs/model.md §9.7) or a class.
    :param env: a per-agent vec env (``envs.make_vec_env``), or None to load later.
    :param learning_rate: actor learning rate α (Table 3: 1e-4); float, schedule or ``lin_<x>``.
    :param critic_learning_rate: critic learning rate β (Table 3: 5e-4); None = same as α
        (the "separate learning rates" ingredient switched off).
    :param n_steps: steps per slot per rollout (100 = one episode of T steps).
    :param batch_size: minibatch size per UAV (M of Algorithm 1).
    :param n_epochs: passes over the rollout per update (not given by the paper).
    :param gamma: discount γ (Table 3: 0.9).
    :param gae_lambda: 0 gives the paper's TD(0) advantage; other values give GAE(λ).
    :param clip_range: ε_clip (Table 3: 0.2); float or schedule.
    :param clip_range_vf: optional value clipping, as in SB3's PPO (None: off, the paper's).
    :param normalize_advantage: eq. (22) per UAV.
    :param ent_coef: entropy coefficient c2 (eq. 30: 0.01).
    :param vf_coef: value coefficient c1 (eq. 30: 1.0).
    :param max_grad_norm: gradient-norm clip, applied to each UAV separately.
    :param separate_clip: one clip term per branch (eqs. 23-25); False = one joint ratio (PPO).
    :param epsilon_greedy: use the ε-greedy exploration of eq. (26).
    :param exploration_initial_eps: ε at the start (Table 3: 1.0).
    :param exploration_final_eps: ε floor (Table 3: 0.1).
    :param exploration_decay: factor applied per finished episode (Table 3: 0.99).
    :param detection_hold: hover and keep the scan heading while detecting (docs/model.md §9).
    :param actor_samples: which samples the actor loss learns from (``docs/model.md`` §9.4).
        ``"chosen"`` (default): only the steps whose executed action the policy drew itself; steps
        the detection hold or an ε draw decided are left out of the policy and entropy terms (the
        critic still learns from every step). ``"executed"``: every step, with log π_old of the
        executed action, as before the revision of docs/model.md §9.4 (the actor then learns "hover" from the
        hold's actions); kept to reproduce those results.
    :param epsilon_breaks_hold: the ε draw of eq. (26) may also replace a held action (True, the
        paper's rule); False leaves a detecting UAV on its hold.
    :param warm_start: None (the paper: learn from scratch) or a dict of
        :class:`~sb3_murppo.common.learning.imitation.WarmStart` fields: before the first rollout, every UAV's
        actor is cloned from a reference policy and its critic fitted to that policy's returns
        (``docs/model.md`` §9.6).
    :param sequence_length: with the recurrent policy ``"MlpGruPolicy"`` (docs/model.md §9.7), the
        length L of the sequences the update replays the GRU over (truncated backpropagation through
        time); it must divide ``n_steps`` and ``batch_size``. Ignored for a feedforward actor.
    :param n_uavs: m; None = read from ``env.n_uavs``.
    :param stats_window_size: episodes averaged in the rollout logs.
    :param tensorboard_log: TensorBoard log folder (None: off).
    :param policy_kwargs: extra policy arguments (``net_arch``, ``activation_fn``, ...).
    :param verbose: 0 none, 1 info, 2 debug.
    :param seed: seed of torch, numpy, the env copies and the per-UAV minibatch order.
    :param device: torch device.
    :param _init_setup_model: build the networks now.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy, "MlpGruPolicy": MlpGruPolicy,
        "DualBranchPolicy": DualBranchPolicy, "RecurrentDualBranchPolicy": RecurrentDualBranchPolicy}
    rollout_buffer: DualBranchRolloutBuffer
    policy: DualBranchPolicy
    stackable_seeds: ClassVar[bool] = True  # independent networks per UAV (common/learning/stacked_seeds.py)

    def __init__(
        self,
        policy: str | type[DualBranchPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-4,
        critic_learning_rate: float | Schedule | None = 5e-4,
        n_steps: int = 100,
        batch_size: int = 100,
        n_epochs: int = 10,
        gamma: float = 0.9,
        gae_lambda: float = 0.0,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.01,
        vf_coef: float = 1.0,
        max_grad_norm: float = 0.5,
        separate_clip: bool = True,
        epsilon_greedy: bool = True,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.1,
        exploration_decay: float = 0.99,
        detection_hold: bool = True,
        actor_samples: str = "chosen",
        epsilon_breaks_hold: bool = True,
        warm_start: dict[str, Any] | None = None,
        sequence_length: int = 20,
        n_uavs: int | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if target_kl is not None:
            raise ValueError(f"target_kl={target_kl!r} is not supported: per-UAV early stopping would couple the "
                             "UAVs' updates; allowed is None")
        check_hyperparameters(exploration_initial_eps=exploration_initial_eps,
                              exploration_final_eps=exploration_final_eps, exploration_decay=exploration_decay)
        if not exploration_final_eps <= exploration_initial_eps:
            raise ValueError(f"exploration_initial_eps={exploration_initial_eps!r}, exploration_final_eps="
                             f"{exploration_final_eps!r} are invalid: need 0 <= final <= initial <= 1")
        check_flags(normalize_advantage=normalize_advantage, separate_clip=separate_clip,
                    epsilon_greedy=epsilon_greedy, detection_hold=detection_hold,
                    epsilon_breaks_hold=epsilon_breaks_hold)
        check_batch_size(batch_size, normalize_advantage, "samples per UAV")
        check_sb3_arguments(policy_kwargs, stats_window_size)
        if actor_samples not in ACTOR_SAMPLES:
            raise ValueError(f"actor_samples={actor_samples!r} is invalid: allowed are {ACTOR_SAMPLES}")
        check_positive_int(n_steps, "n_steps")
        check_positive_int(n_epochs, "n_epochs")
        check_positive_int(sequence_length, "sequence_length")
        check_hyperparameters(learning_rate=learning_rate, critic_learning_rate=critic_learning_rate, gamma=gamma,
                              gae_lambda=gae_lambda, ent_coef=ent_coef, vf_coef=vf_coef, max_grad_norm=max_grad_norm,
                              clip_range=clip_range, clip_range_vf=clip_range_vf)
        self.n_uavs = infer_n_uavs(env if isinstance(env, VecEnv) else None, n_uavs)
        policy_kwargs = dict(policy_kwargs or {})
        policy_kwargs.setdefault("detection_hold", detection_hold)
        self.detection_hold = policy_kwargs["detection_hold"]
        self.critic_learning_rate = critic_learning_rate
        self.separate_clip = separate_clip
        self.actor_samples = actor_samples
        self.warm_start = warm_start
        self.sequence_length = sequence_length
        self._warm_start = WarmStart.from_kwargs(warm_start)
        self.warm_start_metrics: dict[str, float] | None = None
        self.epsilon_breaks_hold = epsilon_breaks_hold
        self.epsilon_greedy = epsilon_greedy
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.exploration_decay = exploration_decay
        self.exploration_rate = exploration_initial_eps if epsilon_greedy else 0.0
        super().__init__(
            policy,
            env,
            learning_rate=as_schedule(learning_rate, "learning_rate") if isinstance(learning_rate, str)
            else learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            gamma=gamma,
            gae_lambda=gae_lambda,
            clip_range=clip_range,
            clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            rollout_buffer_class=DualBranchRolloutBuffer,
            target_kl=None,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup
    def _setup_model(self) -> None:
        self._resolve_team_size()
        self._resolve_move_frame()
        self._resolve_band_hold()
        if not isinstance(self.action_space, spaces.MultiDiscrete):
            raise ValueError(f"MURPPO needs a MultiDiscrete([9, 9]) action space, got {self.action_space}")
        self.rollout_buffer_kwargs = {"n_uavs": self.n_uavs}
        super()._setup_model()
        if self.policy.recurrent_actor:
            self._setup_recurrent_rollout()
        self._setup_critic_schedule()
        self._setup_team_stats()
        self._setup_minibatch_generators()

    def _setup_recurrent_rollout(self) -> None:
        """A recurrent actor (docs/model.md §9.7): checks, and a buffer that also keeps the GRU states."""
        check_sequence_length(self.sequence_length, self.n_steps, self.batch_size)
        if self._warm_start is not None:
            raise ValueError("warm_start is invalid with the recurrent policy (MlpGruPolicy): behaviour cloning "
                             "fits a feedforward actor; allowed is warm_start=None")
        self.rollout_buffer_kwargs["memory_size"] = self.policy.memory_size
        self.rollout_buffer = None  # the feedforward buffer let go before the recurrent one is allocated
        with self._buffer_fitting_memory():
            self.rollout_buffer = self.rollout_buffer_class(self.n_steps, self.observation_space, self.action_space,
                                                            device=self.device, gamma=self.gamma,
                                                            gae_lambda=self.gae_lambda, n_envs=self.n_envs,
                                                            **self.rollout_buffer_kwargs)
        self._rollout_memory: th.Tensor | None = None

    def _setup_minibatch_generators(self) -> None:
        """One generator per UAV: UAV i's minibatch order depends only on (seed, i)."""
        base = self._minibatch_seed()
        self._minibatch_rngs = [np.random.default_rng([base, agent]) for agent in range(self.n_uavs)]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_minibatch_rngs", "_rollout_memory"]

    # --------------------------------------------------------------- rollouts
    def _select_actions(self, observations: th.Tensor, memory: th.Tensor | None = None
                        ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """Executed actions, V(s), log π_old of the executed action per branch and the policy-chosen mask.

        Policy sample → detection hold (policy rule) → ε-greedy replacement (eq. 26). Shapes:
        actions (m, copies, 2), values (m, copies), log-probabilities (m, copies, 2), chosen
        (m, copies) bool: True where the executed action is the policy's own draw, False where
        the hold or an ε draw decided it (``docs/model.md`` §9.4).

        The policy's draw is :meth:`DualBranchPolicy.agent_actions`, the sampler ``predict`` uses too;
        ε-greedy draws from torch's generator as well. A recurrent actor reads ``memory`` (m, copies,
        memory_size), the GRU state before this step (default: :meth:`_memory_before_step`), and keeps
        its new state for the next step.
        """
        policy = self.policy
        obs = policy.to_agent_major(observations).float()
        if policy.recurrent_actor and memory is None:
            memory = self._memory_before_step()
        draws = self._uniforms((*obs.shape[:2], 2, 1))  # one per branch: the policy's inverse-CDF draws
        actions, log_probs, held, memory = policy.agent_actions(obs, memory=memory, uniform=draws)
        if policy.recurrent_actor:
            self._rollout_memory = memory
        chosen = ~held
        if self.epsilon_greedy and self.exploration_rate > 0:
            explore = self._uniforms(actions.shape[:-1]) < self.exploration_rate
            if not self.epsilon_breaks_hold:
                explore &= ~held
            n_moves, n_scans = (int(n) for n in policy.action_space.nvec)
            if n_moves == n_scans:  # the paper's 8 sectors: both branches in one draw
                uniform = self._random_integers(n_moves, actions.shape)
            else:
                uniform = th.stack([self._random_integers(n_moves, actions.shape[:-1]),
                                    self._random_integers(n_scans, actions.shape[:-1])], dim=-1)
            actions = th.where(explore.unsqueeze(-1), uniform, actions)
            chosen &= ~explore
        executed_log_probs = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
        return actions, policy.agent_values(obs), executed_log_probs, chosen

    def _uniforms(self, shape: tuple[int, ...]) -> th.Tensor:
        """U[0, 1) draws of an agent-major ``shape`` (m, copies, ...) for the rollout, from torch's generator
        (stacked seeds draw each seed's rows from its own, :mod:`sb3_murppo.common.learning.stacked_seeds`)."""
        return th.rand(shape, device=self.device)

    def _random_integers(self, high: int, shape: tuple[int, ...]) -> th.Tensor:
        """Integers in 0..high-1 of an agent-major ``shape``, from torch's generator (as :meth:`_uniforms`)."""
        return th.randint(0, high, shape, device=self.device)

    def _memory_before_step(self) -> th.Tensor:
        """A recurrent actor's GRU state for this rollout step (m, copies, memory_size): the last step's,
        zeroed in the slots whose episode starts now (docs/model.md §9.7)."""
        copies = self.n_envs // self.n_uavs
        memory = self._rollout_memory
        if memory is None or memory.shape[1] != copies:
            memory = self.policy.initial_memory(copies)
        starts = th.as_tensor(np.asarray(self._last_episode_starts, dtype=bool), device=self.device)
        self._rollout_memory = self.policy.restart_memory(memory, self.policy.to_agent_major(starts))
        return self._rollout_memory

    def _rollout_step(self, obs_tensor: th.Tensor):
        policy = self.policy
        memory = self._memory_before_step() if policy.recurrent_actor else None
        actions, values, log_prob_branches, chosen = self._select_actions(obs_tensor, memory)
        log_prob_branches = policy.to_slot_major(log_prob_branches)
        extra = {"log_prob_branches": log_prob_branches.cpu().numpy(),
                 "policy_chosen": policy.to_slot_major(chosen).cpu().numpy()}
        if memory is not None:  # the state this step started from: the update replays from it
            extra["actor_memory"] = policy.to_slot_major(memory).cpu().numpy()
        return (policy.to_slot_major(actions).cpu().numpy(), policy.to_slot_major(values),
                log_prob_branches.sum(dim=-1), extra)

    def _on_episodes_finished(self, n_finished: int) -> None:
        """ε ← max(ε_min, ε · decay) per finished episode (Table 3)."""
        if self.epsilon_greedy:
            self.exploration_rate = max(self.exploration_final_eps,
                                        self.exploration_rate * self.exploration_decay ** n_finished)

    def dump_logs(self, iteration: int = 0) -> None:
        self.logger.record("rollout/exploration_eps", self.exploration_rate)
        super().dump_logs(iteration)

    # ------------------------------------------------------------------- loss
    def loss_terms(self, batch: AgentMajorSamples, clip_range: float, clip_range_vf: float | None = None
                   ) -> dict[str, th.Tensor]:
        """Every named term of the MURPPO loss for one agent-major minibatch; each per UAV, shape (m,).

        ``loss = policy_loss + ent_coef * entropy_loss + vf_coef * value_loss`` (eq. 30, minimized).
        With ``actor_samples="chosen"`` the advantage normalization, the surrogates, the entropy
        and the actor diagnostics average over the policy-chosen samples only; the value loss
        always averages over every sample (``docs/model.md`` §9.4).
        """
        out = self.policy.evaluate_agent_actions(batch.observations, batch.actions, batch.actor_memory,
                                                 batch.episode_starts)
        # Without the hold and ε every sample is the policy's own: the plain mean is the same average.
        overridden = self.policy.detection_hold or self.epsilon_greedy
        actor_mask = batch.policy_chosen if self.actor_samples == "chosen" and overridden else None

        def actor_mean(x: th.Tensor) -> th.Tensor:
            return masked_agent_mean(x, actor_mask)

        advantages = batch.advantages
        if self.normalize_advantage and advantages.shape[1] > 1:
            # eq. (22): per UAV, population standard deviation, + 1e-8
            if actor_mask is None:
                mean = advantages.mean(dim=1, keepdim=True)
                std = advantages.std(dim=1, unbiased=False, keepdim=True)
            else:
                mean = actor_mean(advantages).unsqueeze(1)
                std = actor_mean((advantages - mean).pow(2)).sqrt().unsqueeze(1)
            advantages = (advantages - mean) / (std + 1e-8)
        log_ratio_move = out["log_prob_move"] - batch.old_log_prob_move
        log_ratio_scan = out["log_prob_scan"] - batch.old_log_prob_scan
        ratio_move, ratio_scan = th.exp(log_ratio_move), th.exp(log_ratio_scan)
        if self.separate_clip:
            # eqs. (23)-(24): one clipped surrogate per branch; eq. (25): their sum
            surrogate_move = clipped_surrogate(ratio_move, advantages, clip_range)
            surrogate_scan = clipped_surrogate(ratio_scan, advantages, clip_range)
            policy_loss_move = -actor_mean(surrogate_move)
            policy_loss_scan = -actor_mean(surrogate_scan)
            policy_loss = policy_loss_move + policy_loss_scan
        else:
            # standard PPO (eq. 19): one joint ratio π(a_move, a_scan|s) / π_old(a_move, a_scan|s)
            ratio = th.exp(log_ratio_move + log_ratio_scan)
            policy_loss = -actor_mean(clipped_surrogate(ratio, advantages, clip_range))
            policy_loss_move = policy_loss_scan = th.full_like(policy_loss, float("nan"))
        # eq. (29): H_move + H_scan; the loss term is its negative (a bonus)
        entropy_move, entropy_scan = actor_mean(out["entropy_move"]), actor_mean(out["entropy_scan"])
        entropy_loss = -(entropy_move + entropy_scan)
        values = out["values"]
        if clip_range_vf is not None:
            values = batch.old_values + th.clamp(values - batch.old_values, -clip_range_vf, clip_range_vf)
        # eq. (17): L(ω) = ½ δ², δ = (r + γ V(s')) − V(s), the TD target fixed at rollout time
        value_loss = 0.5 * (batch.returns - values).pow(2).mean(dim=1)
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        with th.no_grad():
            log_ratio = log_ratio_move + log_ratio_scan
            approx_kl = actor_mean((th.exp(log_ratio) - 1) - log_ratio)
            clip_fraction_move = actor_mean(((ratio_move - 1).abs() > clip_range).float())
            clip_fraction_scan = actor_mean(((ratio_scan - 1).abs() > clip_range).float())
            clip_fraction = actor_mean(((th.exp(log_ratio) - 1).abs() > clip_range).float())
            chosen_fraction = batch.policy_chosen.float().mean(dim=1)
        return {"loss": loss, "policy_loss": policy_loss, "policy_loss_move": policy_loss_move,
                "policy_loss_scan": policy_loss_scan, "entropy_loss": entropy_loss, "entropy_move": entropy_move,
                "entropy_scan": entropy_scan, "value_loss": value_loss, "approx_kl": approx_kl,
                "clip_fraction": clip_fraction, "clip_fraction_move": clip_fraction_move,
                "clip_fraction_scan": clip_fraction_scan, "policy_chosen_fraction": chosen_fraction}

    def _update(self) -> None:
        """PPO's update skeleton, per UAV (Algorithm 1)."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        clip_range_vf = None if self.clip_range_vf is None else self.clip_range_vf(self._current_progress_remaining)
        logs: dict[str, list[th.Tensor]] = {}
        parameters = list(self.policy.parameters())
        for _ in range(self.n_epochs):
            sequence_length = self.sequence_length if self.policy.recurrent_actor else None
            for batch in self.rollout_buffer.get_per_agent(self.batch_size, self._minibatch_rngs, sequence_length):
                terms = self.loss_terms(batch, clip_range, clip_range_vf)
                # Σ over UAVs of per-UAV losses: disjoint parameters, so each UAV gets its own gradient.
                self.policy.optimizer.zero_grad()
                terms["loss"].sum().backward()
                clip_grad_norm_per_agent(parameters, self.max_grad_norm)
                self.policy.optimizer.step()
                for name, value in terms.items():
                    logs.setdefault(name, []).append(value.detach())
            self._n_updates += 1
        means = self._per_uav_means(logs)
        values = self.rollout_buffer.values.flatten()
        returns = self.rollout_buffer.returns.flatten()
        self.logger.record("train/entropy_loss", float(means["entropy_loss"].mean()))
        self.logger.record("train/policy_gradient_loss", float(means["policy_loss"].mean()))
        self.logger.record("train/value_loss", float(means["value_loss"].mean()))
        self.logger.record("train/approx_kl", float(means["approx_kl"].mean()))
        self.logger.record("train/clip_fraction", float(means["clip_fraction"].mean()))
        self.logger.record("train/loss", float(means["loss"].mean()))
        self.logger.record("train/explained_variance", float(explained_variance(values, returns)))
        self.logger.record("train/policy_chosen_fraction", float(means["policy_chosen_fraction"].mean()))
        for branch in ("move", "scan"):
            self.logger.record(f"train/clip_fraction_{branch}", float(means[f"clip_fraction_{branch}"].mean()))
            self.logger.record(f"train/entropy_{branch}", float(means[f"entropy_{branch}"].mean()))
        for agent in range(self.n_uavs):
            self.logger.record(f"train/approx_kl/uav_{agent}", float(means["approx_kl"][agent]))
            self.logger.record(f"train/value_loss/uav_{agent}", float(means["value_loss"][agent]))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def _per_uav_means(self, logs: dict[str, list[th.Tensor]]) -> dict[str, np.ndarray]:
        """Each logged term's mean over the update's minibatches, per UAV: name → (m,)."""
        return {name: th.stack(values).mean(dim=0).cpu().numpy() for name, values in logs.items()}

    def run_warm_start(self) -> dict[str, float]:
        """Clone every UAV's actor from the ``warm_start`` teacher and fit its critic (docs/model.md §9.6)."""
        config = getattr(self.env, "config", None)
        if config is None:
            raise ValueError("warm_start needs the per-agent vec env of envs.make_vec_env (it has a config)")
        demonstrations = collect_demonstrations(config, self._warm_start.teacher, self._warm_start.episodes,
                                                self.gamma)
        self.warm_start_metrics = behaviour_clone(self.policy, demonstrations, self._warm_start, seed=self.seed)
        if self.verbose:
            print(f"Warm start from {self._warm_start.teacher}: {self.warm_start_metrics}")
        return self.warm_start_metrics

    def learn(self: SelfMURPPO, total_timesteps: int, callback=None, log_interval: int = 1,
              tb_log_name: str = "MURPPO", reset_num_timesteps: bool = True, progress_bar: bool = False
              ) -> SelfMURPPO:
        if self._warm_start is not None and self.warm_start_metrics is None and self.num_timesteps == 0:
            self.run_warm_start()
        return super().learn(total_timesteps=total_timesteps, callback=callback, log_interval=log_interval,
                             tb_log_name=tb_log_name, reset_num_timesteps=reset_num_timesteps,
                             progress_bar=progress_bar)
