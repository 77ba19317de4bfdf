"""The radiation-search world as arrays over copies: N copies of the city × m UAVs (docs/model.md §1-7).

One world model serves every view of the environment: the PettingZoo ``ParallelEnv``
(``envs.radiation_search``) is the N = 1 view, and the SB3 vector env of ``envs.vec_env`` steps N copies
through one :meth:`World.step` call. Reset, move, sense, reward, observe and trilaterate are array
operations over all copies (the pure functions of ``sensing``, ``rewards``, ``observation`` and
``geometry``, which take any leading shape); a copy's numbers do not depend on how many copies share the
arrays, so every view gives the same episodes for the same seeds.

Two things are not arrays over copies, each for a reason:

* **Random draws.** Every copy owns a ``numpy.random.Generator`` (``rngs[c]``), seeded as
  ``ParallelEnv.reset(seed=...)`` seeds its own, and draws from it exactly what the single env draws, in
  the same order: the start cells and the source at reset, and on noisy scenarios one heading per step for
  the walking source and one shadowing draw per covering beam (one generator call per copy). This keeps
  each copy's stream the stream of a lone env, so the two vector backends agree bit for bit on every
  preset, ``hard`` included.
* **The emitters' bands** (docs/model.md §11): the readings and the trilateration loop over the k emitters (k is
  a handful of bands, each over all copies and UAVs at once); with one emitter the loop runs once and every
  number is the paper model's.
* **The safety rule**, eqs. (8)-(10), is sequential in agent order (a UAV is checked against the UAVs
  already moved this step): it runs agent by agent, each over all copies at once. m is a team, not a batch.

The sensing table ST is a picture aid (``track_sensing_table``, off for training): its per-scan window
update loops over the UAVs that scanned.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium.utils import seeding

from envs.arrays import add_reduce, astype, filled, nonzero_1d, repeat, to_numpy, transposed, world_namespace
from envs.arrays import copy as array_copy
from envs.city import generate_city
from envs.config import RadiationSearchConfig, area_slices
from envs.contract import OBS_SIZE, check_positive_int
from envs.geometry import (
    HEADING_COS,
    HEADING_SIN,
    SectorMasks,
    TrilaterationMemo,
    obstacle_table,
    scan_angle_array,
)
from envs.observation import (
    band_observations,
    coverage_cells,
    scan_memory_features,
    team_bearing_features,
    uav_observations,
    update_coverage_traces,
    update_scan_traces,
    update_team_pool,
)
from envs.radio import band_radios
from envs.rewards import (
    REWARD_COMPONENTS,
    approach_potential,
    key_area_centres,
    potential_shaping,
    reward_components,
    reward_total,
)
from envs.sensing import beam_covers, scan_readings

EMPTY = 0
OBSTACLE = -1
SIGNAL = 5
"""Sensing-table value of the cells on a detecting sector's arc (docs/model.md §3); scanned cells hold 1."""
NO_STEP = -1
"""``first_localized_step`` of a copy that has not localized yet."""
REPLACED_STATE = ("x", "y", "scan", "collided", "detected", "rssi", "distance_estimate", "components", "sources",
                  "team_estimate", "error", "errors", "localized", "localized_sources", "degenerate", "localized_steps",
                  "source_localized_steps", "error_sum", "first_localized_step")
"""The state arrays :meth:`World.step` and :meth:`World.reset` replace by new ones and never write into once a step
has returned them: a reader may keep them as that step's state without copying them (``envs.infos``)."""
_standard_normal = np.random.Generator.standard_normal  # unbound, called once per copy and step


@dataclass
class StepResult:
    """What one :meth:`World.step` returns besides the new state: arrays over (copies, UAVs) or copies."""

    rewards: np.ndarray
    """(N, m) float64, the sum of the reward terms (``World.components``)."""
    truncated: np.ndarray
    """(N,) bool: the copy reached T this step."""


