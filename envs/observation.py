"""One UAV's observation as a pure function of the world state (docs/model.md §6), and its optional scan memory.

The layout and scaling of the 9 floats are the env–policy contract (``envs.contract``: ``OBS_NAMES``,
``NOT_DETECTING``, ``scan_feature``); this module fills them from positions, readings and the team link.
"""

from __future__ import annotations

import math

import numpy as np

from envs.config import RadiationSearchConfig
from envs.contract import NOT_DETECTING, scan_feature


def uav_observation(x: float, y: float, scan: int, detected: bool, distance_estimate: float | None,
                    estimate_x: float, estimate_y: float, time_step: int, n_detecting: int,
                    config: RadiationSearchConfig) -> tuple[float, ...]:
    """``(x, y, d, dir, t, n, x_v, y_v, d_v)`` of one UAV, each scaled to [0, 1] (docs/model.md §6).

    Positions over the map size, d̂ over d_max (``NOT_DETECTING`` while the UAV does not detect), the scan
    heading by ``scan_feature``, t over T, n = |V_M| over m, the estimate (x_v, y_v) over the map size and
    its distance from the UAV over d_max (both distances capped at 1).
    """
    width, height, d_max = float(config.map_width), float(config.map_height), config.d_max
    d_hat = distance_estimate / d_max if detected else NOT_DETECTING
    return (x / width, y / height, min(d_hat, 1.0), scan_feature(scan), time_step / config.max_steps,
            n_detecting / config.n_uavs, estimate_x / width, estimate_y / height,
            min(math.hypot(estimate_x - x, estimate_y - y) / d_max, 1.0))


def update_scan_trace(trace: np.ndarray, scan: int, decay: float) -> None:
    """One step of a UAV's scan memory (docs/model.md §6), in place: every heading's trace times ``decay``,
    then 1 for the heading scanned now (``trace[s − 1]`` is heading s; an idle sensor scans nothing)."""
    trace *= decay
    if scan > 0:
        trace[scan - 1] = 1.0


def scan_memory_features(trace: np.ndarray, scan: int) -> np.ndarray:
    """The scan memory as the observation shows it: rotated so that slot o is the heading o sectors
    counter-clockwise of the current one (an idle sensor counts as heading 1), the frame of the relative scan
    (docs/model.md §9.5)."""
    return np.roll(trace, -(max(scan, 1) - 1))
