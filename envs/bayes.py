"""``bayes``: a Bayesian searcher, the reference policy a learned team should beat (docs/model.md §8.1).

A grid posterior over the source position, over the key areas (where the source is drawn, docs/model.md §5),
updated every step from every UAV's scan with the env's own sensing model (docs/model.md §2-3):

* a UAV whose beam does not cover a cell learns nothing about it;
* a covered cell at expected received power μ (eq. (1) minus the NLOS loss on the line of sight) is detected
  with probability ``Φ((μ − RSSI_th) / σ)`` under shadowing N(0, σ²): a non-detection multiplies the cell by
  ``1 − Φ(·)``, a detection with range d̂ by the density of its RSSI ``r̂ = P0 − 10 n log10 d̂`` (eq. 11
  inverted), ``φ((r̂ − μ) / σ) / σ``;
* σ is the shadowing's, widened by what the grid cannot resolve (the cell's extent seen from the UAV, in dB
  and in bearing), so the noise-free presets keep the true cell;
* a walking source (``source_speed`` v) spreads the posterior as its random walk does: a step adds ``v² / 2``
  of variance per axis (a random heading), which a 3-tap kernel ``[p/2, 1 − p, p/2]`` with ``p = v² / (2 h²)``
  on cells of h m adds exactly (a Gaussian blur of that variance where p would exceed ½); mass stays inside
  the key areas, as the world reflects the walk there.

The team then acts on the posterior (the searcher is one team-level policy, as ``oracle`` is; it reads only
the UAVs' observations, the public city map and the scenario's public constants, never the source):

* a detecting UAV holds its beam and hovers (the detection hold, docs/model.md §9.3);
* every other UAV takes, among the moves that are not blocked, the one whose best sector has the highest
  posterior probability of a detection, ``Σ_c p(c) P_det(c)``, and scans that sector; where no move raises
  it, the UAV flies towards the posterior mean until within ``approach_distance`` (d_max / 4, as the oracle).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import convolve1d, gaussian_filter
from scipy.special import ndtr

from envs.contract import (
    HOVER,
    N_MOVES,
    NOT_DETECTING,
    OBS_DISTANCE,
    OBS_SCAN,
    OBS_X,
    OBS_Y,
    held_action,
    scan_from_feature,
)
from envs.geometry import HEADING_COS, HEADING_SIN, angle_difference, line_of_sight_cells, scan_angle_array

DB_PER_NEPER = 20.0 / math.log(10.0)
"""d(20 log10 d) / d(ln d): a relative change δ of the distance is δ · 8.686 dB of received power."""


class BayesPolicy:
    """The Bayesian searcher of the module docstring for ``env`` (a ``RadiationSearchEnv``).

    :param cell_size: the posterior grid's cell, in metres.
    :param approach_distance: how close to the posterior mean a UAV flies where no move raises its chance
        of a detection (default d_max / 4).
    :param floor: the smallest likelihood a cell keeps from one reading (a guard against a reading the
        model calls impossible; the posterior starts again from the prior if it would vanish).
    """

    def __init__(self, env, cell_size: float = 10.0, approach_distance: float | None = None, floor: float = 1e-6):
        if not cell_size > 0 or not math.isfinite(cell_size):
            raise ValueError(f"cell_size={cell_size!r} is invalid: a length > 0 m")
        cfg = env.config
        self.config, self.radio, self.obstacles = cfg, env.radio, env.obstacles
        self.agents = list(env.possible_agents)
        self.cell_size = float(cell_size)
        self.approach_distance = cfg.d_max / 4.0 if approach_distance is None else float(approach_distance)
        self.floor = float(floor)
        self.sigma = float(cfg.shadowing_sigma_db)
        self.scan_angles = scan_angle_array(cfg.n_sectors)
        self.size = np.array([cfg.map_width, cfg.map_height], dtype=np.float64)
        self.cells, self.prior = self._grid(cfg.key_areas)
        self.reset()

    def _grid(self, areas) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres (N, 2) covering the key areas, and the prior: each area as likely as its size (the
        world draws the area so, then a uniform point in it), uniform inside."""
        x0, y0 = min(a[0] for a in areas), min(a[1] for a in areas)
        x1, y1 = max(a[2] for a in areas), max(a[3] for a in areas)
        self.shape = (max(int(math.ceil((y1 - y0) / self.cell_size)), 1),
                      max(int(math.ceil((x1 - x0) / self.cell_size)), 1))
        xs = x0 + (np.arange(self.shape[1]) + 0.5) * self.cell_size
        ys = y0 + (np.arange(self.shape[0]) + 0.5) * self.cell_size
        gx, gy = np.meshgrid(xs, ys)
        inside = np.zeros(self.shape, dtype=bool)
        for ax0, ay0, ax1, ay1 in areas:
            inside |= (gx >= ax0) & (gx <= ax1) & (gy >= ay0) & (gy <= ay1)
        self.support = inside
        prior = inside.astype(np.float64)
        return np.stack([gx.ravel(), gy.ravel()], axis=1), prior.ravel() / prior.sum()

    def reset(self) -> None:
        """A new episode: the prior again (the episode loop calls it at every reset)."""
        self.posterior = self.prior.copy()
        self._steps = 0

    # ----------------------------------------------------------- the filter
    def _expected_power(self, position: np.ndarray, distances: np.ndarray) -> np.ndarray:
        """μ of every cell from ``position``: eq. (1) minus the NLOS loss on the line of sight. The lines of
        sight are traced only to the cells the posterior has not ruled out (the others weigh nothing)."""
        power = self.radio.powers_at(distances)
        if self.config.nlos_db_per_cell > 0:
            alive = np.flatnonzero(self.posterior > 1e-12 * self.posterior.max())
            cells = line_of_sight_cells(np.full(len(alive), position[0]), np.full(len(alive), position[1]),
                                        self.cells[alive, 0], self.cells[alive, 1], self.obstacles)
            power[alive] -= self.config.nlos_db_per_cell * cells
        return power

    def _spreads(self, distances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The σ in dB of a reading of each cell (shadowing and the cell's extent in range) and the cell's
        angular half-extent seen from the UAV."""
        half = 0.5 * math.sqrt(2.0) * self.cell_size
        near = np.maximum(distances, half)
        sigma = np.sqrt(self.sigma ** 2 + (DB_PER_NEPER * half / near) ** 2)
        return sigma, np.arctan2(half, near)

    def _readings(self, position: np.ndarray, power: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What a reading from ``position`` depends on per cell, whatever the sector: the bearing of the cell,
        σ and the angular half-extent (:meth:`_spreads`), and μ (``power``, if already known)."""
        offsets = self.cells - position
        distances = np.hypot(offsets[:, 0], offsets[:, 1])
        if power is None:
            power = self._expected_power(position, distances)
        sigma, extent = self._spreads(distances)
        return np.arctan2(offsets[:, 1], offsets[:, 0]), sigma, extent, power

    def _covered(self, bearing: np.ndarray, extent: np.ndarray, scan: int, strict: bool) -> np.ndarray:
        """Which cells sector ``scan`` covers: ``strict``, only those whose whole extent lies in it (the
        non-detection update); otherwise every cell it touches (a detection and the planning)."""
        off_axis = np.abs(angle_difference(bearing, self.scan_angles[scan - 1]))
        half_angle = self.config.sector_half_angle
        return off_axis <= (half_angle - extent if strict else half_angle + extent)

    def detection_probability(self, position: np.ndarray, scan: int, power: np.ndarray | None = None,
                              strict: bool = False) -> np.ndarray:
        """P(a detection | source in cell c) for a UAV at ``position`` scanning sector ``scan``, per cell
        (``strict`` as in :meth:`_covered`)."""
        bearing, sigma, extent, power = self._readings(position, power)
        return self._covered(bearing, extent, scan, strict) * ndtr((power - self.radio.threshold) / sigma)

    def update(self, position: np.ndarray, scan: int, distance: float | None, power: np.ndarray | None = None
               ) -> None:
        """Bayes' rule for one UAV's reading: ``scan`` 1..n_sectors (0: the sensor was off, nothing learned), and the
        range d̂ it measured, or None for no detection; ``power``: μ from ``position``, if already known."""
        if scan == 0:
            return
        bearing, sigma, extent, power = self._readings(position, power)
        if distance is None:
            above = ndtr((power - self.radio.threshold) / sigma)
            likelihood = 1.0 - self._covered(bearing, extent, scan, strict=True) * above
        else:
            rssi = self.radio.reference_power - 10.0 * self.config.path_loss_exponent * math.log10(max(distance, 1e-9))
            covered = self._covered(bearing, extent, scan, strict=False)
            likelihood = covered * np.exp(-0.5 * ((rssi - power) / sigma) ** 2) / sigma
        posterior = self.posterior * np.maximum(likelihood, self.floor)
        total = posterior.sum()
        self.posterior = posterior / total if total > 0 and np.isfinite(total) else self.prior.copy()

    def walk(self) -> None:
        """One step of the source's random walk (docs/model.md §5): its variance per axis added to the
        posterior's (the module docstring), inside the key areas."""
        speed = self.config.source_speed
        if speed <= 0:
            return
        variance = speed ** 2 / 2.0  # per axis: v² E[cos² θ] for a uniform heading θ
        p = variance / self.cell_size ** 2
        grid = self.posterior.reshape(self.shape)
        if p <= 0.5:
            kernel = np.array([p / 2.0, 1.0 - p, p / 2.0])
            grid = convolve1d(convolve1d(grid, kernel, axis=0, mode="nearest"), kernel, axis=1, mode="nearest")
        else:
            grid = gaussian_filter(grid, math.sqrt(variance) / self.cell_size, mode="nearest")
        grid = grid * self.support
        self.posterior = grid.ravel() / grid.sum()

    @property
    def mean(self) -> np.ndarray:
        """The posterior mean of the source position (x, y)."""
        return self.posterior @ self.cells

    # ------------------------------------------------------------- acting
    def _free(self, x: float, y: float, others: list[np.ndarray]) -> bool:
        """Would a UAV at (x, y) be allowed (docs/model.md §3: in the map, not in a building, D from others)?"""
        cfg = self.config
        if not (0 <= x < cfg.map_width and 0 <= y < cfg.map_height) or self.obstacles[int(y), int(x)]:
            return False
        return all(math.hypot(x - ox, y - oy) >= cfg.safe_distance and (int(ox), int(oy)) != (int(x), int(y))
                   for ox, oy in others)

    def _act(self, position: np.ndarray, others: list[np.ndarray], power: np.ndarray | None = None
             ) -> tuple[int, int, np.ndarray]:
        """(move, scan, new position) of a UAV that is not detecting (the module docstring); ``power``: μ from
        ``position``, which stands for every move's with an NLOS loss (a 1 m move changes few lines of sight)."""
        speed = self.config.speed
        moves = [(HOVER, position)] + [
            (k, position + speed * np.array([HEADING_COS[k - 1], HEADING_SIN[k - 1]])) for k in range(1, N_MOVES)]
        moves = [(k, p) for k, p in moves if k == HOVER or self._free(p[0], p[1], others)]
        best = []
        for k, candidate in moves:
            keep = power if self.config.nlos_db_per_cell > 0 else None  # with NLOS: kept for the other moves
            bearing, sigma, extent, power = self._readings(candidate, keep)
            above = ndtr((power - self.radio.threshold) / sigma)  # the same for every sector: computed once
            chances = [self.posterior @ (self._covered(bearing, extent, s, strict=False) * above)
                       for s in range(1, self.config.n_sectors + 1)]
            best.append((max(chances), k, int(np.argmax(chances)) + 1, candidate))
        stay = best[0]
        improving = [b for b in best if b[0] > stay[0] + 1e-9]
        mean = self.mean
        if improving:
            chance, move, scan, new = max(improving, key=lambda b: (b[0], -math.dist(b[3], mean)))
            return move, scan, new
        if math.dist(position, mean) > self.approach_distance:
            chance, move, scan, new = min(best, key=lambda b: math.dist(b[3], mean))
            return move, scan, new
        return HOVER, stay[2], position

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        readings = []
        for agent in self.agents:
            if agent not in observations:
                continue
            obs = observations[agent]
            position = np.asarray(obs[[OBS_X, OBS_Y]], dtype=np.float64) * self.size
            detected = obs[OBS_DISTANCE] < NOT_DETECTING
            readings.append((agent, position, scan_from_feature(obs[OBS_SCAN], self.config.n_sectors),
                             float(obs[OBS_DISTANCE]) * self.config.d_max if detected else None))
        powers = [None] * len(readings)  # μ from each UAV's position, traced once a step (the NLOS loss)
        if self._steps > 0:  # the first observations of an episode follow no scan
            self.walk()
            for index, (_, position, scan, distance) in enumerate(readings):
                if scan and self.config.nlos_db_per_cell > 0:
                    powers[index] = self._expected_power(position, np.hypot(*(self.cells - position).T))
                self.update(position, scan, distance, powers[index])
        self._steps += 1
        actions, placed = {}, [position for _, position, _, _ in readings]
        for index, (agent, position, scan, distance) in enumerate(readings):
            if distance is not None:  # the detection hold: hover, keep the beam
                actions[agent] = held_action(observations[agent], self.config.n_sectors)
                continue
            others = placed[:index] + placed[index + 1:]
            move, scan, placed[index] = self._act(position, others, powers[index])
            actions[agent] = np.array([move, scan], dtype=np.int64)
        return actions
