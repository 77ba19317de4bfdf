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

With several emitters (docs/model.md §11) there is one such posterior per band, each updated from that band's
reading with that emitter's power and frequency (:class:`MultiBayesPolicy`).

The team then acts on the posterior (the searcher is one team-level policy, as ``oracle`` is; it reads only
the UAVs' observations, the public city map and the scenario's public constants, never the source):

* a detecting UAV holds its beam and hovers (the detection hold, docs/model.md §9.3);
* every other UAV takes, among the moves that are not blocked, the one whose best sector has the highest
  posterior probability of a detection, ``Σ_c p(c) P_det(c)``, and scans that sector; where no move raises
  it, the UAV flies towards the posterior mean until within ``approach_distance`` (d_max / 4, as the oracle).
  With several emitters the chance is summed over the bands, and the mean is the nearest band's.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from envs.config import check_distance
from envs.contract import (
    HOVER,
    N_MOVES,
    NOT_DETECTING,
    OBS_DISTANCE,
    OBS_SCAN,
    OBS_X,
    OBS_Y,
    band_field,
    band_hold_fields,
    band_hold_of,
    band_team_at_most,
    held_action,
    is_detecting,
    scan_from_feature,
)
from envs.geometry import (
    HEADING_COS,
    HEADING_SIN,
    angle_difference,
    key_areas_bounds,
    line_of_sight_cells,
    obstacle_table,
    scan_angle_array,
)

DB_PER_NEPER = 20.0 / math.log(10.0)
"""d(20 log10 d) / d(ln d): a relative change δ of the distance is δ · 8.686 dB of received power."""


