"""Training-time team evaluation, the rl-zoo ``EvalCallback`` of this plugin.

SB3's ``EvalCallback`` scores one slot at a time by episode return; a team is scored by
its localization rate (docs/model.md §4, the paper's Figure 7), and ``best_model.zip`` is the model
with the best evaluation localization rate (ties broken by team reward).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from envs.radiation_search import RadiationSearchEnv
from sb3_murppo.evaluation.episodes import EVALUATION_SEED, evaluate_team, model_policy


class TeamEvalCallback(BaseCallback):
    """Every ``eval_freq`` vec-env steps, evaluate the team greedily on ``n_eval_episodes``.

    :param eval_env: a :class:`RadiationSearchEnv` (one copy) to evaluate on.
    :param eval_freq: vec-env steps (calls) between evaluations; each call is n_envs × m timesteps.
    :param n_eval_episodes: episodes per evaluation (seeds ``eval_seed + k``: the same each time).
    :param best_model_save_path: folder for ``best_model.zip`` (None: do not save).
    :param log_path: folder for ``evaluations.npz`` (None: do not write).
    :param deterministic: greedy actions.
    """

    def __init__(self, eval_env: RadiationSearchEnv, eval_freq: int, n_eval_episodes: int = 5,
                 best_model_save_path: str | None = None, log_path: str | None = None, deterministic: bool = True,
                 eval_seed: int = EVALUATION_SEED, verbose: int = 1):
        super().__init__(verbose)
        if eval_freq < 1:
            raise ValueError(f"eval_freq={eval_freq!r} is invalid: an integer >= 1 (vec-env steps)")
        self.eval_env, self.eval_freq, self.n_eval_episodes = eval_env, eval_freq, n_eval_episodes
        self.best_model_save_path, self.log_path = best_model_save_path, log_path
        self.deterministic, self.eval_seed = deterministic, eval_seed
        self.best_score = (-np.inf, -np.inf)
        self.last_metrics: dict[str, Any] | None = None
        self.last_mean_reward = -np.inf
        self.timesteps: list[int] = []
        self.results: list[list[float]] = []
        self.localization_rates: list[float] = []

    def evaluate(self) -> dict[str, Any]:
        metrics = evaluate_team(self.eval_env, model_policy(self.model, self.eval_env, self.deterministic),
                                self.n_eval_episodes, seed=self.eval_seed)
        self.last_metrics = metrics
        self.last_mean_reward = metrics["team_reward"]
        rate, team_reward = metrics["localization_rate"], metrics["team_reward"]
        self.logger.record("eval/localization_rate", rate)
        self.logger.record("eval/team_reward", team_reward)
        self.logger.record("eval/mean_reward", float(np.mean(list(metrics["uav_rewards"].values()))))
        if metrics["localization_error"] is not None:
            self.logger.record("eval/localization_error", round(metrics["localization_error"], 6))  # as rollout/
        self.timesteps.append(self.num_timesteps)
        self.results.append([e["team_reward"] for e in metrics["episodes"]])
        self.localization_rates.append(rate)
        if self.log_path is not None:
            os.makedirs(self.log_path, exist_ok=True)
            np.savez(os.path.join(self.log_path, "evaluations"), timesteps=np.array(self.timesteps),
                     results=np.array(self.results), localization_rate=np.array(self.localization_rates))
        if self.verbose:
            print(f"Eval num_timesteps={self.num_timesteps}, localization_rate={rate:.3f} (fraction of steps, "
                  f"ε = 0, {'greedy' if self.deterministic else 'sampled'}), team_reward={team_reward:.2f}")
        if (rate, team_reward) > self.best_score:
            self.best_score = (rate, team_reward)
            if self.best_model_save_path is not None:
                os.makedirs(self.best_model_save_path, exist_ok=True)
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
                if self.verbose and rate > 0:  # a "best" of 0 is no news
                    print(f"New best evaluation localization rate {rate:.3f} (ε = 0, "
                          f"{'greedy' if self.deterministic else 'sampled'}): saved best_model.zip")
        self.logger.dump(self.num_timesteps)
        return metrics

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self.evaluate()
        return True
