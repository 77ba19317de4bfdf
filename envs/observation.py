"""The UAVs' observations as a pure function of the world state (docs/model.md §6), and the optional scan memory.

The layout and scaling of the 9 floats are the env–policy contract (``envs.contract``: ``OBS_NAMES``,
``NOT_DETECTING``, ``scan_feature``); this module fills them from positions, readings and the team link,
for arrays of UAVs with any leading shape (copies × UAVs in the batched world).
"""

from __future__ import annotations

import numpy as np

from envs.arrays import astype, constant, fmin_reduce, namespace
from envs.config import RadiationSearchConfig
from envs.contract import (
    BAND_NAMES,
    COVERAGE_SIDE,
    NOT_DETECTING,
    OBS_DISTANCE,
    OBS_ESTIMATE_DISTANCE,
    OBS_ESTIMATE_X,
    OBS_ESTIMATE_Y,
    OBS_SIZE,
    OBS_TEAM,
)
from envs.geometry import in_beam, key_areas_bounds, scan_angle_array


def uav_observations(x: np.ndarray, y: np.ndarray, scan: np.ndarray, detected: np.ndarray,
                     distance_estimate: np.ndarray, estimate_x: np.ndarray, estimate_y: np.ndarray,
                     time_step: np.ndarray, n_detecting: np.ndarray, config: RadiationSearchConfig) -> np.ndarray:
    """``(x, y, d, dir, t, n, x_v, y_v, d_v)`` of every UAV, each scaled to [0, 1] (docs/model.md §6): float32,
    shape (..., 9). ``time_step`` and ``n_detecting`` broadcast against the UAVs (one value per copy).

    Positions over the map size, d̂ over d_max (``NOT_DETECTING`` while the UAV does not detect), the scan
    heading by ``scan_feature``, t over T, n = |V_M| over m, the estimate (x_v, y_v) over the map size and
    its distance from the UAV over d_max (both distances capped at 1). Computed in float64 and rounded once, as
    each column is written into the float32 array (the rounding ``astype`` would do).
    """
    xp = namespace(x)
    width, height, d_max = float(config.map_width), float(config.map_height), config.d_max
    observations = xp.empty((*np.shape(x), OBS_SIZE), dtype=xp.float32)
    observations[..., 0] = x / width
    observations[..., 1] = y / height
    d_hat = xp.where(detected, xp.where(xp.isnan(distance_estimate), 0.0, distance_estimate) / d_max,
                     NOT_DETECTING)
    observations[..., 2] = xp.minimum(d_hat, 1.0)
    observations[..., 3] = astype(scan, xp.float64) / float(config.n_sectors)  # envs.contract.scan_feature
    observations[..., 4] = xp.asarray(time_step, dtype=xp.float64) / config.max_steps
    observations[..., 5] = xp.asarray(n_detecting, dtype=xp.float64) / config.n_uavs
    observations[..., 6] = estimate_x / width
    observations[..., 7] = estimate_y / height
    observations[..., 8] = xp.minimum(xp.hypot(estimate_x - x, estimate_y - y) / d_max, 1.0)
    return observations


BAND_FIELDS = (OBS_DISTANCE, OBS_TEAM, OBS_ESTIMATE_X, OBS_ESTIMATE_Y, OBS_ESTIMATE_DISTANCE)
"""Where each field of a band block (``envs.contract.BAND_NAMES``) sits in the paper's 9 floats."""
assert len(BAND_FIELDS) == len(BAND_NAMES)


