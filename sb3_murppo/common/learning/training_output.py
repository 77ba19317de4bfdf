"""Training output: one compact line per log interval instead of SB3's table (``--verbose 1``)."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HumanOutputFormat, KVWriter


class CompactOutputFormat(KVWriter):
    """One line per log interval instead of SB3's table: timesteps, the training localization rate, ε, the
    last evaluation and steps/s. A dump without the rollout's keys (an evaluation's) prints nothing: the
    evaluation prints its own line."""

    def __init__(self, total_timesteps: int | None = None):
        self.total_timesteps = total_timesteps

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        if "time/total_timesteps" not in key_values:
            return
        steps = int(key_values["time/total_timesteps"])
        parts = [f"timesteps {steps:,}" + (f"/{self.total_timesteps:,}" if self.total_timesteps else "")]
        for key, label in (("rollout/localization_rate", "training rate"), ("rollout/exploration_eps", "ε"),
                           ("eval/localization_rate", "eval rate")):
            if key in key_values:
                parts.append(f"{label} {float(key_values[key]):.3f}")
        if "time/fps" in key_values:
            parts.append(f"{int(key_values['time/fps']):,} steps/s")
        print(" | ".join(parts), flush=True)

    def close(self) -> None:
        pass


class CompactLogCallback(BaseCallback):
    """Replaces SB3's stdout table by :class:`CompactOutputFormat` once the run's logger exists (other
    outputs, TensorBoard and CSV, are kept)."""

    def __init__(self, total_timesteps: int | None = None):
        super().__init__(verbose=0)
        self.total_timesteps = total_timesteps

    def _on_training_start(self) -> None:
        formats = self.model.logger.output_formats
        formats[:] = [CompactOutputFormat(self.total_timesteps) if isinstance(f, HumanOutputFormat) else f
                      for f in formats]

    def _on_step(self) -> bool:
        return True
