"""The per-UAV reward as pure functions on arrays of any leading shape: the paper's terms (Table 3,
``docs/model.md`` §7.1) by name, and the optional potential-based approach shaping (§7.2, off in every preset).

The world sums :func:`reward_components` in ``REWARD_COMPONENTS`` order (:func:`reward_total`) and reports the
terms in every UAV's info (``components``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from envs.arrays import namespace
from envs.config import RadiationSearchConfig

REWARD_COMPONENTS = ("perception", "first_perception", "localization", "no_detection", "lost_track", "collision",
                     "approach")
"""The reward terms of one UAV, Table 3's names (plus the optional ``approach`` shaping), in summation order."""


def perception_reward(distance_estimate, config: RadiationSearchConfig):
    """R(d) = r_p (1 − exp(−3 (1 − (d − d_min) / (d_max^m − d_min)))) at the estimated distance (§7.1), with d
    taken at most d_max^m: R falls to 0 there, and past it the formula's exponential would turn a far detection
    into a penalty without bound (a d_max beyond the key area's diagonal, or ranging with n < 2)."""
    xp = namespace(distance_estimate)
    d_min, d_max = config.reward_d_min, config.reward_distance_max
    distance = xp.minimum(distance_estimate, d_max)
    return config.r_perception * (1.0 - xp.exp(-3.0 * (1.0 - (xp.subtract(distance, d_min)) / (d_max - d_min))))


def _summed_over_bands(values: np.ndarray) -> np.ndarray:
    """Σ over the last (band) axis, added one band after the other: with one emitter exactly the band's value."""
    total = values[..., 0]
    for band in range(1, values.shape[-1]):
        total = total + values[..., band]
    return total


def reward_components(detected: np.ndarray, was_detecting: np.ndarray, ever_detected: np.ndarray,
                      localized: np.ndarray, collided: np.ndarray, distance_estimate: np.ndarray,
                      config: RadiationSearchConfig, approach: np.ndarray | float = 0.0) -> np.ndarray:
    """The UAVs' reward terms for one step (Table 3, docs/model.md §7.1, generalised to k emitters in §11):
    shape (..., 7), ``REWARD_COMPONENTS`` order along the last axis.

    The band arrays have a last axis of the k emitters (k = 1: the paper's reward): ``detected``;
    ``was_detecting``, the UAV detected that band on the previous step (the lost-track penalty);
    ``ever_detected``, at any earlier step of the episode (the first-perception bonus); ``localized``, each
    emitter's I(t), broadcasting against the UAVs (shape (..., 1, k)); ``distance_estimate``, d̂, read where
    ``detected``. ``collided`` has the UAVs' shape; ``approach``: the shaping term (§7.2).

    The terms tied to an emitter (perception, first perception, localization, lost track) are summed over
    the emitters; the no-detection penalty is paid once, by a UAV that detects no emitter (docs/model.md §11).
    """
    xp = namespace(detected, distance_estimate)
    detected = xp.asarray(detected, dtype=xp.bool_)
    band_shape = tuple(detected.shape)
    shape = band_shape[:-1]
    perception = xp.zeros(band_shape)
    if detected.any():
        perception[detected] = perception_reward(xp.asarray(distance_estimate)[detected], config)
    first = xp.where(detected & ~xp.asarray(ever_detected, dtype=xp.bool_), config.r_first_perception, 0.0)
    localization = xp.where(xp.asarray(localized), config.r_localization, 0.0)  # broadcasts where it is written
    lost = xp.where(xp.asarray(was_detecting, dtype=xp.bool_) & ~detected, config.p_lost_track, 0.0)
    components = xp.empty((*shape, len(REWARD_COMPONENTS)))
    components[..., 0] = _summed_over_bands(perception)
    components[..., 1] = _summed_over_bands(first)
    components[..., 2] = _summed_over_bands(localization)
    detecting_any = detected[..., 0] if band_shape[-1] == 1 else detected.any(axis=-1)  # (one band: that band)
    components[..., 3] = xp.where(detecting_any, 0.0, config.p_no_detection)
    components[..., 4] = _summed_over_bands(lost)
    components[..., 5] = xp.where(xp.asarray(collided), config.p_collision, 0.0)
    components[..., 6] = approach
    return components


def reward_total(components: np.ndarray) -> np.ndarray:
    """The reward: the terms of :func:`reward_components` added one after the other in ``REWARD_COMPONENTS``
    order (a fixed order, so that every copy's reward is the same float however many copies there are)."""
    total = 0.0 + components[..., 0]
    for k in range(1, components.shape[-1]):
        total = total + components[..., k]
    return total


def key_area_centres(key_areas: Sequence[tuple[float, float, float, float]]) -> list[tuple[float, float]]:
    """Centre (x, y) of every key area ``(x_min, y_min, x_max, y_max)``."""
    return [((x0 + x1) / 2.0, (y0 + y1) / 2.0) for x0, y0, x1, y1 in key_areas]


def approach_potential(x, y, centres: Sequence[tuple[float, float]], coefficient: float, scale: float):
    """Φ(s) = −k · d / scale, d the distance from (x, y) to the nearest key-area centre (§7.2); any shape.

    Built only from what a UAV knows (its own position and the public key areas), never the source.
    """
    xp = namespace(x, y)
    centres = xp.asarray(centres, dtype=xp.float64)
    x, y = xp.asarray(x, dtype=xp.float64), xp.asarray(y, dtype=xp.float64)
    distance = xp.amin(xp.hypot(centres[:, 0] - x[..., None], centres[:, 1] - y[..., None]), axis=-1)
    return -coefficient * distance / scale


def potential_shaping(potential_before, potential_after, gamma: float):
    """F = γ Φ(s') − Φ(s) (Ng, Harada & Russell 1999): leaves the optimal policy unchanged."""
    return gamma * potential_after - potential_before