def band_observations(x: np.ndarray, y: np.ndarray, scan: np.ndarray, detected: np.ndarray,
                      distance_estimate: np.ndarray, estimate_x: np.ndarray, estimate_y: np.ndarray,
                      time_step: np.ndarray, config: RadiationSearchConfig) -> tuple[np.ndarray, np.ndarray]:
    """The observation with k > 1 emitters (docs/model.md §11): the paper's 9 floats as a summary of the bands,
    and the band blocks, float32 (..., 9) and (..., 5 k). The band arrays have a last axis of the k bands.

    The summary: d̂ of the nearest emitter the UAV detects (``NOT_DETECTING`` if none, so the detection hold
    reads it unchanged), n = the UAVs detecting any emitter over m, and (x_v, y_v) the centroid of the UAV's
    k estimates, with its distance. Band j's block is the paper's d, n, x_v, y_v, d_v for band j alone.
    """
    xp = namespace(x)
    n_bands = detected.shape[-1]
    n_detecting = detected.sum(axis=-2)  # (..., k): |V_M| of each band
    summary = uav_observations(x, y, scan, detected.any(axis=-1), fmin_reduce(xp, distance_estimate, axis=-1),
                               estimate_x.mean(axis=-1), estimate_y.mean(axis=-1), time_step,
                               detected.any(axis=-1).sum(axis=-1)[..., None], config)
    blocks = xp.empty((*np.shape(x), n_bands, len(BAND_FIELDS)), dtype=xp.float32)
    for band in range(n_bands):
        view = uav_observations(x, y, scan, detected[..., band], distance_estimate[..., band],
                                estimate_x[..., band], estimate_y[..., band], time_step,
                                n_detecting[..., band, None], config)
        blocks[..., band, :] = view[..., list(BAND_FIELDS)]
    return summary, blocks.reshape(*np.shape(x), n_bands * len(BAND_FIELDS))


def update_scan_traces(traces: np.ndarray, scan: np.ndarray, decay: float) -> None:
    """One step of the UAVs' scan memory (docs/model.md §6), in place: ``traces`` (..., n_sectors), every sector's
    trace times ``decay``, then 1 for the sector scanned now (``trace[s − 1]`` is sector s; an idle sensor scans
    nothing)."""
    traces *= decay
    scanning = scan > 0
    traces[scanning, scan[scanning] - 1] = 1.0


def coverage_cells(key_areas) -> np.ndarray:
    """(COVERAGE_SIDE², 2) centres of the team coverage's cells over the key areas' bounding box, row by row
    (``envs.contract.TEAM_COVERAGE_NAMES``; docs/model.md §6)."""
    x0, y0, x1, y1 = key_areas_bounds(key_areas)
    fractions = (np.arange(COVERAGE_SIDE) + 0.5) / COVERAGE_SIDE
    xs, ys = x0 + fractions * (x1 - x0), y0 + fractions * (y1 - y0)
    gx, gy = np.meshgrid(xs, ys)  # [row = y, col = x]
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def update_coverage_traces(traces: np.ndarray, x: np.ndarray, y: np.ndarray, scan: np.ndarray,
                           detecting: np.ndarray, cells: np.ndarray, config: RadiationSearchConfig) -> None:
    """One step of the team coverage (docs/model.md §6), in place: ``traces`` (copies, cells) times the decay,
    then 1 for every cell whose centre a beam swept within d_max while that UAV detected nothing.
    ``x``, ``y``, ``scan``, ``detecting`` (copies, UAVs); ``cells`` from :func:`coverage_cells`."""
    xp = namespace(x)
    inside = in_beam(x[..., None], y[..., None], scan[..., None], cells[:, 0], cells[:, 1], config.sector_half_angle,
                     config.n_sectors)
    near = xp.hypot(cells[:, 0] - x[..., None], cells[:, 1] - y[..., None]) <= config.d_max
    swept = (inside & near & ~detecting[..., None]).any(axis=-2)
    traces *= config.team_coverage
    traces[swept] = 1.0


