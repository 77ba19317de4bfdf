"""Geometry: scan sectors, line-of-sight sampling and trilateration (docs/model.md §3-4).

Every function takes arrays with any leading shape (copies of the world × UAVs), so the batched world
(``envs.world``) evaluates all UAVs of all copies in one call; the 2 × 2 least-squares problems of the
trilateration are solved in closed form for the same reason.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from envs.arrays import add_reduce, astype, constant, copy, max_reduce, namespace, repeat, segment_sums
from envs.contract import HEADING_ANGLES, N_HEADINGS, SENSOR_OFF, scan_angles

TWO_PI = 2.0 * math.pi
HEADINGS = HEADING_ANGLES  # φ and ψ for actions 1..8 (eqs. 4, 14)
UNIT_VECTORS = tuple((math.cos(a), math.sin(a)) for a in HEADINGS)


def angle_difference(a, b):
    """``a − b`` wrapped to ``[−π, π)``, for floats or arrays."""
    return (a - b + math.pi) % TWO_PI - math.pi


HEADING_COS = np.array([c for c, _ in UNIT_VECTORS])
"""cos φ of move actions 1..8 (index k − 1), the same floats as ``UNIT_VECTORS``."""
HEADING_SIN = np.array([s for _, s in UNIT_VECTORS])
HEADING_ARRAY = np.array(HEADINGS)


@functools.cache
def scan_angle_array(n_sectors: int = N_HEADINGS) -> np.ndarray:
    """ψ of scan actions 1..n_sectors (index s − 1) as an array (``envs.contract.scan_angles``); the same
    floats as ``HEADING_ARRAY`` for the paper's 8. Read-only: it is shared."""
    angles = np.array(scan_angles(n_sectors))
    angles.flags.writeable = False
    return angles


@functools.cache
def _scan_heading_table(n_sectors: int) -> np.ndarray:
    """ψ indexed by the scan action itself, 0..n_sectors: entry s is sector s's ψ (``scan_angle_array``), and
    entry 0 (the sensor off, which sees nothing) repeats sector 1's, so a lookup needs no shift. Read-only."""
    angles = scan_angle_array(n_sectors)
    table = np.concatenate([angles[:1], angles])
    table.flags.writeable = False
    return table


def key_areas_bounds(areas) -> tuple[float, float, float, float]:
    """The bounding box (x_min, y_min, x_max, y_max) of the key areas ``(x_min, y_min, x_max, y_max)``: the
    region the Bayesian searcher's grid and the team coverage's cells cover."""
    return (min(a[0] for a in areas), min(a[1] for a in areas), max(a[2] for a in areas), max(a[3] for a in areas))


def in_beam(ux, uy, scan, sx, sy, half_angle: float, n_sectors: int = N_HEADINGS):
    """Is the point (sx, sy) inside the sector of scan action ``scan`` (1..n_sectors) at (ux, uy)? Any leading
    shape.

    The sector is centred on ψ = (scan − 1)·2π/n_sectors with half-angle ``half_angle`` (docs/model.md §3); its
    radius is enforced by the RSSI threshold, not here. ``scan = 0`` (sensor off) sees nothing.
    A point at the UAV's own position is inside every active sector.
    """
    xp = namespace(ux, sx, scan)
    scan = xp.asarray(scan)
    dx, dy = xp.subtract(sx, ux), xp.subtract(sy, uy)
    heading = constant(xp, _scan_heading_table(n_sectors))[scan]
    inside = xp.abs(angle_difference(xp.arctan2(dy, dx), heading)) <= half_angle + 1e-12
    inside |= (dx == 0.0) & (dy == 0.0)
    result = inside & (scan != SENSOR_OFF)
    return bool(result) if result.ndim == 0 else result


