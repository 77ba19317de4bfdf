"""Confidence intervals for results tables (scipy's t distribution)."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def mean_confidence_interval(values: np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of the two-sided t interval, ``t_{(1+c)/2, n-1} · s / √n``.

    One value gives a half-width of NaN (no spread to estimate).
    """
    values = np.asarray(values, dtype=np.float64)
    values = values[~np.isnan(values)]
    n = len(values)
    if n == 0:
        return float("nan"), float("nan")
    mean = float(values.mean())
    if n == 1:
        return mean, float("nan")
    sem = values.std(ddof=1) / np.sqrt(n)
    return mean, float(stats.t.ppf((1 + confidence) / 2, n - 1) * sem)


def paired_difference(a: np.ndarray, b: np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """Mean and CI half-width of ``a − b`` for paired samples (same seeds)."""
    return mean_confidence_interval(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), confidence)


def format_interval(mean: float, half: float, sign: str = "", digits: int = 3) -> str:
    """``mean ± half`` for a table; the mean alone where there is no half-width (one value), and a dash where
    there is no mean (no value)."""
    if math.isnan(mean):
        return "–"
    if math.isnan(half):
        return f"{mean:{sign}.{digits}f}"
    return f"{mean:{sign}.{digits}f} ± {half:.{digits}f}"
