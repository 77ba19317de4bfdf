"""Figures of the evaluation protocol (:mod:`sb3_murppo.evaluation.protocol`), with matplotlib.

IQM of the normalized score with its 95 % CI per policy, the performance profile, the
fraction of episodes localized by step t, and the CDF of the per-episode localization error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

FONT_SIZE = 12


def make_protocol_figures(evaluation, result: dict[str, Any], matrices: dict[str, np.ndarray], out: Path
                          ) -> list[Path]:
    """The protocol's figures into ``out``, at ``FONT_SIZE`` for them only (matplotlib's settings are the
    caller's again afterwards: a notebook's, or the next figures' of the same process)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.rc_context({"font.size": FONT_SIZE}):
        return _protocol_figures(evaluation, result, out)


def _protocol_figures(evaluation, result: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    labels = list(result["aggregates"])
    if labels:
        fig, ax = plt.subplots(figsize=(7, 0.6 * len(labels) + 1.8))
        points = [result["aggregates"][k]["iqm"]["point"] for k in labels]
        low = [result["aggregates"][k]["iqm"]["ci"][0] for k in labels]
        high = [result["aggregates"][k]["iqm"]["ci"][1] for k in labels]
        y = np.arange(len(labels))
        ax.errorbar(points, y, xerr=[np.subtract(points, low), np.subtract(high, points)], fmt="o", capsize=4)
        ax.set_yticks(y, labels)
        ax.axvline(0.0, color="grey", lw=0.8, ls="--")
        ax.axvline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_xlabel("IQM of the normalized score (0 = random, 1 = oracle)\n95 % CI over runs")
        ax.set_title("Aggregate over grid cells")
        fig.tight_layout()
        paths.append(_save(fig, out / "iqm.png"))
        profile = result.get("performance_profile")
        if profile:
            fig, ax = plt.subplots(figsize=(7, 4.5))
            thresholds = np.asarray(profile["thresholds"])
            _distinct_colours(ax, len(labels))
            for label in labels:
                ax.plot(thresholds, profile[label], label=label)
                band = np.asarray(result["performance_profile_ci"][label])
                ax.fill_between(thresholds, band[0], band[1], alpha=0.2)
            _labels(ax, "normalized score τ", "fraction of runs × cells with score > τ", "Performance profile")
            ax.legend(fontsize=FONT_SIZE - 2)
            fig.tight_layout()
            paths.append(_save(fig, out / "performance_profile.png"))
    steps = np.arange(1, evaluation.max_steps + 1)
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax in (left, right):
        _distinct_colours(ax, len(evaluation.labels()))
    for label in evaluation.labels():
        episodes = [e for cell in evaluation.rows.values() for run in cell.get(label, {}).values() for e in run]
        if not episodes:
            continue
        firsts = np.array([e["first_localization_step"] if e["localized"] else np.inf for e in episodes])
        left.plot(steps, [(firsts <= t).mean() for t in steps], label=label)
        errors = np.sort([e["localization_error"] for e in episodes if e["localization_error"] is not None])
        if len(errors):
            right.step(errors, np.arange(1, len(errors) + 1) / len(errors), where="post", label=label)
    _labels(left, "step t", "fraction of episodes localized by t", "Steps to first localization")
    _labels(right, "mean localization error of an episode (m)", "cumulative fraction of localized episodes",
            "Localization error CDF")
    left.legend(fontsize=FONT_SIZE - 3)
    fig.tight_layout()
    paths.append(_save(fig, out / "localization_curves.png"))
    return paths


def _distinct_colours(ax, n_lines: int) -> None:
    """Past matplotlib's 10 default colours a line would share its colour with another: use tab20's 20."""
    if n_lines > 10:
        import matplotlib.pyplot as plt

        ax.set_prop_cycle(color=plt.get_cmap("tab20").colors)


def _labels(ax, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