class SectorMasks:
    """Precomputed boolean masks of the ``n_sectors`` scan sectors on a (2R+1)² window of cells.

    Offsets are measured between cell centres; ``window(...)`` clips the window at the map
    edges so updating the sensing table is two slices and one ``np.maximum`` (no loops), and
    ``sector_window(...)`` clips it to a sector's bounding box too: a sector of 8 covers a quarter or
    a fifth of the window, and the cells outside its box are outside its mask.
    """

    def __init__(self, radius: float, half_angle: float, n_sectors: int = N_HEADINGS):
        self.radius = int(math.ceil(radius))
        r = self.radius
        offsets = np.arange(-r, r + 1, dtype=np.float32)
        dx, dy = np.meshgrid(offsets, offsets)  # [row = dy, col = dx]
        self.distance = np.hypot(dx, dy).astype(np.float32)
        bearing = np.arctan2(dy, dx)
        inside = self.distance <= radius
        self.masks = np.zeros((n_sectors, 2 * r + 1, 2 * r + 1), dtype=bool)
        for k, heading in enumerate(scan_angles(n_sectors)):
            diff = np.abs((bearing - heading + np.pi) % TWO_PI - np.pi)
            self.masks[k] = inside & ((diff <= half_angle + 1e-9) | (self.distance == 0))
        self.boxes: list[tuple[int, int, int, int]] = []
        """Per sector, the window rows and columns its mask covers: (first row, row end, first col, col end)."""
        for mask in self.masks:
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            self.boxes.append((int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1))

    def window(self, col: int, row: int, width: int, height: int):
        """Slices (map_rows, map_cols, mask_rows, mask_cols) of the window centred on a cell."""
        side = 2 * self.radius + 1
        return self._clipped((0, side, 0, side), col, row, width, height)

    def sector_window(self, sector: int, col: int, row: int, width: int, height: int):
        """:meth:`window`'s slices, clipped to sector ``sector``'s bounding box as well as to the map (the box
        holds the centre cell, which every sector does, so it is never off the map)."""
        return self._clipped(self.boxes[sector], col, row, width, height)

    def _clipped(self, box: tuple[int, int, int, int], col: int, row: int, width: int, height: int):
        r = self.radius
        box_r0, box_r1, box_c0, box_c1 = box
        r0, r1 = max(row - r + box_r0, 0), min(row - r + box_r1, height)
        c0, c1 = max(col - r + box_c0, 0), min(col - r + box_c1, width)
        return (slice(r0, r1), slice(c0, c1),
                slice(r0 - (row - r), r1 - (row - r)), slice(c0 - (col - r), c1 - (col - r)))


LINE_OF_SIGHT_SAMPLES_PER_M = 2.0
"""The segment UAV-source is sampled every 0.5 m, dense enough for 1 m cells (docs/model.md §2)."""
_LINE_OF_SIGHT_CHUNK = 1 << 21
"""Samples held at once by :func:`line_of_sight_cells` (about 90 MB of work arrays: five float64 or int64
arrays and two boolean ones of that length)."""


def obstacle_table(obstacles: np.ndarray) -> np.ndarray:
    """The summed-area table of an obstacle grid (H, W): ``table[r, c]`` counts the obstacle cells of rows
    ``< r`` and columns ``< c``, shape (H + 1, W + 1), int64, in the grid's array library. With it
    :func:`line_of_sight_cells` counts the obstacles of a rectangle of cells in four reads."""
    xp = namespace(obstacles)
    height, width = obstacles.shape
    table = xp.zeros((height + 1, width + 1), dtype=xp.int64)
    table[1:, 1:] = xp.cumsum(xp.cumsum(astype(obstacles, xp.int64), 0), 1)
    return table


