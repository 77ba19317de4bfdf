"""Radio model: Friis received power, RSSI ranging and the detection threshold (docs/model.md §2).

Plain ``math`` for scalars, and ``numpy`` (or torch, ``envs.arrays``) for the arrays of the batched world and for
tables; both evaluate the same formulas, so a reading at a cell centre equals that cell's RT entry.
"""

from __future__ import annotations

import math

import numpy as np

from envs.arrays import is_torch, namespace

SPEED_OF_LIGHT = 3e8  # c in eq. (1), m/s


def free_space_loss_constant(frequency_hz: float) -> float:
    """``20 log10 f + 20 log10(4π/c)`` of eq. (1), in dB (40.046 dB at 2.4 GHz)."""
    return 20.0 * math.log10(frequency_hz) + 20.0 * math.log10(4.0 * math.pi / SPEED_OF_LIGHT)


def received_power(distance: float | np.ndarray, transmit_power_dbm: float, frequency_hz: float):
    """Friis received power in dBm, eq. (1): ``Pr = Pt − [20 log10 d + 20 log10 f + 20 log10(4π/c)]``.

    The distance is clipped to at least 1 m (docs/model.md §2). Works on floats and arrays.
    """
    constant = free_space_loss_constant(frequency_hz)
    if isinstance(distance, np.ndarray) or is_torch(distance):
        xp = namespace(distance)
        return transmit_power_dbm - (20.0 * xp.log10(xp.maximum(distance, 1.0)) + constant)
    return transmit_power_dbm - (20.0 * math.log10(max(float(distance), 1.0)) + constant)


def rssi_to_distance(rssi_dbm: float | np.ndarray, reference_power_dbm: float, path_loss_exponent: float):
    """RSSI ranging, eq. (11): ``d̂ = 10^((P0 − RSSI) / (10 n))`` with ``P0 = Pr(1 m)``."""
    return 10.0 ** ((reference_power_dbm - rssi_dbm) / (10.0 * path_loss_exponent))


class RadioModel:
    """The numbers of eqs. (1), (11)-(13) for one configuration, precomputed once.

    ``threshold_dbm``: the receiver's RSSI_th; None = Pr(d_max) of this emitter (eq. 12). With several emitters
    every band is read against the reference emitter's threshold (docs/model.md §11)."""

    def __init__(self, transmit_power_dbm: float, frequency_hz: float, path_loss_exponent: float, d_max: float,
                 threshold_dbm: float | None = None):
        self.transmit_power_dbm = float(transmit_power_dbm)
        self.frequency_hz = float(frequency_hz)
        self.path_loss_exponent = float(path_loss_exponent)
        self.d_max = float(d_max)
        self._constant = free_space_loss_constant(frequency_hz)
        # P0 = Pr(1 m), the reference power of eq. (11).
        self.reference_power = self.power_at(1.0)
        # RSSI_th = Pr(d_max): RSSI > RSSI_th  <=>  d < d_max without noise (eqs. 12-13).
        self.threshold = self.power_at(self.d_max) if threshold_dbm is None else float(threshold_dbm)

    def power_at(self, distance: float) -> float:
        """Eq. (1) for one distance (float arithmetic, no numpy overhead)."""
        return self.transmit_power_dbm - (20.0 * math.log10(max(distance, 1.0)) + self._constant)

    def powers_at(self, distances: np.ndarray) -> np.ndarray:
        """Eq. (1) for an array of distances, float64 (:func:`received_power`)."""
        return received_power(distances, self.transmit_power_dbm, self.frequency_hz)

    def table(self, distances: np.ndarray) -> np.ndarray:
        """Eq. (1) for an array of distances, as float32 (the RT table)."""
        return self.powers_at(distances).astype(np.float32)

    def distance_from_rssi(self, rssi: float | np.ndarray) -> float | np.ndarray:
        """Eq. (11), for one reading or an array of them."""
        return rssi_to_distance(rssi, self.reference_power, self.path_loss_exponent)


def band_radios(config) -> list[RadioModel]:
    """One radio model per emitter of a ``RadiationSearchConfig`` (docs/model.md §11): its own power and
    frequency, ranged with its own P0 (eq. 11), read against the reference emitter's threshold; with one emitter
    the paper's model itself."""
    reference = RadioModel(config.transmit_power_dbm, config.frequency_hz, config.path_loss_exponent, config.d_max)
    if config.n_sources == 1 and config.source_powers_dbm is None and config.source_frequencies_hz is None:
        return [reference]
    return [RadioModel(power, frequency, config.path_loss_exponent, config.d_max, threshold_dbm=reference.threshold)
            for power, frequency in zip(config.source_powers, config.source_frequencies)]
