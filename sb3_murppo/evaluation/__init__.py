"""Evaluation: the episode loops, the protocol (grid, cells, tasks, outputs), the aggregates over runs, the
figures and the training-time callback. ``sb3_murppo.evaluation.episodes`` is the layer the others build on.

Its names are imported when first used (PEP 562, as ``sb3_murppo``'s): ``sb3-murppo evaluate --help`` reads
the protocol's grid names without importing torch, which the episode loops need."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["EPISODE_FIELDS", "EVALUATION_SEED", "ModelPolicy", "evaluate_team", "model_episodes", "model_policy",
           "run_episode", "summarize_episodes"]


def __getattr__(name: str) -> Any:
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module("sb3_murppo.evaluation.episodes"), name)
    globals()[name] = value  # imported once: later lookups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