def line_of_sight_cells(x0, y0, x1, y1, obstacles: np.ndarray,
                        obstacle_counts: np.ndarray | None = None) -> np.ndarray:
    """Number of distinct obstacle cells crossed by each segment (x0, y0)-(x1, y1); arrays of one shape K.

    Each segment is sampled at ``t = linspace(0, 1, n)``, ``n = ceil(2 · length) + 1`` (every 0.5 m), and the
    cells of the samples are counted once each. Both coordinates are monotone along a segment, so a cell's
    samples are consecutive and "distinct cells" is "cells where the sampled cell changes": no sort. The
    samples of all segments lie end to end in one flat array (no padding), in runs of whole segments of at
    most ``_LINE_OF_SIGHT_CHUNK`` samples.

    With ``obstacle_counts``, the grid's :func:`obstacle_table`, a segment whose rectangle of cells (from its first
    sample's cell to its last's) holds no obstacle counts 0 without being sampled: its samples lie in that
    rectangle. In a city of a few obstacles most beams are such (the same counts, a fraction of the work).
    """
    xp = namespace(x0, x1, obstacles)
    x0, y0, x1, y1 = (xp.atleast_1d(xp.asarray(v, dtype=xp.float64)) for v in (x0, y0, x1, y1))
    shape = tuple(x0.shape)
    x0, y0, x1, y1 = (v.reshape(-1) for v in (x0, y0, x1, y1))
    counts = xp.zeros(x0.shape, dtype=xp.int64)
    if len(x0) == 0:
        return counts.reshape(shape)
    height, width = obstacles.shape
    flat_obstacles = obstacles.reshape(-1)
    dx, dy = x1 - x0, y1 - y0
    # x0 + t·dx is monotone in t, rounding included, so a segment's samples lie between its two ends: where
    # every end is on the map (always, but for rounding at its edge), the samples need no clipping
    start_x, start_y, end_x, end_y = xp.floor(x0), xp.floor(y0), xp.floor(x0 + dx), xp.floor(y0 + dy)
    low_x, low_y = xp.minimum(start_x, end_x), xp.minimum(start_y, end_y)
    high_x, high_y = xp.maximum(start_x, end_x), xp.maximum(start_y, end_y)
    sampled = slice(None)  # the segments to sample: all of them, or those the table cannot settle
    if obstacle_counts is not None:  # each segment's rectangle of cells (clipped onto the map as its samples are)
        first_col, last_col = (astype(xp.minimum(xp.maximum(v, 0.0), float(width - 1)), xp.int64)
                               for v in (low_x, high_x))
        first_row, last_row = (astype(xp.minimum(xp.maximum(v, 0.0), float(height - 1)), xp.int64)
                               for v in (low_y, high_y))
        table = obstacle_counts
        inside = (table[last_row + 1, last_col + 1] - table[first_row, last_col + 1]
                  - table[last_row + 1, first_col] + table[first_row, first_col])
        sampled = xp.flatnonzero(inside > 0)
        if len(sampled) == 0:
            return counts.reshape(shape)
        # the segments left, each with its own numbers (none is recomputed from its ends)
        x0, y0, dx, dy, low_x, low_y, high_x, high_y = (v[sampled] for v in (x0, y0, dx, dy, low_x, low_y, high_x,
                                                                             high_y))
    counts[sampled] = _sampled_cells(xp, x0, y0, dx, dy, low_x, low_y, high_x, high_y, flat_obstacles, width,
                                     height)
    return counts.reshape(shape)


def _sampled_cells(xp, x0, y0, dx, dy, low_x, low_y, high_x, high_y, flat_obstacles, width: int,
                   height: int) -> np.ndarray:
    """:func:`line_of_sight_cells` of K segments by their samples: starts ``x0``, ``y0`` (K,), offsets ``dx``,
    ``dy`` and the floors ``low_*`` and ``high_*`` of their ends, on the flattened grid (width × height)."""
    counts = xp.zeros(x0.shape, dtype=xp.int64)
    on_map = bool((low_x.min() >= 0) & (high_x.max() <= width - 1) & (low_y.min() >= 0)
                  & (high_y.max() <= height - 1))
    n = xp.maximum(astype(xp.ceil(xp.hypot(dx, dy) * LINE_OF_SIGHT_SAMPLES_PER_M), xp.int64), 1) + 1
    # np.linspace(0, 1, n): k * (1 / (n − 1)), and exactly 1 at the end
    step = 1.0 / astype(n - 1, xp.float64)
    sample_ends = xp.cumsum(n, 0)
    first = 0
    while first < len(n):  # runs of whole segments of at most _LINE_OF_SIGHT_CHUNK samples (at least one)
        before = int(sample_ends[first - 1]) if first else 0
        last = max(int(xp.searchsorted(sample_ends, before + _LINE_OF_SIGHT_CHUNK, side="right")), first + 1)
        run = slice(first, last)
        lengths, ends = n[run], sample_ends[run] - before
        starts = ends - lengths
        t = xp.arange(int(ends[-1]), dtype=xp.float64)
        t -= repeat(xp, astype(starts, xp.float64), lengths)  # k, the sample's index in its segment
        t *= repeat(xp, step[run], lengths)
        t[ends - 1] = 1.0
        cols = repeat(xp, dx[run], lengths)
        cols *= t
        cols += repeat(xp, x0[run], lengths)
        rows = repeat(xp, dy[run], lengths)
        rows *= t
        rows += repeat(xp, y0[run], lengths)
        cols, rows = xp.floor(cols), xp.floor(rows)
        if not on_map:
            cols = xp.minimum(xp.maximum(cols, 0.0), float(width - 1))
            rows = xp.minimum(xp.maximum(rows, 0.0), float(height - 1))
        cells = astype(rows * width + cols, xp.int64)  # exact: whole numbers far below 2**53
        crossed = flat_obstacles[cells]
        crossed[1:] &= cells[1:] != cells[:-1]
        crossed[starts] = flat_obstacles[cells[starts]]  # a segment's first sample is a new cell
        counts[run] = segment_sums(xp, crossed, starts)
        first = last
    return counts