class BayesPolicy:
    """The Bayesian searcher of the module docstring for ``env`` (a ``RadiationSearchEnv``).

    :param cell_size: the posterior grid's cell, in metres.
    :param approach_distance: how close to the posterior mean a UAV flies where no move raises its chance
        of a detection (default d_max / 4).
    :param floor: the smallest likelihood a cell keeps from one reading (a guard against a reading the
        model calls impossible; the posterior starts again from the prior if it would vanish).
    :param band: the emitter whose posterior this is (docs/model.md §11); 0 with one emitter.
    :param own_readings: every UAV keeps a posterior of its own, updated from its own readings only: the
        information a per-UAV policy has (docs/model.md §8.1); False (the default): one posterior from every
        UAV's readings.
    """

    def __init__(self, env, cell_size: float = 10.0, approach_distance: float | None = None, floor: float = 1e-6,
                 band: int = 0, own_readings: bool = False):
        check_distance("BayesPolicy", "cell_size", cell_size)
        check_distance("BayesPolicy", "approach_distance", approach_distance, allow_zero=True, optional=True)
        cfg = env.config
        self.config, self.radio, self.obstacles = cfg, env.radios[band], env.obstacles
        self.band = band
        if not isinstance(own_readings, bool):
            raise ValueError(f"BayesPolicy.own_readings={own_readings!r} is invalid: True or False")
        self.own_readings = own_readings
        self.distance_field = OBS_DISTANCE if cfg.n_sources == 1 else band_field(band, "d")
        """Where this band's d̂ / d_max sits in a UAV's observation."""
        self.agents = list(env.possible_agents)
        self.cell_size = float(cell_size)
        self.approach_distance = cfg.d_max / 4.0 if approach_distance is None else float(approach_distance)
        self.floor = float(floor)
        self.sigma = float(cfg.shadowing_sigma_db)
        self.scan_angles = scan_angle_array(cfg.n_sectors)
        self.size = np.array([cfg.map_width, cfg.map_height], dtype=np.float64)
        self.cells, self.prior = self._grid(cfg.key_areas)
        self._obstacle_counts: tuple[np.ndarray, np.ndarray] | None = None  # (grid, its obstacle_table)
        self.reset()

    def _grid(self, areas) -> tuple[np.ndarray, np.ndarray]:
        """Cell centres (N, 2) covering the key areas, and the prior: each area as likely as its size (the
        world draws the area so, then a uniform point in it), uniform inside."""
        x0, y0, x1, y1 = key_areas_bounds(areas)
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
        self._own = {agent: self.prior.copy() for agent in self.agents}  # with own_readings
        self._steps = 0

    # ----------------------------------------------------------- the filter
    def _expected_power(self, position: np.ndarray, distances: np.ndarray) -> np.ndarray:
        """μ of every cell from ``position``: eq. (1) minus the NLOS loss on the line of sight. The lines of
        sight are traced only to the cells the posterior has not ruled out (the others weigh nothing)."""
        power = self.radio.powers_at(distances)
        if self.config.nlos_db_per_cell > 0:
            alive = np.flatnonzero(self.posterior > 1e-12 * self.posterior.max())
            cells = line_of_sight_cells(np.full(len(alive), position[0]), np.full(len(alive), position[1]),
                                        self.cells[alive, 0], self.cells[alive, 1], self.obstacles,
                                        self._obstacle_table())
            power[alive] -= self.config.nlos_db_per_cell * cells
        return power

    def _obstacle_table(self) -> np.ndarray | None:
        """``geometry.obstacle_table`` of the obstacle grid, which lets the line of sight skip the rays with no
        obstacle near them; made once per grid, and only for a read-only grid (the env's: one that can change
        in place is sampled every time)."""
        obstacles = self.obstacles
        if obstacles.flags.writeable:
            return None
        if self._obstacle_counts is None or self._obstacle_counts[0] is not obstacles:
            self._obstacle_counts = (obstacles, obstacle_table(obstacles))
        return self._obstacle_counts[1]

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
        # imported here, not with the module: scipy.ndimage costs about 0.2 s to import, which every command and
        # worker process would pay at start-up (envs imports this module), with or without a walking source
        from scipy.ndimage import convolve1d, gaussian_filter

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
        best = []
        for k, candidate in self._moves(position, others):
            keep = power if self.config.nlos_db_per_cell > 0 else None  # with NLOS: kept for the other moves
            chances = self.sector_chances(candidate, keep)
            best.append((float(chances.max()), k, int(np.argmax(chances)) + 1, candidate))
        return choose_move(best, position, self.mean, self.approach_distance)

    def sector_chances(self, position: np.ndarray, power: np.ndarray | None = None) -> np.ndarray:
        """The posterior probability of a detection from ``position`` in each sector 1..n_sectors,
        ``Σ_c p(c) P_det(c)``; ``power``: μ from ``position``, if already known."""
        bearing, sigma, extent, power = self._readings(position, power)
        above = ndtr((power - self.radio.threshold) / sigma)  # the same for every sector: computed once
        return np.array([self.posterior @ (self._covered(bearing, extent, s, strict=False) * above)
                         for s in range(1, self.config.n_sectors + 1)])

    def _moves(self, position: np.ndarray, others: list[np.ndarray]) -> list[tuple[int, np.ndarray]]:
        """Hover and every move that is not blocked, with the position each leads to."""
        speed = self.config.speed
        moves = [(HOVER, position)] + [
            (k, position + speed * np.array([HEADING_COS[k - 1], HEADING_SIN[k - 1]])) for k in range(1, N_MOVES)]
        return [(k, p) for k, p in moves if k == HOVER or self._free(p[0], p[1], others)]

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        readings = [(agent, position, scan, distances[0]) for agent, position, scan, distances
                    in uav_readings(observations, self.agents, self.config, [self.distance_field])]
        powers = [None] * len(readings)  # μ from each UAV's position, traced once a step (the NLOS loss)
        if self._steps > 0:  # the first observations of an episode follow no scan
            if not self.own_readings:
                self.walk()
            for index, (agent, position, scan, distance) in enumerate(readings):
                if self.own_readings:  # this UAV's posterior, from its own readings only
                    self.posterior = self._own[agent]
                    self.walk()
                if scan and self.config.nlos_db_per_cell > 0:
                    powers[index] = self._expected_power(position, np.hypot(*(self.cells - position).T))
                self.update(position, scan, distance, powers[index])
                if self.own_readings:
                    self._own[agent] = self.posterior
        self._steps += 1
        actions, placed = {}, [position for _, position, _, _ in readings]
        for index, (agent, position, scan, distance) in enumerate(readings):
            if distance is not None:  # the detection hold: hover, keep the beam
                actions[agent] = held_action(observations[agent], self.config.n_sectors)
                continue
            if self.own_readings:
                self.posterior = self._own[agent]
            others = placed[:index] + placed[index + 1:]
            move, scan, placed[index] = self._act(position, others, powers[index])
            actions[agent] = np.array([move, scan], dtype=np.int64)
        return actions


def uav_readings(observations: dict[str, np.ndarray], agents: list[str], config, distance_fields: list[int]
                 ) -> list[tuple[str, np.ndarray, int, list[float | None]]]:
    """(agent, position in metres, scan action, d̂ in metres or None per field of ``distance_fields``) of every
    UAV that has an observation, from what it observes (docs/model.md §6)."""
    size = np.array([config.map_width, config.map_height], dtype=np.float64)
    readings = []
    for agent in agents:
        if agent not in observations:
            continue
        obs = observations[agent]
        position = np.asarray(obs[[OBS_X, OBS_Y]], dtype=np.float64) * size
        distances = [float(obs[field]) * config.d_max if obs[field] < NOT_DETECTING else None
                     for field in distance_fields]
        readings.append((agent, position, scan_from_feature(obs[OBS_SCAN], config.n_sectors), distances))
    return readings