class World:
    """N copies of the radiation-search model (docs/model.md §1-7), their state as arrays.

    :param config: the scenario, one for all copies (one city: the obstacle grid is shared).
    :param n_copies: N.

    State, per copy and UAV (float64 unless said), with k = ``n_sources`` bands (docs/model.md §11; k = 1 is
    the paper's model): ``x``, ``y`` (N, m) positions; ``scan`` (N, m) int, the last scan action;
    ``collided`` (N, m) bool; per band, ``detected``, ``ever_detected`` (N, m, k) bool, ``rssi`` and
    ``distance_estimate`` (N, m, k), NaN while undefined, ``estimate_x``, ``estimate_y`` (N, m, k), the
    UAVs' (x_v, y_v); ``scan_traces`` (N, m, n_sectors); ``components`` (N, m, 7) the last reward terms;
    per copy and emitter: ``sources`` (N, k, 2), ``source_areas`` (N, k, 4), ``n_detecting`` (N, k) int,
    ``localized_sources``, ``degenerate`` (N, k) bool, ``team_estimate`` (N, k, 2) and ``errors`` (N, k),
    NaN while not localized, ``source_localized_steps`` (N, k) int; per copy: ``t`` (N,) int, ``localized``
    (N,) bool (every emitter localized at this step), ``error`` (N,), the emitters' mean error, NaN while
    not localized, and the episode counters ``localized_steps``, ``error_sum`` and ``first_localized_step``
    (``NO_STEP`` until it localizes).
    """

    def __init__(self, config: RadiationSearchConfig, n_copies: int = 1, device: str | None = None):
        check_positive_int(n_copies, "n_copies")
        self.xp = xp = world_namespace(device)
        """The array library of the state: ``numpy``, or torch on ``device`` (``envs.arrays``)."""
        self.device = device
        if device is not None and config.track_sensing_table:
            raise ValueError(f"track_sensing_table=True is invalid with device={device!r}: the sensing table is a "
                             "picture aid of the numpy world; allowed is track_sensing_table=False")
        self.config = config
        self.n_copies = n = int(n_copies)
        self.n_uavs = m = config.n_uavs
        self.n_sources = k = config.n_sources
        self.radios = band_radios(config)
        """One radio model per emitter (docs/model.md §11); ``radio`` is the reference emitter's."""
        self.radio = self.radios[0]
        self.obstacles = generate_city(config)
        self.obstacles.setflags(write=False)
        self._grid = self.obstacles if xp is np else xp.asarray(self.obstacles)
        """The obstacle grid where the state lives (the numpy grid itself for the numpy world)."""
        self._grid_cells = self._grid.reshape(-1)
        """The grid by cell id ``row · map_width + column`` (a view: one index per lookup)."""
        self._obstacle_counts = obstacle_table(self._grid) if config.nlos_db_per_cell > 0 else None
        """Its summed-area table, for the line of sight (``geometry.obstacle_table``)."""
        self.start_cells = self._free_cells(config.patrol_zone)
        if len(self.start_cells) < m:
            raise ValueError(f"RadiationSearchConfig.n_uavs={m} is invalid: the patrol zone has only "
                             f"{len(self.start_cells)} free cells; allowed is n_uavs <= {len(self.start_cells)}")
        self.key_centres = key_area_centres(config.key_areas)
        areas = np.asarray(config.key_areas, dtype=np.float64)
        sizes = (areas[:, 2] - areas[:, 0]) * (areas[:, 3] - areas[:, 1])
        self.area_probabilities = sizes / sizes.sum()
        """A source's key area is drawn with these probabilities, by area (docs/model.md §5)."""
        # Generator.choice(len(areas), p=area_probabilities)'s own table, made once as it makes it at every call:
        # the cumulative sum over its last entry
        cumulative = np.cumsum(self.area_probabilities)
        self._area_cdf = (cumulative / cumulative[-1]).tolist()
        self._area_rows = areas.tolist()
        self._bounds = ((0.0, 0.0), (float(config.map_width), float(config.map_height)))
        self._sectors = (SectorMasks(config.d_max, config.sector_half_angle, config.n_sectors)
                         if config.track_sensing_table else None)
        self._sector_u8 = None if self._sectors is None else self._sectors.masks.astype(np.uint8)
        generators = [seeding.np_random(None) for _ in range(n)]
        self.rngs: list[np.random.Generator] = [rng for rng, _ in generators]
        self.rng_seeds: list[int] = [seed for _, seed in generators]
        """The seed behind each copy's generator (``gymnasium.utils.seeding.np_random``'s second value)."""
        self.sensing_tables = (np.zeros((n, *self.obstacles.shape), dtype=np.uint8)
                               if config.track_sensing_table else None)
        x0, y0, x1, y1 = config.key_areas[0]
        self.sources = xp.tile(np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0]), (n, k, 1))  # until reset() draws
        self.source_areas = xp.tile(areas[0], (n, k, 1))
        self.x = xp.full((n, m), 0.5)
        self.y = xp.full((n, m), 0.5)
        self.scan = xp.zeros((n, m), dtype=xp.int64)
        self.scan_traces = xp.zeros((n, m, config.n_sectors))
        cells = coverage_cells(config.key_areas)
        self.coverage_cells = cells if xp is np else xp.asarray(cells)
        self.coverage_traces = xp.zeros((n, len(cells)))
        """The team coverage (docs/model.md §6), kept only with ``team_coverage`` > 0."""
        self.pooled_x = xp.zeros((n, k))
        self.pooled_y = xp.zeros((n, k))
        self.pooled_seen = xp.zeros((n, k), dtype=xp.bool_)
        """The team's pooled estimate of each emitter (docs/model.md §6), kept only with ``team_bearing``."""
        self._key_centres = xp.asarray(np.asarray(self.key_centres, dtype=np.float64))
        self.detected = xp.zeros((n, m, k), dtype=xp.bool_)
        self.ever_detected = xp.zeros((n, m, k), dtype=xp.bool_)
        self.collided = xp.zeros((n, m), dtype=xp.bool_)
        self.rssi = xp.full((n, m, k), xp.nan)
        self.distance_estimate = xp.full((n, m, k), xp.nan)
        self.estimate_x = xp.full((n, m, k), 0.5)
        self.estimate_y = xp.full((n, m, k), 0.5)
        self.components = xp.zeros((n, m, len(REWARD_COMPONENTS)))
        self.t = xp.zeros(n, dtype=xp.int64)
        self.n_detecting = xp.zeros((n, k), dtype=xp.int64)
        self.localized_sources = xp.zeros((n, k), dtype=xp.bool_)
        self.localized = xp.zeros(n, dtype=xp.bool_)
        self.degenerate = xp.zeros((n, k), dtype=xp.bool_)
        self.team_estimate = xp.full((n, k, 2), xp.nan)
        self.errors = xp.full((n, k), xp.nan)
        self.error = xp.full(n, xp.nan)
        self.source_localized_steps = xp.zeros((n, k), dtype=xp.int64)
        self.localized_steps = xp.zeros(n, dtype=xp.int64)
        self.error_sum = xp.zeros(n)
        self.first_localized_step = xp.full(n, NO_STEP, dtype=xp.int64)
        self.trilaterations = [TrilaterationMemo(n, m, config.gauss_newton_steps, config.degenerate_condition,
                                                 self._bounds, xp) for _ in range(k)]
        """Each emitter's trilateration of every copy, with the copy's last problem remembered (§4)."""
        self._kept_potentials: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._kept_sources_per_uav: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._observation_size = config.observation_size
        # by move action, eq. (4): 0 hovers
        self._move_dx = xp.asarray(np.concatenate([[0.0], config.speed * HEADING_COS]))
        self._move_dy = xp.asarray(np.concatenate([[0.0], config.speed * HEADING_SIN]))
        self._others = xp.asarray(~np.eye(m, dtype=bool))
        self._pairs = tuple(xp.asarray(index) for index in np.triu_indices(m, 1))
        """Every pair of UAVs i < j once, for the safety rule's test of which copies need it in agent order."""
        # 2 v + max(D, √2), with room for the rounding of positions and squares (a wider test is as exact)
        self._interaction_radius2 = ((2.0 * config.speed + max(config.safe_distance, math.sqrt(2.0))) * 1.001) ** 2
        # cos ψ and sin ψ of scan actions 1..n_sectors (§6): numpy's cos and sin give every angle the same floats
        # wherever it sits in an array, so a table lookup is the per-UAV computation, without computing it
        angles = scan_angle_array(config.n_sectors)
        self._scan_cos, self._scan_sin = xp.asarray(np.cos(angles)), xp.asarray(np.sin(angles))

    # ------------------------------------------------------------------ seeding
    def seed(self, seeds: Sequence[int | None], copies: Sequence[int] | None = None) -> None:
        """Give copy ``copies[k]`` the generator ``gymnasium.utils.seeding.np_random(seeds[k])`` (as
        ``ParallelEnv.reset(seed=...)`` does); ``copies`` defaults to all, in order."""
        copies = range(self.n_copies) if copies is None else copies
        for copy, seed in zip(copies, seeds, strict=True):
            self.rngs[copy], self.rng_seeds[copy] = seeding.np_random(seed)

    # -------------------------------------------------------------------- reset
    def _free_cells(self, area) -> np.ndarray:
        rows, cols = area_slices(area, self.config)
        r, c = np.nonzero(~self.obstacles[rows, cols])
        return np.stack([c + cols.start, r + rows.start], axis=1)

    def reset(self, copies: Sequence[int] | np.ndarray | None = None, source_positions: np.ndarray | None = None,
              uav_positions: np.ndarray | None = None) -> None:
        """Start a new episode in ``copies`` (default: all).

        Each copy draws from its own generator, as the single env does (docs/model.md §5): for every emitter in
        turn a key area uniformly by area and a uniform point in it, then m distinct free cells of the patrol
        zone for the UAVs (at cell centres, redrawn until ``safe_distance`` apart). ``source_positions``
        (copies, n_sources, 2) and ``uav_positions`` (copies, m, 2), already checked by the caller, then
        replace the draws (which still happen, so a seed gives the same stream with or without them).
        """
        cfg = self.config
        copies = np.arange(self.n_copies) if copies is None else np.asarray(copies, dtype=np.int64)
        count = len(copies)
        if count == 0:
            return
        sources, source_areas, picked = [], [], []
        area_cdf, area_rows, n_cells = self._area_cdf, self._area_rows, len(self.start_cells)
        for copy in copies.tolist():  # each copy's own generator, in the single env's order
            rng = self.rngs[copy]
            for _ in range(self.n_sources):
                # rng.choice(len(areas), p=probabilities) and rng.uniform(low, high), bit for bit and draw for
                # draw, at a fraction of their per-call cost: choice looks one random() up in its cumulative
                # table (side="right"), uniform is low + (high − low) · random() (tests/test_env.py)
                area = area_rows[bisect_right(area_cdf, rng.random())]
                x0, y0, x1, y1 = area
                source_areas.append(area)
                sources.append((x0 + (x1 - x0) * rng.random(), y0 + (y1 - y0) * rng.random()))
            picks = rng.choice(n_cells, size=self.n_uavs, replace=False)
            if cfg.safe_distance > 1.0:  # distinct cells are >= 1 m apart; a larger D needs redraws
                picks = self._spread_picks(picks, rng)
            picked.append(picks)
        sources = np.array(sources).reshape(count, self.n_sources, 2)
        source_areas = np.array(source_areas).reshape(count, self.n_sources, 4)
        starts = self.start_cells[np.concatenate(picked)].reshape(count, self.n_uavs, 2) + 0.5
        if source_positions is not None:
            sources = np.asarray(source_positions, dtype=np.float64).reshape(count, self.n_sources, 2)
        if uav_positions is not None:
            starts = np.asarray(uav_positions, dtype=np.float64).reshape(count, self.n_uavs, 2)
        sensing_copies = copies
        for name in REPLACED_STATE:  # new arrays for the new episodes: the last step's stay as they were
            setattr(self, name, array_copy(getattr(self, name)))
        if self.xp is not np:  # the draws were made on the host, from each copy's numpy generator
            copies, sources, source_areas, starts = (self.xp.asarray(a) for a in (copies, sources, source_areas,
                                                                                  starts))
        self.sources[copies] = sources
        self.source_areas[copies] = source_areas
        self.x[copies] = starts[..., 0]
        self.y[copies] = starts[..., 1]
        self.estimate_x[copies] = starts[..., 0:1]  # docs/model.md §6: the UAV's own position before any scan
        self.estimate_y[copies] = starts[..., 1:2]
        self.scan[copies] = 0
        self.scan_traces[copies] = 0.0
        self.coverage_traces[copies] = 0.0
        self.pooled_x[copies] = 0.0
        self.pooled_y[copies] = 0.0
        self.pooled_seen[copies] = False
        for flags in (self.detected, self.ever_detected, self.collided):
            flags[copies] = False
        for undefined in (self.rssi, self.distance_estimate, self.team_estimate, self.errors, self.error):
            undefined[copies] = np.nan
        self.components[copies] = 0.0
        self.t[copies] = 0
        self.n_detecting[copies] = 0
        self.localized_sources[copies] = False
        self.localized[copies] = False
        self.degenerate[copies] = False
        self.source_localized_steps[copies] = 0
        self.localized_steps[copies] = 0
        self.error_sum[copies] = 0.0
        self.first_localized_step[copies] = NO_STEP
        if self.sensing_tables is not None:
            self.sensing_tables[sensing_copies] = 0

    def _spread_picks(self, picks: np.ndarray, rng: np.random.Generator, tries: int = 10_000) -> np.ndarray:
        """Redraw start cells until every pair of UAVs is at least ``safe_distance`` apart (docs/model.md §5)."""
        cells = self.start_cells
        d2 = self.config.safe_distance ** 2
        picks = picks.copy()
        for _ in range(tries):
            points = cells[picks].astype(np.float64)
            gaps = ((points[:, None, :] - points[None, :, :]) ** 2).sum(-1)
            np.fill_diagonal(gaps, np.inf)
            close = np.flatnonzero((gaps < d2).any(axis=1))
            if len(close) == 0:
                return picks
            picks[close[-1]] = rng.integers(len(cells))  # a duplicate cell counts as too close: redrawn too
        raise ValueError(f"RadiationSearchConfig.safe_distance={self.config.safe_distance} is invalid for this "
                         f"patrol zone: could not place n_uavs={self.config.n_uavs} UAVs that far apart in {tries} "
                         f"draws; allowed is a smaller distance, or a larger patrol_zone={self.config.patrol_zone}")

    # --------------------------------------------------------------------- step
    def step(self, moves: np.ndarray, scans: np.ndarray) -> StepResult:
        """Advance every copy by one step with the (N, m) integer ``moves`` and ``scans`` (checked by the caller).

        The order is the model's (docs/model.md §2-7): the source walks, the UAVs move (eqs. 4, 8-10), scan
        (eqs. 1, 11-14), the team trilaterates where |V_M| >= min_detecting (eq. 16, §4), the rewards are
        paid (§7), the estimates (x_v, y_v) and the episode counters are updated. With several emitters each
        band is read, detected and trilaterated on its own, and the step is localized when every emitter is
        (docs/model.md §11).
        """
        cfg, xp = self.config, self.xp
        if cfg.source_speed > 0:
            self._move_source()
        shaping = cfg.approach_shaping != 0
        if shaping:
            potentials_before = self._approach_potentials()
        self._resolve_moves(moves)
        self.scan = array_copy(xp.asarray(scans, dtype=xp.int64))
        if cfg.scan_memory > 0:
            update_scan_traces(self.scan_traces, self.scan, cfg.scan_memory)
        source_x, source_y = self._sources_per_uav()
        covered = beam_covers(self.x[..., None], self.y[..., None], self.scan[..., None], source_x, source_y, cfg)
        shadowing = self._draw_shadowing(covered) if cfg.shadowing_sigma_db > 0 else None
        readings = [scan_readings(self.x, self.y, covered[..., band], source_x[..., band], source_y[..., band], radio,
                                  cfg, self._grid, None if shadowing is None else shadowing[..., band],
                                  self._obstacle_counts)
                    for band, radio in enumerate(self.radios)]  # every band of the scan (docs/model.md §11)
        if self.n_sources == 1:  # the band's new arrays themselves, with a band axis
            self.rssi, self.distance_estimate = (reading[..., None] for reading in readings[0])
        else:
            self.rssi, self.distance_estimate = (xp.stack(band, axis=-1) for band in zip(*readings))
        detected = ~xp.isnan(self.distance_estimate)  # i in V_M(t) of each band, eq. (13)
        if cfg.team_coverage > 0:
            update_coverage_traces(self.coverage_traces, self.x, self.y, self.scan, detected.any(axis=-1),
                                   self.coverage_cells, cfg)
        n_detecting = add_reduce(xp, detected, axis=1)
        localized_sources = n_detecting >= cfg.min_detecting  # I(t) of each emitter, eq. (16)
        localized = localized_sources[:, 0] if self.n_sources == 1 else localized_sources.all(axis=1)
        approach = (potential_shaping(potentials_before, self._approach_potentials(), cfg.shaping_gamma)
                    if shaping else 0.0)
        self.components = reward_components(detected, self.detected, self.ever_detected,
                                            localized_sources[:, None, :], self.collided, self.distance_estimate,
                                            cfg, approach)
        rewards = reward_total(self.components)
        self.ever_detected |= detected
        self._update_estimates(detected, localized_sources)
        if cfg.team_bearing:
            update_team_pool(self.pooled_x, self.pooled_y, self.pooled_seen, detected, self.estimate_x,
                             self.estimate_y)
        self.detected = detected
        self.n_detecting = n_detecting
        if self.sensing_tables is not None:
            self._update_sensing_tables(detected)
        self.t += 1
        self.localized_sources = localized_sources
        self.localized = localized
        mean_error = self.errors[:, 0] if self.n_sources == 1 else self.errors.mean(axis=1)  # the emitters' mean (§11)
        self.error = xp.where(localized, mean_error, xp.nan)
        # the episode counters as new arrays (REPLACED_STATE); a copy that did not localize adds 0 to its sum
        self.source_localized_steps = self.source_localized_steps + localized_sources
        self.localized_steps = self.localized_steps + localized
        self.error_sum = self.error_sum + xp.where(localized, self.error, 0.0)
        self.first_localized_step = xp.where(localized & (self.first_localized_step == NO_STEP), self.t,
                                             self.first_localized_step)
        return StepResult(rewards=rewards, truncated=self.t >= cfg.max_steps)

    def _sources_per_uav(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, m, k) x and y of each copy's emitters, one row per UAV: each UAV's own copy of its team's sources,
        contiguous, so that numpy's loops over them run over every UAV of every copy at once (a broadcast
        (N, 1, k) would loop over teams of a few UAVs). Kept while ``sources`` is the same array: it is a new
        one whenever the emitters move or a reset draws them (``REPLACED_STATE``)."""
        kept = self._kept_sources_per_uav
        if kept is None or kept[0] is not self.sources:
            columns = (repeat(self.xp, self.sources[:, None, :, axis], self.n_uavs, axis=1) for axis in (0, 1))
            kept = self._kept_sources_per_uav = (self.sources, *columns)
        return kept[1], kept[2]

    def _move_source(self) -> None:
        """Random walk at ``source_speed`` m/step, reflected back inside its key area (docs/model.md §5); every
        emitter walks, one heading each, drawn in emitter order."""
        xp = self.xp
        # U[0, 2π) per emitter from each copy's generator: 2π · random() is bit for bit numpy's uniform(0, 2π)
        # (its low + (high − low) · u with low 0), at a third of its per-call cost; one call per copy
        if self.n_sources == 1:
            headings = (2.0 * math.pi) * np.fromiter(map(np.random.Generator.random, self.rngs), np.float64,
                                                    count=self.n_copies)[:, None]
        else:
            headings = (2.0 * math.pi) * np.array([rng.random(self.n_sources) for rng in self.rngs])
        step_x = self.config.source_speed * np.cos(headings)  # on the host, where the headings were drawn
        step_y = self.config.source_speed * np.sin(headings)
        if xp is not np:
            step_x, step_y = xp.asarray(step_x), xp.asarray(step_y)
        x0, y0, x1, y1 = (self.source_areas[..., side] for side in range(4))
        x = self.sources[..., 0] + step_x
        y = self.sources[..., 1] + step_y
        x = xp.where(x < x0, 2 * x0 - x, xp.where(x > x1, 2 * x1 - x, x))
        y = xp.where(y < y0, 2 * y0 - y, xp.where(y > y1, 2 * y1 - y, y))
        self.sources = xp.stack([xp.minimum(xp.maximum(x, x0), x1), xp.minimum(xp.maximum(y, y0), y1)], axis=-1)

    def _draw_shadowing(self, covered: np.ndarray) -> np.ndarray:
        """N(0, σ²) dB for every covering beam and band (``covered`` (N, m, k)), drawn from its copy's generator in
        agent order, then band order (docs/model.md §2, §11); on the host, then put where the state lives."""
        covered = to_numpy(covered)
        shadowing = np.zeros(covered.shape)
        sigma, rngs = self.config.shadowing_sigma_db, self.rngs
        counts = covered.sum(axis=(1, 2))
        rows = np.flatnonzero(counts)
        if len(rows):  # a boolean mask enumerates (copy, agent, band) in that order: each copy's draws in a row
            standard = np.concatenate([_standard_normal(rngs[row], count)
                                       for row, count in zip(rows.tolist(), counts[rows].tolist())])
            # Generator.normal(0, σ, size) is 0 + σ·z of these draws, bit for bit (tests/test_env.py), at less
            # per-call cost: one call per copy and step
            shadowing[covered] = 0.0 + sigma * standard
        return shadowing if self.xp is np else self.xp.asarray(shadowing)

    def _resolve_moves(self, moves: np.ndarray) -> None:
        """Kinematics, eq. (4), and the safety rule, eqs. (8)-(10), in agent order (docs/model.md §3).

        A move is blocked when it leaves the map, enters an obstacle or another UAV's cell, or comes closer
        than D to a UAV (checked against the positions already resolved this step). Where no two UAVs are
        close enough for one's target to come near the other's position or target (the common case), the order
        cannot matter and every UAV of those copies is resolved at once; the copies left go through the rule
        agent by agent, each agent over all of those copies at once.
        """
        cfg, xp = self.config, self.xp
        width, height = cfg.map_width, cfg.map_height
        d2 = cfg.safe_distance ** 2
        xs, ys = self.x, self.y  # the positions before the moves (REPLACED_STATE: new arrays take the new ones)
        moves = xp.asarray(moves, dtype=xp.int64)
        moving = moves != 0
        nx = xs + self._move_dx[moves]  # eq. (4); a hover adds 0.0, which leaves every position as it is
        ny = ys + self._move_dy[moves]
        outside = ~((0.0 <= nx) & (nx < width) & (0.0 <= ny) & (ny < height))  # eq. (10)
        col = astype(xp.minimum(xp.maximum(nx, 0), width - 1), xp.int64)
        row = astype(xp.minimum(xp.maximum(ny, 0), height - 1), xp.int64)
        # one id per cell (equal ids, equal column and row, the grid's flat index): the UAVs' and their targets'
        cell = astype(ys, xp.int64) * width + astype(xs, xp.int64)
        target_cell = row * width + col
        static = moving & (outside | self._grid_cells[target_cell])
        others = self._others
        # Order can matter only between UAVs within two moves and the rule's reach of each other: a target is
        # within v of its UAV, and the rule looks at another UAV's position or target closer than D, or in the
        # same cell (closer than √2). Copies with such a pair (a few) go through the rule in agent order below;
        # in the others no move is blocked by another UAV, and all are resolved at once. The test is a superset
        # of the exact one (a flagged copy gets the same answer from the rule), so one squared distance per pair
        # of UAVs (m (m − 1) / 2 rows of copies) replaces the (m, m) tests of targets against points.
        from_x, from_y = transposed(xs), transposed(ys)  # (m, N): the loops run over the copies
        first, second = self._pairs
        gap_x = from_x[first] - from_x[second]
        gap_y = from_y[first] - from_y[second]
        interacting = (gap_x * gap_x + gap_y * gap_y < self._interaction_radius2).any(axis=0)
        go = moving & ~static
        self.collided = array_copy(static)
        moved = go & ~interacting[:, None]
        self.x = xs = xp.where(moved, nx, xs)
        self.y = ys = xp.where(moved, ny, ys)
        rows = nonzero_1d(xp, interacting)
        if len(rows) == 0:
            return
        if xp is np and len(rows) <= self.FEW_COPIES_IN_ORDER:
            self._resolve_in_order_by_copy(rows, nx, ny, moving, static, cell, target_cell, d2)
            return
        for i in range(self.n_uavs):  # UAVs close together: the rule in agent order, over those copies at once
            other = others[i]
            target_x, target_y = nx[rows, i], ny[rows, i]
            same_cell = (cell[rows][:, other] == target_cell[rows, i][:, None]).any(axis=1)
            too_close = (((target_x[:, None] - xs[rows][:, other]) ** 2
                          + (target_y[:, None] - ys[rows][:, other]) ** 2) < d2).any(axis=1)
            trying = moving[rows, i]
            blocked = static[rows, i] | same_cell | too_close
            self.collided[rows, i] = trying & blocked
            going = rows[trying & ~blocked]
            xs[going, i], ys[going, i] = nx[going, i], ny[going, i]
            cell[going, i] = target_cell[going, i]

    FEW_COPIES_IN_ORDER = 8
    """Up to this many copies needing the safety rule in agent order are resolved one by one in Python floats
    (:meth:`_resolve_in_order_by_copy`); more, agent by agent over those copies at once. The answers are the same."""

    def _resolve_in_order_by_copy(self, rows, nx, ny, moving, static, cell, target_cell, d2: float) -> None:
        """The safety rule in agent order (eqs. 8-10) for a few copies ``rows``, one copy at a time, in Python
        floats: the same tests as the loop over agents (a square is ``d · d`` there too, numpy's ``d ** 2``), without
        its dozen numpy calls per agent on arrays of a copy or two."""
        m = self.n_uavs
        for row in rows.tolist():
            xs, ys, cells = self.x[row].tolist(), self.y[row].tolist(), cell[row].tolist()
            to_x, to_y, to_cell = nx[row].tolist(), ny[row].tolist(), target_cell[row].tolist()
            trying, blocked_by_map = moving[row].tolist(), static[row].tolist()
            collided = [False] * m
            for i in range(m):
                if not trying[i]:
                    continue
                tx, ty, tc = to_x[i], to_y[i], to_cell[i]
                blocked = blocked_by_map[i] or any(
                    j != i and (cells[j] == tc or (tx - xs[j]) * (tx - xs[j]) + (ty - ys[j]) * (ty - ys[j]) < d2)
                    for j in range(m))
                if blocked:
                    collided[i] = True
                else:
                    xs[i], ys[i], cells[i] = tx, ty, tc
            self.x[row], self.y[row], self.collided[row] = xs, ys, collided

    def _approach_potentials(self) -> np.ndarray:
        """Φ of every UAV for the approach shaping (docs/model.md §7.2). The last answer is kept with the
        positions it was computed at: the step's Φ(s) is the previous step's Φ(s') unless a reset moved UAVs."""
        cfg, xp = self.config, self.xp
        kept = self._kept_potentials
        if kept is not None and xp.array_equal(kept[0], self.x) and xp.array_equal(kept[1], self.y):
            return kept[2]
        potentials = approach_potential(self.x, self.y, self._key_centres, cfg.approach_shaping, cfg.d_max)
        self._kept_potentials = (array_copy(self.x), array_copy(self.y), potentials)
        return potentials

    def _update_estimates(self, detected: np.ndarray, localized: np.ndarray) -> None:
        """Trilaterate each emitter where the team localizes it (§4), then every UAV's (x_v, y_v) of each band's
        most recent effective scan (docs/model.md §6, §11): the team's estimate where it localized, else a
        detecting UAV's own ``p + d̂·[cos ψ, sin ψ]``; kept inside the map. ``detected`` (N, m, k),
        ``localized`` (N, k)."""
        cfg, xp = self.config, self.xp
        self.team_estimate = filled(xp, (self.n_copies, self.n_sources, 2), xp.nan)
        self.errors = filled(xp, (self.n_copies, self.n_sources), xp.nan)
        self.degenerate = xp.zeros((self.n_copies, self.n_sources), dtype=xp.bool_)
        heading = xp.maximum(self.scan, 1) - 1
        ranged = xp.where(detected, self.distance_estimate, 0.0)  # d̂ where detected (never NaN there)
        ex = xp.where(detected, self.x[..., None] + ranged * self._scan_cos[heading][..., None], self.estimate_x)
        ey = xp.where(detected, self.y[..., None] + ranged * self._scan_sin[heading][..., None], self.estimate_y)
        for band in range(self.n_sources):
            if not localized[:, band].any():
                continue
            team = nonzero_1d(xp, localized[:, band])
            estimate, degenerate = self.trilaterations[band].solve(
                team, xp.stack([self.x[team], self.y[team]], axis=-1), ranged[team, :, band], detected[team, :, band])
            self.team_estimate[team, band] = estimate
            self.degenerate[team, band] = degenerate
            self.errors[team, band] = xp.hypot(estimate[:, 0] - self.sources[team, band, 0],
                                               estimate[:, 1] - self.sources[team, band, 1])
            ex[team, :, band] = estimate[:, 0:1]
            ey[team, :, band] = estimate[:, 1:2]
        self.estimate_x = xp.minimum(xp.maximum(ex, 0.0), float(cfg.map_width))
        self.estimate_y = xp.minimum(xp.maximum(ey, 0.0), float(cfg.map_height))

    def _update_sensing_tables(self, detected: np.ndarray) -> None:
        """ST: active sectors become >= 1; a detecting sector's arc at d̂ ± 10 m becomes 5 (docs/model.md §3), on
        every band the UAV detects."""
        cfg = self.config
        sectors = self._sectors
        for copy, i in zip(*np.nonzero(self.scan)):
            scan = int(self.scan[copy, i])
            rows, cols, mrows, mcols = sectors.sector_window(scan - 1, int(self.x[copy, i]), int(self.y[copy, i]),
                                                             cfg.map_width, cfg.map_height)
            view = self.sensing_tables[copy][rows, cols]
            np.maximum(view, self._sector_u8[scan - 1][mrows, mcols], out=view)
            for band in np.flatnonzero(detected[copy, i]):
                arc = (np.abs(sectors.distance[mrows, mcols] - self.distance_estimate[copy, i, band])
                       <= cfg.arc_halfwidth)
                arc &= sectors.masks[scan - 1][mrows, mcols]
                view[arc] = SIGNAL

    # ---------------------------------------------------------------- observing
    def observations(self) -> np.ndarray:
        """(N, m, observation_size) float32: every UAV's observation (docs/model.md §6), the band blocks with
        several emitters (§11), the scan memory last."""
        cfg = self.config
        time_step = self.t[:, None]
        if self.n_sources == 1:
            paper = uav_observations(self.x, self.y, self.scan, self.detected[..., 0], self.distance_estimate[..., 0],
                                     self.estimate_x[..., 0], self.estimate_y[..., 0], time_step,
                                     self.n_detecting[:, None, 0], cfg)
            bands = None
        else:
            paper, bands = band_observations(self.x, self.y, self.scan, self.detected, self.distance_estimate,
                                             self.estimate_x, self.estimate_y, time_step, cfg)
        if self._observation_size == OBS_SIZE:  # no band blocks and no option: the paper's 9 floats
            return paper
        observations = self.xp.empty((self.n_copies, self.n_uavs, self._observation_size), dtype=self.xp.float32)
        observations[..., :OBS_SIZE] = paper
        end = OBS_SIZE
        if bands is not None:
            end += bands.shape[-1]
            observations[..., OBS_SIZE:end] = bands
        if cfg.scan_memory > 0:
            observations[..., end:end + cfg.n_sectors] = scan_memory_features(self.scan_traces, self.scan)
            end += cfg.n_sectors
        if cfg.team_coverage > 0:  # the same for every UAV of a copy: shared over the team link
            observations[..., end:end + len(self.coverage_cells)] = self.coverage_traces[:, None, :]
            end += len(self.coverage_cells)
        if cfg.team_bearing:  # the team's pooled estimate, shared over the team link, seen from each UAV
            observations[..., end:] = team_bearing_features(self.x, self.y, self.scan, self.pooled_x, self.pooled_y,
                                                            self.pooled_seen, self._key_centres, cfg)
        return observations

    def position_table(self, copy: int) -> np.ndarray:
        """PT of one copy (int16): 0 free, −1 obstacle, i + 1 the cell of UAV i (docs/model.md §1)."""
        table = np.where(self.obstacles, OBSTACLE, EMPTY).astype(np.int16)
        x, y = to_numpy(self.x[copy]), to_numpy(self.y[copy])
        table[y.astype(np.int64), x.astype(np.int64)] = np.arange(1, self.n_uavs + 1)
        return table

    def radiation_table(self, copy: int) -> np.ndarray:
        """RT of one copy (float32 dBm): eq. (1) at every cell centre for its source now; with several emitters
        the strongest band's power at each cell (docs/model.md §11)."""
        cfg = self.config
        table = None
        for (source_x, source_y), radio in zip(to_numpy(self.sources[copy]).tolist(), self.radios):
            xs = np.arange(cfg.map_width, dtype=np.float32) + 0.5 - np.float32(source_x)
            ys = np.arange(cfg.map_height, dtype=np.float32) + 0.5 - np.float32(source_y)
            band = radio.table(np.hypot(xs[None, :], ys[:, None]))
            table = band if table is None else np.maximum(table, band)
        return table