@dataclass(frozen=True)
class Trilateration:
    """Result of :func:`trilaterate`."""

    estimate: tuple[float, float]
    condition_number: float
    degenerate: bool
    residual: float


_EPS = float(np.finfo(np.float64).eps)
_BACKTRACK_SCALES = 0.5 ** np.arange(10)
"""Step scales 1, 1/2, ..., 1/512 of the backtracked Gauss-Newton refinement (all of them > 1e-3)."""


def _solve_least_squares(a: np.ndarray, b: np.ndarray, n_rows: np.ndarray):
    """Minimum-norm least-squares solutions of B systems ``A x ≈ b`` with two unknowns: ``a`` (B, K, 2),
    ``b`` (B, K); rows of zeros stand for unused equations and ``n_rows`` (B,) counts the used ones.

    As ``numpy.linalg.lstsq`` with its default ``rcond``, singular values of A below
    ``eps · max(K, 2) · σ_max`` count as zero. Also returns the condition number σ_max / σ_min of A (inf when
    σ_min is 0). A QR factorisation with column pivoting (modified Gram-Schmidt, exact enough for two columns)
    and the closed-form singular values of its 2 × 2 R, so that every copy of the world is solved at once
    (numpy's lstsq takes one matrix per call).
    """
    xp = namespace(a)
    # (the caller silences the divisions by zero of rank-deficient rows: their results are not taken)
    norms = xp.sqrt(add_reduce(xp, a ** 2, axis=1))  # (B, 2) column norms
    swap = norms[:, 1] > norms[:, 0]
    first = xp.where(swap[:, None], a[..., 1], a[..., 0])
    second = xp.where(swap[:, None], a[..., 0], a[..., 1])
    r00 = max_reduce(xp, norms, axis=1)
    q0 = xp.where(r00[:, None] > 0, first / r00[:, None], 0.0)
    r01 = add_reduce(xp, q0 * second, axis=1)
    rest = second - r01[:, None] * q0
    r11 = xp.sqrt(add_reduce(xp, rest ** 2, axis=1))
    q1 = xp.where(r11[:, None] > 0, rest / r11[:, None], 0.0)
    # singular values of R = [[r00, r01], [0, r11]]: σ_max σ_min = r00 r11, σ_max² + σ_min² = ‖R‖²
    frobenius = r00 ** 2 + r01 ** 2 + r11 ** 2
    sigma_max = xp.sqrt(0.5 * (frobenius + xp.sqrt(xp.maximum(frobenius ** 2 - 4.0 * (r00 * r11) ** 2, 0.0))))
    sigma_min = xp.where(sigma_max > 0, r00 * r11 / sigma_max, 0.0)
    condition = xp.where(sigma_min > 0, sigma_max / sigma_min, xp.inf)
    tolerance = _EPS * xp.maximum(n_rows, 2) * sigma_max
    qb0, qb1 = add_reduce(xp, q0 * b, axis=1), add_reduce(xp, q1 * b, axis=1)
    full_rank = sigma_min > tolerance
    # full rank: back substitution of R x = Qᵀ b
    full_second = qb1 / r11
    full_first = (qb0 - r01 * full_second) / r00
    # rank 1: A ≈ q0 [r00, r01], so x = [r00, r01] (q0 · b) / (r00² + r01²)
    row_norm2 = r00 ** 2 + r01 ** 2
    scale = xp.where(row_norm2 > 0, qb0 / row_norm2, 0.0)
    x_first = xp.where(full_rank, full_first, scale * r00)
    x_second = xp.where(full_rank, full_second, scale * r01)
    x = xp.where(swap, x_second, x_first)
    y = xp.where(swap, x_first, x_second)
    return x, y, condition