def choose_move(best: list[tuple[float, int, int, np.ndarray]], position: np.ndarray, mean: np.ndarray,
                approach_distance: float) -> tuple[int, int, np.ndarray]:
    """The searcher's choice (the module docstring) among ``best``, (chance, move, best sector, new position)
    per move with hover first: the move raising the chance most (nearest ``mean`` among ties), else towards
    ``mean`` until within ``approach_distance``, else hover with the best sector."""
    stay = best[0]
    improving = [b for b in best if b[0] > stay[0] + 1e-9]
    if improving:
        chance, move, scan, new = max(improving, key=lambda b: (b[0], -math.dist(b[3], mean)))
        return move, scan, new
    if math.dist(position, mean) > approach_distance:
        chance, move, scan, new = min(best, key=lambda b: math.dist(b[3], mean))
        return move, scan, new
    return HOVER, stay[2], position


class MultiBayesPolicy:
    """``bayes`` with several emitters (docs/model.md §8.1, §11): one :class:`BayesPolicy` posterior per band,
    each updated from its band's readings; the team acts on all of them.

    A UAV holds while a band it detects needs it (the detection hold with several emitters,
    ``envs.contract.holds``, docs/model.md §11). Every other UAV takes the unblocked move whose best sector
    has the highest chance of a detection summed over the bands not yet localized at this step (all bands
    where every one is), and flies towards the nearest band's posterior mean where no move raises it.
    """

    def __init__(self, env, **kwargs):
        if kwargs.get("own_readings"):
            raise ValueError("BayesPolicy.own_readings=True is invalid with several emitters: one emitter only")
        self.config = env.config
        self.agents = list(env.possible_agents)
        self.filters = [BayesPolicy(env, band=band, **kwargs) for band in range(env.config.n_sources)]
        self.approach_distance = self.filters[0].approach_distance
        self.band_hold = band_hold_of(env.config)
        self.reset()

    def reset(self) -> None:
        for band_filter in self.filters:
            band_filter.reset()
        self._steps = 0

    def _weights(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        """1 for each band not localized at this step (at least min_detecting UAVs on it: its n field above the
        hold's bound for min_detecting − 1), all 1 where every band is."""
        cfg = self.config
        _, teams = band_hold_fields(cfg.n_sources)
        any_obs = next(iter(observations.values()))
        localized = any_obs[list(teams)] > band_team_at_most(cfg.n_uavs, cfg.min_detecting - 1)
        return np.where(localized.all(), 1.0, (~localized).astype(np.float64))

    def _act(self, position: np.ndarray, others: list[np.ndarray], weights: np.ndarray) -> tuple[int, int, np.ndarray]:
        """(move, scan, new position) of a UAV that detects nothing: :meth:`BayesPolicy._act` over the bands."""
        best = []
        for k, candidate in self.filters[0]._moves(position, others):
            chances = sum(weight * band_filter.sector_chances(candidate)
                          for weight, band_filter in zip(weights, self.filters) if weight > 0)
            best.append((float(chances.max()), k, int(np.argmax(chances)) + 1, candidate))
        means = [band_filter.mean for weight, band_filter in zip(weights, self.filters) if weight > 0]
        return choose_move(best, position, min(means, key=lambda m: math.dist(position, m)), self.approach_distance)

    def _observe(self, readings: list) -> None:
        """Bayes' rule on every band's posterior from this step's readings (after the walk)."""
        if self._steps > 0:  # the first observations of an episode follow no scan
            for band, band_filter in enumerate(self.filters):
                band_filter.walk()
                for _, position, scan, distances in readings:
                    band_filter.update(position, scan, distances[band])

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        cfg = self.config
        readings = uav_readings(observations, self.agents, cfg, [f.distance_field for f in self.filters])
        self._observe(readings)
        self._steps += 1
        weights = self._weights(observations)
        actions, placed = {}, [position for _, position, _, _ in readings]
        for index, (agent, position, _, _) in enumerate(readings):
            if is_detecting(observations[agent], self.band_hold):  # while a band it detects needs this UAV
                actions[agent] = held_action(observations[agent], cfg.n_sectors)
                continue
            others = placed[:index] + placed[index + 1:]
            move, scan, placed[index] = self._act(position, others, weights)
            actions[agent] = np.array([move, scan], dtype=np.int64)
        return actions


class KnownSourcesPolicy(MultiBayesPolicy):
    """``oracle`` with several emitters (docs/model.md §8, §11): :class:`MultiBayesPolicy`'s planner with every
    posterior on the cell where its emitter truly is, read from the env at every step (privileged, as the
    one-emitter oracle)."""

    def __init__(self, env, **kwargs):
        self.env = env
        super().__init__(env, **kwargs)

    def _observe(self, readings: list) -> None:
        for band_filter, (x, y) in zip(self.filters, self.env.source_positions):
            posterior = np.zeros_like(band_filter.prior)
            posterior[np.argmin(np.hypot(band_filter.cells[:, 0] - x, band_filter.cells[:, 1] - y))] = 1.0
            band_filter.posterior = posterior


def make_bayes_policy(env, **kwargs):
    """``bayes`` for ``env``: :class:`BayesPolicy` with one emitter, :class:`MultiBayesPolicy` with several."""
    return BayesPolicy(env, **kwargs) if env.config.n_sources == 1 else MultiBayesPolicy(env, **kwargs)
