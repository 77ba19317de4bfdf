"""The per-UAV reward as pure functions: the paper's terms (Table 3, ``docs/model.md`` §7.1) by name,
and the optional potential-based approach shaping (§7.2, off in every preset).

The environment sums :func:`reward_components` in ``REWARD_COMPONENTS`` order and reports the terms in
every UAV's info (``components``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from envs.config import RadiationSearchConfig

REWARD_COMPONENTS = ("perception", "first_perception", "localization", "no_detection", "lost_track", "collision",
                     "approach")
"""The reward terms of one UAV, Table 3's names (plus the optional ``approach`` shaping), in summation order."""


def perception_reward(distance_estimate: float, config: RadiationSearchConfig) -> float:
    """R(d) = r_p (1 − exp(−3 (1 − (d − d_min) / (d_max^m − d_min)))) at the estimated distance (§7.1)."""
    d_min, d_span = config.reward_d_min, config.reward_distance_max - config.reward_d_min
    return config.r_perception * (1.0 - math.exp(-3.0 * (1.0 - (distance_estimate - d_min) / d_span)))


def reward_components(detected: bool, was_detecting: bool, ever_detected: bool, localized: bool, collided: bool,
                      distance_estimate: float | None, config: RadiationSearchConfig, approach: float = 0.0
                      ) -> dict[str, float]:
    """One UAV's reward terms for one step (Table 3, docs/model.md §7.1), in ``REWARD_COMPONENTS`` order.

    ``was_detecting``: the UAV detected on the previous step (the lost-track penalty); ``ever_detected``: at
    any earlier step of the episode (the first-perception bonus); ``approach``: the shaping term (§7.2).
    """
    return {
        "perception": perception_reward(distance_estimate, config) if detected else 0.0,
        "first_perception": config.r_first_perception if detected and not ever_detected else 0.0,
        "localization": config.r_localization if localized else 0.0,
        "no_detection": 0.0 if detected else config.p_no_detection,
        "lost_track": config.p_lost_track if was_detecting and not detected else 0.0,
        "collision": config.p_collision if collided else 0.0,
        "approach": approach,
    }


def key_area_centres(key_areas: Sequence[tuple[float, float, float, float]]) -> list[tuple[float, float]]:
    """Centre (x, y) of every key area ``(x_min, y_min, x_max, y_max)``."""
    return [((x0 + x1) / 2.0, (y0 + y1) / 2.0) for x0, y0, x1, y1 in key_areas]


def approach_potential(x: float, y: float, centres: Sequence[tuple[float, float]], coefficient: float,
                       scale: float) -> float:
    """Φ(s) = −k · d / scale, d the distance from (x, y) to the nearest key-area centre (§7.2).

    Built only from what a UAV knows (its own position and the public key areas), never the source.
    """
    distance = min(math.hypot(cx - x, cy - y) for cx, cy in centres)
    return -coefficient * distance / scale


def potential_shaping(potential_before: float, potential_after: float, gamma: float) -> float:
    """F = γ Φ(s') − Φ(s) (Ng, Harada & Russell 1999): leaves the optimal policy unchanged."""
    return gamma * potential_after - potential_before