@dataclass(frozen=True)
class BatchTrilateration:
    """Result of :func:`trilaterate_batch`: one row per problem."""

    estimate: np.ndarray
    condition_number: np.ndarray
    degenerate: np.ndarray
    residual: np.ndarray


def trilaterate_batch(positions: np.ndarray, distances: np.ndarray, used: np.ndarray, gauss_newton_steps: int = 5,
                      degenerate_condition: float = 1e3,
                      bounds: tuple[tuple[float, float], tuple[float, float]] | None = None) -> BatchTrilateration:
    """Source positions of B problems at once (docs/model.md §4): ``positions`` (B, m, 2), ``distances`` (B, m)
    and ``used`` (B, m) bool, the UAVs that ranged (at least 3 per problem), in agent order.

    1. Linear least squares on the circle equations: subtracting circle 0 (the first UAV used) from circle k
       gives ``2 (p_k − p_0) · p = d_0² − d_k² + |p_k|² − |p_0|²`` for the other UAVs used.
    2. Gauss-Newton on ``Σ_k (|p − p_k| − d_k)²`` from that start, each step backtracked until the cost falls
       (plain Gauss-Newton diverges on noisy ranges from near-collinear UAVs); a problem stops refining when
       no scale lowers its cost or it moved less than 1e-9 m.

    ``bounds = ((x_min, y_min), (x_max, y_max))`` keeps the estimates inside the map (the source is known to be
    there); exact ranges from a proper geometry are unaffected. ``degenerate`` is True where the linear
    system's condition number exceeds ``degenerate_condition`` (near-collinear UAVs, where the mirror image
    fits too).
    """
    xp = namespace(positions, distances, used)
    positions = xp.asarray(positions, dtype=xp.float64)
    distances = xp.asarray(distances, dtype=xp.float64)
    used = xp.asarray(used, dtype=xp.bool_)
    n_used = used.sum(axis=-1)
    if (positions.ndim != 3 or positions.shape[-1] != 2 or distances.shape != used.shape
            or used.shape != positions.shape[:2] or bool((n_used < 3).any())):
        raise ValueError(f"trilaterate_batch needs positions (B, m, 2), distances and used (B, m) with at least 3 "
                         f"UAVs used per problem, got {positions.shape}, {distances.shape}, {used.shape}")
    if xp is np and len(positions) <= FEW_PROBLEMS_IN_FLOATS and positions.shape[1] <= _SEQUENTIAL_SUM:
        estimates, conditions, degenerate, residuals = zip(*(
            _trilaterate_in_floats(*problem, gauss_newton_steps, degenerate_condition, bounds)
            for problem in zip(positions.tolist(), distances.tolist(), used.tolist())))
        return BatchTrilateration(estimate=np.array(estimates, dtype=np.float64).reshape(-1, 2),
                                  condition_number=np.array(conditions, dtype=np.float64),
                                  degenerate=np.array(degenerate, dtype=bool),
                                  residual=np.array(residuals, dtype=np.float64))
    with xp.errstate(divide="ignore", invalid="ignore"):  # the rank-deficient rows' divisions (not taken)
        return _trilaterate(xp, positions, distances, used, n_used, gauss_newton_steps, degenerate_condition,
                            bounds)


FEW_PROBLEMS_IN_FLOATS = 3
"""Up to this many problems (of at most ``_SEQUENTIAL_SUM`` UAVs) are solved one by one in Python floats
(:func:`_trilaterate_in_floats`), more as arrays; the answers are the same floats."""
_SEQUENTIAL_SUM = 7
"""numpy adds up to 7 numbers along an axis one after the other from 0.0 (from 8 on, in 8 interleaved partial
sums), so the float path reproduces its sums over the UAVs of teams up to this size."""


def _maximum(a: float, b: float) -> float:
    """``numpy.maximum`` of two floats: NaN if either is, else the larger, and ``b`` when they are equal (±0)."""
    return a if a > b or a != a else b


def _minimum(a: float, b: float) -> float:
    """``numpy.minimum`` of two floats: NaN if either is, else the smaller, and ``b`` when they are equal (±0)."""
    return a if a < b or a != a else b


def _sum(values) -> float:
    """numpy's sum of at most ``_SEQUENTIAL_SUM`` floats: from 0.0, one after the other."""
    total = 0.0
    for value in values:
        total = total + value
    return total


