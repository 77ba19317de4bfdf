"""One UAV's scan as a pure function: RSSI with NLOS and shadowing, detection and ranging (docs/model.md §2-3).

The environment calls :func:`scan_reading` for every UAV each step; everything it needs is passed in
(positions, the scan action, the radio model, the config, the obstacle grid and the episode's random
generator), and nothing is changed but the generator's state.
"""

from __future__ import annotations

import math

import numpy as np

from envs.config import RadiationSearchConfig
from envs.geometry import in_beam, line_of_sight_cells
from envs.radio import RadioModel


def scan_reading(uav_x: float, uav_y: float, scan: int, source_x: float, source_y: float, radio: RadioModel,
                 config: RadiationSearchConfig, obstacles: np.ndarray, rng: np.random.Generator
                 ) -> tuple[float | None, float | None]:
    """``(RSSI_i, d̂_i)`` of one UAV's scan; RSSI None when the source is outside the beam (or the sensor
    is off), d̂ None when the reading is at or below the threshold: the UAV detects iff d̂ is not None.

    RSSI_i is eq. (1) at the UAV's exact position, minus ``nlos_db_per_cell`` dB per obstacle cell on the
    line of sight and plus N(0, σ²) shadowing when enabled (docs/model.md §2); the shadowing draw is the
    only use of ``rng``. i is in V_M(t) when RSSI_i > RSSI_th (eq. 13), and d̂_i is eq. (11).
    """
    if not in_beam(uav_x, uav_y, scan, source_x, source_y, config.beam_half_angle):
        return None, None
    rssi = radio.power_at(math.hypot(source_x - uav_x, source_y - uav_y))
    if config.nlos_db_per_cell > 0:
        rssi -= config.nlos_db_per_cell * line_of_sight_cells(uav_x, uav_y, source_x, source_y, obstacles)
    if config.shadowing_sigma_db > 0:
        rssi += float(rng.normal(0.0, config.shadowing_sigma_db))
    if rssi > radio.threshold:
        return rssi, radio.distance_from_rssi(rssi)
    return rssi, None
