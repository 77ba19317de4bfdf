"""Reward terms beyond Table 3, as pure functions (``docs/model.md`` §7.2).

The paper's per-UAV reward (Table 3) lives in the environment's step; this module holds
the optional potential-based shaping, which is off in every preset.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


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