def _solve_least_squares_in_floats(a: list, b: list, n_rows: int) -> tuple[float, float, float]:
    """:func:`_solve_least_squares` of one system, ``a`` a list of K rows ``[a_k0, a_k1]``, ``b`` K floats: the same
    operations in the same order on Python floats (IEEE double, as numpy's), each branch numpy's ``where`` takes."""
    norm_0 = math.sqrt(_sum([row[0] * row[0] for row in a]))
    norm_1 = math.sqrt(_sum([row[1] * row[1] for row in a]))
    swap = norm_1 > norm_0
    first, second = ([row[1] for row in a], [row[0] for row in a]) if swap else ([row[0] for row in a],
                                                                               [row[1] for row in a])
    r00 = _maximum(norm_0, norm_1)
    q0 = [value / r00 for value in first] if r00 > 0 else [0.0] * len(first)
    r01 = _sum([q * value for q, value in zip(q0, second)])
    rest = [value - r01 * q for value, q in zip(second, q0)]
    r11 = math.sqrt(_sum([value * value for value in rest]))
    q1 = [value / r11 for value in rest] if r11 > 0 else [0.0] * len(rest)
    frobenius = r00 * r00 + r01 * r01 + r11 * r11
    product = r00 * r11
    sigma_max = math.sqrt(0.5 * (frobenius + math.sqrt(_maximum(frobenius * frobenius - 4.0 * (product * product),
                                                                 0.0))))
    sigma_min = product / sigma_max if sigma_max > 0 else 0.0
    condition = sigma_max / sigma_min if sigma_min > 0 else math.inf
    tolerance = _EPS * max(n_rows, 2) * sigma_max
    qb0 = _sum([q * value for q, value in zip(q0, b)])
    qb1 = _sum([q * value for q, value in zip(q1, b)])
    if sigma_min > tolerance:  # full rank (then r00 and r11 > 0): back substitution
        x_second = qb1 / r11
        x_first = (qb0 - r01 * x_second) / r00
    else:  # rank 1
        row_norm2 = r00 * r00 + r01 * r01
        scale = qb0 / row_norm2 if row_norm2 > 0 else 0.0
        x_first, x_second = scale * r00, scale * r01
    return (x_second, x_first, condition) if swap else (x_first, x_second, condition)


def _trilaterate_in_floats(positions: list, distances: list, used: list, gauss_newton_steps: int,
                           degenerate_condition: float, bounds) -> tuple[tuple[float, float], float, bool, float]:
    """One problem of :func:`_trilaterate` (``positions`` m pairs, ``distances`` m floats, ``used`` m bools) as the
    same operations on Python floats: the answer is its floats bit for bit (tests/test_env.py), without its hundred
    or so numpy calls on arrays of a few numbers. The distances are numpy's ``hypot`` (Python's ``math.hypot``
    rounds differently), asked for all of a step's points at once."""
    m = len(positions)
    n_used = sum(used)
    first = used.index(True)
    x0, y0 = positions[first]
    d0 = distances[first]
    weight = [1.0 if use and k != first else 0.0 for k, use in enumerate(used)]
    a = [[2.0 * (x - x0) * w, 2.0 * (y - y0) * w] for (x, y), w in zip(positions, weight)]
    p0_square = x0 * x0 + y0 * y0
    b = [(d0 * d0 - d * d + (x * x + y * y) - p0_square) * w for (x, y), d, w in zip(positions, distances, weight)]
    ex, ey, condition = _solve_least_squares_in_floats(a, b, n_used - 1)
    if not math.isfinite(condition):  # the centroid of the UAVs used
        ex = _sum([x * use for (x, _), use in zip(positions, used)]) / n_used
        ey = _sum([y * use for (_, y), use in zip(positions, used)]) / n_used
    if bounds is not None:
        (low_x, low_y), (high_x, high_y) = bounds
        low_x, low_y, high_x, high_y = float(low_x), float(low_y), float(high_x), float(high_y)
        ex, ey = _minimum(_maximum(ex, low_x), high_x), _minimum(_maximum(ey, low_y), high_y)
    xs = [x for x, _ in positions]
    ys = [y for _, y in positions]

    def costs(points):  # Σ over the UAVs used of (|point − p_k| − d_k)², for each point
        ranges = np.hypot([px - x for px, _ in points for x in xs], [py - y for _, py in points for y in ys]).tolist()
        answers = []
        for start in range(0, len(ranges), m):
            residuals = [r - d for r, d in zip(ranges[start:start + m], distances)]
            answers.append(_sum([r * r if use else 0.0 for r, use in zip(residuals, used)]))
        return answers

    best = costs([(ex, ey)])[0]
    scales = _BACKTRACK_SCALES.tolist()
    for _ in range(gauss_newton_steps):
        diff = [(ex - x, ey - y) for x, y in positions]
        ranges = [_maximum(r, 1e-9) for r in np.hypot([dx for dx, _ in diff], [dy for _, dy in diff]).tolist()]
        jacobian = [[dx / r * use, dy / r * use] for (dx, dy), r, use in zip(diff, ranges, used)]
        residual = [(r - d) * use for r, d, use in zip(ranges, distances, used)]
        sx, sy, _ = _solve_least_squares_in_floats(jacobian, residual, n_used)
        candidates = [(ex - scale * sx, ey - scale * sy) for scale in scales]
        if bounds is not None:
            candidates = [(_minimum(_maximum(cx, low_x), high_x), _minimum(_maximum(cy, low_y), high_y))
                          for cx, cy in candidates]
        candidate_costs = costs(candidates)
        lower = [cost < best for cost in candidate_costs]
        if not any(lower):
            break
        pick = lower.index(True)
        cx, cy = candidates[pick]
        moved = float(np.hypot(cx - ex, cy - ey))
        ex, ey, best = cx, cy, candidate_costs[pick]
        if moved < 1e-9:
            break
    return (ex, ey), condition, not condition < degenerate_condition, math.sqrt(best / n_used)


