"""Aggregates of an evaluation over its cells, with rliable and the training run as the unit.

A run's score in a cell is its mean normalized score over that cell's episodes (Agarwal et al. 2021:
N runs × M tasks, the cells as tasks). IQM, mean and optimality gap come with stratified-bootstrap CIs
over runs, then the probability of improvement between runs and performance profiles over runs. The same
aggregates over single episodes are kept as a secondary table: they describe the spread of episodes.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sb3_murppo.evaluation.protocol import Evaluation

BOOTSTRAP_REPS = 2000


def _interval_estimates(matrices: dict[str, np.ndarray], reps: int, seed: int) -> dict[str, dict]:
    """IQM, mean and optimality gap with rliable's stratified-bootstrap 95 % CIs, per label."""
    from rliable import library as rly
    from rliable import metrics

    def aggregates(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x), metrics.aggregate_optimality_gap(x)])

    if not matrices:
        return {}
    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    points, intervals = rly.get_interval_estimates(matrices, aggregates, reps=reps)
    return {label: {name: {"point": float(point[i]), "ci": [float(intervals[label][0, i]),
                                                            float(intervals[label][1, i])]}
                    for i, name in enumerate(("iqm", "mean", "optimality_gap"))}
            for label, point in points.items()}


def aggregate(evaluation: Evaluation, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict[str, Any]:
    """rliable aggregates of every label over the cells it was scored on.

    ``aggregates``, ``probability_of_improvement`` and ``performance_profile`` take the run as the unit
    (:meth:`Evaluation.run_score_matrix`, (runs, cells)); ``aggregates_per_episode`` are the same
    statistics over single episodes ((runs × episodes, cells)), a description of the episodes' spread.
    """
    from rliable import library as rly
    from rliable import metrics

    run_matrices, episode_matrices, cells_of = {}, {}, {}
    for label in evaluation.labels():
        if label in ("random/policy", "oracle/policy"):
            continue
        matrix, cells = evaluation.run_score_matrix(label)
        if cells:
            run_matrices[label] = matrix
            episode_matrices[label] = evaluation.normalized_matrix(label)[0]
            cells_of[label] = cells
    result: dict[str, Any] = {
        "unit": "run", "runs": {label: int(m.shape[0]) for label, m in run_matrices.items()},
        "aggregates": _interval_estimates(run_matrices, reps, seed),
        "aggregates_per_episode": _interval_estimates(episode_matrices, reps, seed),
        "probability_of_improvement": {}}
    for x, y in itertools.permutations(run_matrices, 2):
        if cells_of[x] == cells_of[y]:  # the same tasks on both sides
            result["probability_of_improvement"][f"{x} > {y}"] = float(
                metrics.probability_of_improvement(run_matrices[x], run_matrices[y]))
    thresholds = np.linspace(0.0, 1.2, 61)
    if run_matrices:
        np.random.seed(seed)
        profiles, profile_cis = rly.create_performance_profile(run_matrices, thresholds)
        result["performance_profile"] = {"thresholds": thresholds.tolist(),
                                         **{k: v.tolist() for k, v in profiles.items()}}
        result["performance_profile_ci"] = {k: v.tolist() for k, v in profile_cis.items()}
    result["_matrices"] = run_matrices
    return result


def cell_statistics(episodes: list[dict], max_steps: int) -> dict[str, Any]:
    """Per cell and label: rate, localized episodes, steps to first localization, error, collisions."""
    firsts = np.array([e["first_localization_step"] if e["localized"] else max_steps + 1 for e in episodes])
    errors = np.array([e["localization_error"] for e in episodes if e["localization_error"] is not None])
    localized = firsts <= max_steps
    return {
        "localization_rate": float(np.mean([e["localization_rate"] for e in episodes])),
        "localized_episode_fraction": float(np.mean(localized)),
        "first_localization_step_median": float(np.median(firsts)),
        "first_localization_step_p2_5": float(np.percentile(firsts, 2.5)),
        "first_localization_step_p97_5": float(np.percentile(firsts, 97.5)),
        "localization_error_mean": float(errors.mean()) if len(errors) else None,
        "localization_error_median": float(np.median(errors)) if len(errors) else None,
        "collisions_per_episode": float(np.mean([e["collisions"] for e in episodes])),
        "emitter_localization_rate": float(np.mean([e.get("emitter_localization_rate", e["localization_rate"])
                                                    for e in episodes])),
    }
