"""IPPO: MURPPO's independent dual-branch per-UAV networks with the standard PPO loss (docs/model.md §10).

The ablation that shows what MURPPO's own ingredients add. Compared with MURPPO, IPPO
switches off all four of them: separate clip terms per branch (one joint ratio over both
branches instead, eq. 19), ε-greedy exploration, the detection hold, and separate actor and
critic learning rates (both use ``learning_rate``). Everything else (networks, TD(0)
advantage, per-UAV minibatches and normalization, γ, clip, coefficients, budget) is MURPPO's.
Any single ingredient can be switched back on by its constructor argument.
"""

from __future__ import annotations

from typing import Any

from sb3_murppo.murppo.murppo import MURPPO


class IPPO(MURPPO):
    """Independent PPO over the per-UAV dual-branch networks; see the module docstring.

    Takes MURPPO's arguments with these defaults changed: ``separate_clip=False``,
    ``epsilon_greedy=False``, ``detection_hold=False``, ``critic_learning_rate=None``.
    """

    def __init__(self, policy, env, *, separate_clip: bool = False, epsilon_greedy: bool = False,
                 detection_hold: bool = False, critic_learning_rate: Any = None, **kwargs: Any):
        super().__init__(policy, env, separate_clip=separate_clip, epsilon_greedy=epsilon_greedy,
                         detection_hold=detection_hold, critic_learning_rate=critic_learning_rate, **kwargs)

    def learn(self, total_timesteps: int, callback=None, log_interval: int = 1, tb_log_name: str = "IPPO",
              reset_num_timesteps: bool = True, progress_bar: bool = False):
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