def _trilaterate(xp, positions, distances, used, n_used, gauss_newton_steps: int, degenerate_condition: float,
                 bounds) -> BatchTrilateration:
    """:func:`trilaterate_batch` of checked arrays, numpy's floating-point warnings silenced."""
    rows = xp.arange(len(positions))
    first = xp.argmax(used, axis=-1)
    p0, d0 = positions[rows, first], distances[rows, first]
    weight = copy(used)
    weight[rows, first] = False
    a = 2.0 * (positions - p0[:, None, :]) * weight[..., None]
    b = (d0[:, None] ** 2 - distances ** 2 + add_reduce(xp, positions ** 2, axis=-1)
         - add_reduce(xp, p0 ** 2, axis=-1)[:, None]) * weight
    x, y, condition = _solve_least_squares(a, b, n_used - 1)
    centroid = add_reduce(xp, positions * used[..., None], axis=1) / n_used[:, None]
    estimate = xp.where(xp.isfinite(condition)[:, None], xp.stack([x, y], axis=-1), centroid)
    low, high = ((None, None) if bounds is None
                 else (xp.asarray(bounds[0], dtype=xp.float64), xp.asarray(bounds[1], dtype=xp.float64)))
    if bounds is not None:
        estimate = xp.minimum(xp.maximum(estimate, low), high)  # np.clip's floats, without its overhead

    def cost(points: np.ndarray) -> np.ndarray:  # points (..., 2) broadcast against (B, [S,] m)
        diff = points[..., None, :] - (positions if points.ndim == 2 else positions[:, None])
        residuals = xp.hypot(diff[..., 0], diff[..., 1]) - (distances if points.ndim == 2 else distances[:, None])
        mask = used if points.ndim == 2 else used[:, None]
        return add_reduce(xp, xp.where(mask, residuals ** 2, 0.0), axis=-1)

    best = cost(estimate)
    active = xp.ones(len(positions), dtype=xp.bool_)
    scales = constant(xp, _BACKTRACK_SCALES)
    for _ in range(gauss_newton_steps):
        if not active.any():
            break
        diff = estimate[:, None, :] - positions
        ranges = xp.maximum(xp.hypot(diff[..., 0], diff[..., 1]), 1e-9)
        jacobian = diff / ranges[..., None] * used[..., None]
        residual = (ranges - distances) * used
        sx, sy, _ = _solve_least_squares(jacobian, residual, n_used)
        step = xp.stack([sx, sy], axis=-1)
        candidates = estimate[:, None, :] - scales[None, :, None] * step[:, None, :]
        if bounds is not None:
            candidates = xp.minimum(xp.maximum(candidates, low), high)
        candidate_costs = cost(candidates)
        lower = candidate_costs < best[:, None]
        found = lower.any(axis=1) & active
        pick = xp.argmax(lower, axis=1)
        chosen = candidates[rows, pick]
        moved = xp.hypot(*(chosen - estimate).T)
        estimate = xp.where(found[:, None], chosen, estimate)
        best = xp.where(found, candidate_costs[rows, pick], best)
        active = found & ~(moved < 1e-9)
    return BatchTrilateration(estimate=estimate, condition_number=condition,
                              degenerate=~(condition < degenerate_condition), residual=xp.sqrt(best / n_used))