def update_team_pool(pooled_x: np.ndarray, pooled_y: np.ndarray, seen: np.ndarray, detected: np.ndarray,
                     estimate_x: np.ndarray, estimate_y: np.ndarray) -> None:
    """One step of the team's pooled estimate of every emitter (docs/model.md §6), in place: ``pooled_x``,
    ``pooled_y``, ``seen`` (copies, k). Where UAVs detect band j now, the pooled estimate is the mean of their
    (x_v, y_v) of band j (``detected``, ``estimate_x``, ``estimate_y`` (copies, UAVs, k)); elsewhere it keeps
    its last value, and ``seen`` says whether the team has one this episode."""
    xp = namespace(detected)
    count = detected.sum(axis=1)
    now = count > 0
    divisor = xp.maximum(count, 1)
    pooled_x[now] = (xp.where(detected, estimate_x, 0.0).sum(axis=1) / divisor)[now]
    pooled_y[now] = (xp.where(detected, estimate_y, 0.0).sum(axis=1) / divisor)[now]
    seen |= now


def team_bearing_features(x: np.ndarray, y: np.ndarray, scan: np.ndarray, pooled_x: np.ndarray,
                          pooled_y: np.ndarray, seen: np.ndarray, key_centres: np.ndarray,
                          config: RadiationSearchConfig) -> np.ndarray:
    """The team bearing (``envs.contract.TEAM_BEARING_FIELDS``, docs/model.md §6) of every UAV and emitter:
    float32 (copies, UAVs, 6 k). ``x``, ``y``, ``scan`` (copies, UAVs); ``pooled_x``, ``pooled_y``, ``seen``
    (copies, k) from :func:`update_team_pool`; ``key_centres`` (A, 2).

    The target is the team's pooled estimate of the emitter once it has one this episode, else the UAV's
    nearest key-area centre. The move reference is the bearing from the UAV to that centre (the relative
    move's, docs/model.md §9.5), the scan reference the scan heading ψ (an idle sensor counts as heading 1)."""
    xp = namespace(x)
    to_centre_x = key_centres[:, 0] - x[..., None]
    to_centre_y = key_centres[:, 1] - y[..., None]
    nearest = xp.argmin(xp.hypot(to_centre_x, to_centre_y), axis=-1)[..., None]
    centre_x = xp.take_along_axis(to_centre_x, nearest, axis=-1)  # (copies, UAVs, 1): to the nearest centre
    centre_y = xp.take_along_axis(to_centre_y, nearest, axis=-1)
    move_reference = xp.arctan2(centre_y, centre_x)
    scan_reference = constant(xp, scan_angle_array(config.n_sectors))[xp.maximum(scan, 1) - 1][..., None]
    seen = xp.broadcast_to(seen[:, None, :], (*x.shape, seen.shape[-1]))  # (copies, UAVs, k)
    # the target: the pooled estimate once the team has one, else the nearest key-area centre
    dx = xp.where(seen, pooled_x[:, None, :] - x[..., None], centre_x)
    dy = xp.where(seen, pooled_y[:, None, :] - y[..., None], centre_y)
    bearing = xp.arctan2(dy, dx)
    move, scan_offset = bearing - move_reference, bearing - scan_reference
    features = xp.stack([astype(seen, xp.float64), (1.0 + xp.cos(move)) / 2.0, (1.0 + xp.sin(move)) / 2.0,
                         (1.0 + xp.cos(scan_offset)) / 2.0, (1.0 + xp.sin(scan_offset)) / 2.0,
                         xp.minimum(xp.hypot(dx, dy) / config.d_max, 1.0)], axis=-1)
    return astype(features.reshape(*features.shape[:-2], -1), xp.float32)


def scan_memory_features(traces: np.ndarray, scan: np.ndarray) -> np.ndarray:
    """The scan memory as the observation shows it: rotated so that slot o is the heading o sectors
    counter-clockwise of the current one (an idle sensor counts as heading 1), the frame of the relative scan
    (docs/model.md §9.5). ``traces`` (..., n_sectors), ``scan`` (...)."""
    xp = namespace(traces)
    n_sectors = traces.shape[-1]
    offsets = (xp.arange(n_sectors) + (xp.maximum(scan, 1) - 1)[..., None]) % n_sectors
    return xp.take_along_axis(traces, offsets, axis=-1)
