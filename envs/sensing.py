"""The UAVs' scans as a pure function: RSSI with NLOS and shadowing, detection and ranging (docs/model.md §2-3).

The world (``envs.world``) calls :func:`scan_readings` once per step for every UAV of every copy; everything
it needs is passed in (positions, scan actions, the radio model, the config, the obstacle grid and the
shadowing already drawn from each copy's generator), and nothing is changed.
"""

from __future__ import annotations

import numpy as np

from envs.arrays import copy, filled, namespace, nonzero_1d
from envs.config import RadiationSearchConfig
from envs.geometry import in_beam, line_of_sight_cells
from envs.radio import RadioModel


def beam_covers(uav_x: np.ndarray, uav_y: np.ndarray, scan: np.ndarray, source_x: np.ndarray,
                source_y: np.ndarray, config: RadiationSearchConfig) -> np.ndarray:
    """Which UAVs' beams cover the source (docs/model.md §3); the source coordinates broadcast against the UAVs'.

    The shadowing of docs/model.md §2 is drawn for exactly these UAVs, in agent order, before
    :func:`scan_readings` runs."""
    xp = namespace(uav_x, source_x)
    return xp.asarray(in_beam(uav_x, uav_y, scan, source_x, source_y, config.sector_half_angle, config.n_sectors),
                      dtype=xp.bool_)


def scan_readings(uav_x: np.ndarray, uav_y: np.ndarray, covered: np.ndarray, source_x: np.ndarray,
                  source_y: np.ndarray, radio: RadioModel, config: RadiationSearchConfig, obstacles: np.ndarray,
                  shadowing_db: np.ndarray | None = None,
                  obstacle_counts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(RSSI, d̂)`` of every UAV, arrays of the UAVs' shape: RSSI NaN where the beam does not cover the source
    (``covered`` from :func:`beam_covers`), d̂ NaN where the reading is at or below the threshold: a UAV detects
    iff its d̂ is not NaN.

    RSSI is eq. (1) at the UAV's exact position, minus ``nlos_db_per_cell`` dB per obstacle cell on the line
    of sight and plus the shadowing ``shadowing_db`` (N(0, σ²) draws, docs/model.md §2). A UAV is in V_M(t)
    when RSSI > RSSI_th (eq. 13), and d̂ is eq. (11). ``obstacle_counts``, the grid's
    :func:`envs.geometry.obstacle_table`, lets the line of sight skip the beams with no obstacle near them.
    """
    xp = namespace(uav_x)
    if tuple(source_x.shape) != tuple(uav_x.shape):  # broadcast_to's own cost is a tenth of this function's
        source_x = xp.broadcast_to(source_x, uav_x.shape)
        source_y = xp.broadcast_to(source_y, uav_y.shape)
    rssi = filled(xp, uav_x.shape, xp.nan)
    if not covered.any():
        return rssi, copy(rssi)
    # the covering beams as flat indices, found once for every read and write below (a boolean mask is
    # counted again at each use), in the mask's order
    beams = nonzero_1d(xp, covered.reshape(-1))
    ux, uy, sx, sy = (values.reshape(-1)[beams] for values in (uav_x, uav_y, source_x, source_y))
    power = radio.powers_at(xp.hypot(sx - ux, sy - uy))
    if config.nlos_db_per_cell > 0:
        power = power - config.nlos_db_per_cell * line_of_sight_cells(ux, uy, sx, sy, obstacles, obstacle_counts)
    if shadowing_db is not None:
        power = power + shadowing_db.reshape(-1)[beams]
    rssi.reshape(-1)[beams] = power
    heard = power > radio.threshold  # eq. (13), of the covering beams
    distance = filled(xp, uav_x.shape, xp.nan)
    distance.reshape(-1)[beams[heard]] = radio.distance_from_rssi(power[heard])
    return rssi, distance
