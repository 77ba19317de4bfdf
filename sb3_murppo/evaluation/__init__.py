"""Evaluation: the episode loops, the protocol (grid, cells, tasks, outputs), the aggregates over runs, the
figures and the training-time callback. ``sb3_murppo.evaluation.episodes`` is the layer the others build on."""

from sb3_murppo.evaluation.episodes import (
    EPISODE_FIELDS,
    EVALUATION_SEED,
    ModelPolicy,
    evaluate_team,
    model_episodes,
    model_policy,
    run_episode,
    summarize_episodes,
)

__all__ = ["EPISODE_FIELDS", "EVALUATION_SEED", "ModelPolicy", "evaluate_team", "model_episodes", "model_policy",
           "run_episode", "summarize_episodes"]
