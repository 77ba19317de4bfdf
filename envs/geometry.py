"""Geometry: scan sectors, line-of-sight sampling and trilateration (docs/model.md §3-4).

numpy/scipy do the linear algebra; the beam test is a few float operations because it
runs for every UAV at every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from envs.contract import HEADING_ANGLES, N_HEADINGS, SENSOR_OFF

TWO_PI = 2.0 * math.pi
HEADINGS = HEADING_ANGLES  # φ and ψ for actions 1..8 (eqs. 4, 14)
UNIT_VECTORS = tuple((math.cos(a), math.sin(a)) for a in HEADINGS)


def angle_difference(a: float, b: float) -> float:
    """``a − b`` wrapped to ``[−π, π)``."""
    return (a - b + math.pi) % TWO_PI - math.pi


def in_beam(ux: float, uy: float, scan: int, sx: float, sy: float, half_angle: float) -> bool:
    """Is the point (sx, sy) inside the sector of scan action ``scan`` (1..8) at (ux, uy)?

    The sector is centred on ψ = (scan − 1)·π/4 with half-angle ``half_angle`` (docs/model.md §3); its
    radius is enforced by the RSSI threshold, not here. ``scan = 0`` (sensor off) sees nothing.
    A point at the UAV's own position is inside every active sector.
    """
    if scan == SENSOR_OFF:
        return False
    dx, dy = sx - ux, sy - uy
    if dx == 0.0 and dy == 0.0:
        return True
    return abs(angle_difference(math.atan2(dy, dx), HEADINGS[scan - 1])) <= half_angle + 1e-12


class SectorMasks:
    """Precomputed boolean masks of the 8 scan sectors on a (2R+1)² window of cells.

    Offsets are measured between cell centres; ``window(...)`` clips the window at the map
    edges so updating the sensing table is two slices and one ``np.maximum`` (no loops).
    """

    def __init__(self, radius: float, half_angle: float):
        self.radius = int(math.ceil(radius))
        r = self.radius
        offsets = np.arange(-r, r + 1, dtype=np.float32)
        dx, dy = np.meshgrid(offsets, offsets)  # [row = dy, col = dx]
        self.distance = np.hypot(dx, dy).astype(np.float32)
        bearing = np.arctan2(dy, dx)
        inside = self.distance <= radius
        self.masks = np.zeros((N_HEADINGS, 2 * r + 1, 2 * r + 1), dtype=bool)
        for k, heading in enumerate(HEADINGS):
            diff = np.abs((bearing - heading + np.pi) % TWO_PI - np.pi)
            self.masks[k] = inside & ((diff <= half_angle + 1e-9) | (self.distance == 0))

    def window(self, col: int, row: int, width: int, height: int):
        """Slices (map_rows, map_cols, mask_rows, mask_cols) of the window centred on a cell."""
        r = self.radius
        r0, r1 = max(row - r, 0), min(row + r + 1, height)
        c0, c1 = max(col - r, 0), min(col + r + 1, width)
        return (slice(r0, r1), slice(c0, c1),
                slice(r0 - (row - r), r1 - (row - r)), slice(c0 - (col - r), c1 - (col - r)))


def line_of_sight_cells(x0: float, y0: float, x1: float, y1: float, obstacles: np.ndarray) -> int:
    """Number of distinct obstacle cells crossed by the segment (x0, y0)-(x1, y1).

    Samples the segment every 0.5 m (dense enough for 1 m cells) with numpy.
    """
    length = math.hypot(x1 - x0, y1 - y0)
    n = max(int(math.ceil(length * 2.0)), 1) + 1
    t = np.linspace(0.0, 1.0, n)
    cols = np.floor(x0 + t * (x1 - x0)).astype(np.int64)
    rows = np.floor(y0 + t * (y1 - y0)).astype(np.int64)
    height, width = obstacles.shape
    np.clip(cols, 0, width - 1, out=cols)
    np.clip(rows, 0, height - 1, out=rows)
    flat = np.unique(rows * width + cols)
    return int(obstacles.ravel()[flat].sum())


@dataclass(frozen=True)
class Trilateration:
    """Result of :func:`trilaterate`."""

    estimate: tuple[float, float]
    condition_number: float
    degenerate: bool
    residual: float


def trilaterate(positions: np.ndarray, distances: np.ndarray, gauss_newton_steps: int = 5,
                degenerate_condition: float = 1e3,
                bounds: tuple[tuple[float, float], tuple[float, float]] | None = None) -> Trilateration:
    """Source position from ≥ 3 UAV positions and ranged distances (docs/model.md §4).

    1. Linear least squares on the circle equations: subtracting circle 0 from circle k gives
       ``2 (p_k − p_0) · p = d_0² − d_k² + |p_k|² − |p_0|²`` for k = 1..K−1.
    2. Gauss-Newton on ``Σ_k (|p − p_k| − d_k)²`` from that start, each step backtracked
       until the cost falls (plain Gauss-Newton diverges on noisy ranges from near-collinear UAVs).

    ``bounds = ((x_min, y_min), (x_max, y_max))`` keeps the estimate inside the map (the
    source is known to be there); exact ranges from a proper geometry are unaffected.

    ``degenerate`` is True when the linear system's condition number exceeds
    ``degenerate_condition`` (near-collinear UAVs, where the mirror image fits too).
    """
    positions = np.asarray(positions, dtype=np.float64)
    distances = np.asarray(distances, dtype=np.float64)
    if positions.shape[0] < 3 or positions.shape != (distances.shape[0], 2):
        raise ValueError(f"trilaterate needs K >= 3 positions of shape (K, 2) and K distances, "
                         f"got {positions.shape} and {distances.shape}")
    p0, d0 = positions[0], distances[0]
    a = 2.0 * (positions[1:] - p0)
    b = d0 ** 2 - distances[1:] ** 2 + np.sum(positions[1:] ** 2, axis=1) - np.sum(p0 ** 2)
    singular = np.linalg.svd(a, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
    if math.isfinite(condition):
        estimate = np.linalg.lstsq(a, b, rcond=None)[0]
    else:  # all UAVs on one point or exactly collinear: start from their centroid
        estimate = positions.mean(axis=0)
    if bounds is not None:
        estimate = np.clip(estimate, bounds[0], bounds[1])

    def cost(point: np.ndarray) -> float:
        d = point - positions
        return float(np.sum((np.hypot(d[:, 0], d[:, 1]) - distances) ** 2))

    best = cost(estimate)
    for _ in range(gauss_newton_steps):
        diff = estimate - positions
        ranges = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-9)
        jacobian = diff / ranges[:, None]
        step, *_ = np.linalg.lstsq(jacobian, ranges - distances, rcond=None)
        # Backtracking: take the largest of 1, 1/2, 1/4, ... that lowers the cost, so noisy ranges
        # with near-collinear UAVs cannot make the refinement diverge.
        scale = 1.0
        while scale > 1e-3:
            candidate = estimate - scale * step
            if bounds is not None:
                candidate = np.clip(candidate, bounds[0], bounds[1])
            candidate_cost = cost(candidate)
            if candidate_cost < best:
                break
            scale *= 0.5
        else:
            break
        moved = float(np.hypot(*(candidate - estimate)))
        estimate, best = candidate, candidate_cost
        if moved < 1e-9:
            break
    residual = float(np.sqrt(best / len(distances)))
    return Trilateration(
        estimate=(float(estimate[0]), float(estimate[1])),
        condition_number=condition,
        degenerate=not condition < degenerate_condition,
        residual=residual,
    )