class TrilaterationMemo:
    """:func:`trilaterate_batch` for the copies of a world, each copy remembering its last problem: a copy whose
    UAV positions, ranges and used UAVs equal its last problem's bit for bit gets the last answer back without
    solving (a team that hovers while it holds its beams asks the same problem step after step).

    The answer is the same floats :func:`trilaterate_batch` gives: its rows are independent of each other, and
    a problem is a pure function of its inputs and of the fixed ``gauss_newton_steps``, ``degenerate_condition``
    and ``bounds`` given here.

    :param n_rows: the copies; :param n_uavs: m; :param xp: the array namespace (``envs.arrays``).
    """

    def __init__(self, n_rows: int, n_uavs: int, gauss_newton_steps: int, degenerate_condition: float,
                 bounds: tuple[tuple[float, float], tuple[float, float]], xp=np):
        self._settings = (gauss_newton_steps, degenerate_condition, bounds)
        self._positions = xp.zeros((n_rows, n_uavs, 2))
        self._distances = xp.zeros((n_rows, n_uavs))
        self._used = xp.zeros((n_rows, n_uavs), dtype=xp.bool_)  # no problem uses no UAV: nothing matches at first
        self._estimate = xp.zeros((n_rows, 2))
        self._degenerate = xp.zeros(n_rows, dtype=xp.bool_)
        self.asked = 0
        """Problems asked so far."""
        self.solved = 0
        """Problems solved so far (the others were answered from the memo)."""

    def solve(self, rows: np.ndarray, positions: np.ndarray, distances: np.ndarray,
              used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(estimate (B, 2), degenerate (B,))`` of :func:`trilaterate_batch` for the problems of copies ``rows``
        (B,), with ``positions`` (B, m, 2), ``distances`` and ``used`` (B, m) as it takes them."""
        self.asked += len(rows)
        same = ((self._used[rows] == used).all(axis=1) & (self._distances[rows] == distances).all(axis=1)
                & (self._positions[rows] == positions).all(axis=(1, 2)))
        if not same.all():
            new = ~same
            result = trilaterate_batch(positions[new], distances[new], used[new], *self._settings)
            changed = rows[new]
            self._positions[changed] = positions[new]
            self._distances[changed] = distances[new]
            self._used[changed] = used[new]
            self._estimate[changed] = result.estimate
            self._degenerate[changed] = result.degenerate
            self.solved += len(changed)
        return self._estimate[rows], self._degenerate[rows]


def trilaterate(positions: np.ndarray, distances: np.ndarray, gauss_newton_steps: int = 5,
                degenerate_condition: float = 1e3,
                bounds: tuple[tuple[float, float], tuple[float, float]] | None = None) -> Trilateration:
    """One problem of :func:`trilaterate_batch`: K >= 3 positions (K, 2) and K ranged distances."""
    positions = np.asarray(positions, dtype=np.float64)
    distances = np.asarray(distances, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[0] < 3 or positions.shape != (distances.shape[0], 2):
        raise ValueError(f"trilaterate needs K >= 3 positions of shape (K, 2) and K distances, "
                         f"got {positions.shape} and {distances.shape}")
    result = trilaterate_batch(positions[None], distances[None], np.ones((1, len(distances)), dtype=bool),
                               gauss_newton_steps, degenerate_condition, bounds)
    return Trilateration(estimate=(float(result.estimate[0, 0]), float(result.estimate[0, 1])),
                         condition_number=float(result.condition_number[0]), degenerate=bool(result.degenerate[0]),
                         residual=float(result.residual[0]))
