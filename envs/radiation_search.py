"""The radiation-search environment of Chen et al. (Drones 2025, 9(3), 216) as a PettingZoo ParallelEnv.

A team of ``m`` red UAVs searches a city for one blue radio source hovering (or walking)
in a key protection area. Each step every UAV picks ``(move, scan)`` from
``MultiDiscrete([9, 9])``; when three or more UAVs detect the source at once it is
trilaterated and the step counts as localized, ``I(t) = 1`` (eq. 16). docs/model.md §1-7
are the model; every formula below cites its equation or section of docs/model.md.

Choices the paper leaves open, made here and documented in the README:

* A UAV's RSSI is eq. (1) at its exact (continuous) position; RT holds the same function
  at cell centres. Noise-free ranging is therefore exact and the localization error is 0.
* RT is computed lazily: at most once per episode while the source hovers (on the first
  read of :attr:`radiation_table`), again only after the source moved.
* A cell holds at most one UAV: a move into a cell already holding another UAV is blocked
  like a move closer than ``D``, so ``position_table`` always shows every UAV.
* ``rssi`` in infos is None while the sensor is off or the source is outside the beam;
  ``distance_est``, ``estimate``, ``error`` and ``episode_mean_error`` are None while
  undefined (None rather than NaN so that equal episodes have equal infos).
* The trilateration estimate is kept inside the map and its Gauss-Newton steps are
  backtracked (docs/model.md §4 says neither): with noisy ranges and near-collinear UAVs the plain
  method can put the estimate kilometres away.
* The team link shares ``n = |V_M|`` and, when the team trilaterates, the estimate: every
  UAV's ``(x_v, y_v)`` becomes the trilateration; a detecting UAV outside a localized step
  uses its own ``p + d̂·[cos ψ, sin ψ]`` (docs/model.md §6).
"""

from __future__ import annotations

import difflib
import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from envs.city import area_slices, generate_city
from envs.config import RadiationSearchConfig, make_config
from envs.contract import ACTION_NVEC, N_HEADINGS, N_MOVES, N_SCANS, OBS_SIZE
from envs.geometry import HEADINGS, UNIT_VECTORS, SectorMasks, trilaterate
from envs.observation import scan_memory_features, uav_observation, update_scan_trace
from envs.radio import RadioModel
from envs.rewards import REWARD_COMPONENTS, approach_potential, key_area_centres, potential_shaping, reward_components
from envs.sensing import scan_reading

RESET_OPTIONS = ("uav_positions", "source_position")

EMPTY = 0
OBSTACLE = -1
SCANNED = 1
SIGNAL = 5


class RadiationSearchEnv(ParallelEnv):
    """Multi-UAV search and trilateration of a radio source in a city (PettingZoo ParallelEnv).

    :param render_mode: ``None``, ``"rgb_array"`` (a Figure 5-style frame) or ``"human"``.
    :param config: a :class:`RadiationSearchConfig`; if given, ``kwargs`` override its fields.
    :param kwargs: ``scenario=`` (``paper``, ``easy``, ``hard``) and any config field.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "name": "radiation_search_v0",
                "render_fps": 10, "is_parallelizable": True}

    def __init__(self, render_mode: str | None = None, config: RadiationSearchConfig | None = None,
                 **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is invalid: allowed are None, "
                             f"{self.metadata['render_modes']}")
        if config is None:
            config = make_config(**kwargs)
        elif kwargs:
            config = make_config(**{**config.to_kwargs(), **kwargs})
        self.config = config
        self.render_mode = render_mode
        m = config.n_uavs
        self.possible_agents = [f"uav_{i}" for i in range(m)]
        self.agents: list[str] = []
        self.agent_name_mapping = {name: i for i, name in enumerate(self.possible_agents)}
        self._obs_space = spaces.Box(0.0, 1.0, (config.observation_size,), np.float32)
        self._observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self._action_spaces = {a: spaces.MultiDiscrete(list(ACTION_NVEC)) for a in self.possible_agents}
        self.state_space = spaces.Box(0.0, 1.0, (config.observation_size * m,), np.float32)

        self.radio = RadioModel(config.transmit_power_dbm, config.frequency_hz, config.path_loss_exponent,
                                config.d_max)
        self.obstacles = generate_city(config)
        self.obstacles.setflags(write=False)
        self._base_table = np.where(self.obstacles, OBSTACLE, EMPTY).astype(np.int16)
        self._start_cells = self._free_cells(config.patrol_zone)
        if len(self._start_cells) < m:
            raise ValueError(f"RadiationSearchConfig.n_uavs={m} is invalid: the patrol zone has only "
                             f"{len(self._start_cells)} free cells; allowed is n_uavs <= {len(self._start_cells)}")
        self._sectors = SectorMasks(config.d_max, config.beam_half_angle) if config.track_sensing_table else None
        self._sector_u8 = None if self._sectors is None else self._sectors.masks.astype(np.uint8)
        self._key_centres = key_area_centres(config.key_areas)

        self.np_random, self.np_random_seed = seeding.np_random(None)
        self._position_table = self._base_table.copy()
        self._sensing_table = np.zeros(self.obstacles.shape, dtype=np.uint8)
        self._radiation_table: np.ndarray | None = None
        self._renderer = None
        self._reset_state()

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ tables
    @property
    def position_table(self) -> np.ndarray:
        """PT (int16, read-only view): 0 free, −1 obstacle, i + 1 the cell of UAV i (docs/model.md §1)."""
        view = self._position_table.view()
        view.setflags(write=False)
        return view

    @property
    def sensing_table(self) -> np.ndarray:
        """ST (uint8, read-only view): 0 never scanned, 1 scanned, 5 source signal there (docs/model.md §1, 3)."""
        view = self._sensing_table.view()
        view.setflags(write=False)
        return view

    @property
    def radiation_table(self) -> np.ndarray:
        """RT (float32 dBm, read-only): eq. (1) at every cell centre; computed on first read each episode."""
        if self._radiation_table is None:
            cfg = self.config
            xs = np.arange(cfg.map_width, dtype=np.float32) + 0.5 - np.float32(self._source[0])
            ys = np.arange(cfg.map_height, dtype=np.float32) + 0.5 - np.float32(self._source[1])
            self._radiation_table = self.radio.table(np.hypot(xs[None, :], ys[:, None]))
            self._radiation_table.setflags(write=False)
        return self._radiation_table

    @property
    def source_position(self) -> tuple[float, float]:
        return self._source

    @property
    def uav_positions(self) -> np.ndarray:
        """(m, 2) float array of the UAVs' continuous positions (x, y)."""
        return np.array([self._x, self._y], dtype=np.float64).T

    @property
    def trajectories(self) -> list[list[tuple[float, float]]]:
        return self._trajectories

    @property
    def time_step(self) -> int:
        return self._t

    def state(self) -> np.ndarray:
        """Global state for centralized critics: all local observations concatenated (docs/model.md §6)."""
        return self._observations_array().reshape(-1)

    # ---------------------------------------------------------------- episode
    def _free_cells(self, area) -> np.ndarray:
        rows, cols = area_slices(area, self.config)
        r, c = np.nonzero(~self.obstacles[rows, cols])
        return np.stack([c + cols.start, r + rows.start], axis=1)

    def _reset_state(self) -> None:
        m = self.config.n_uavs
        x0, y0, x1, y1 = self.config.key_areas[0]
        self._source = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)  # placeholder until reset() draws it
        self._source_area = (x0, y0, x1, y1)
        self._x = [0.5] * m
        self._y = [0.5] * m
        self._scan = [0] * m
        self._scan_trace = np.zeros((m, N_HEADINGS))  # docs/model.md §6: the optional scan memory
        self._detected = [False] * m
        self._ever_detected = [False] * m
        self._collided = [False] * m
        self._rssi: list[float | None] = [None] * m
        self._distance_est: list[float | None] = [None] * m
        self._estimate_x = [0.5] * m
        self._estimate_y = [0.5] * m
        self._components = [dict.fromkeys(REWARD_COMPONENTS, 0.0) for _ in range(m)]
        self._n_detecting = 0
        self._team: dict[str, Any] = {}
        self._t = 0
        self._trajectories: list[list[tuple[float, float]]] = [[] for _ in range(m)]
        self._localized_steps = 0
        self._error_sum = 0.0
        self._first_localized_step: int | None = None

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` may place the team and the source for analysis or tests:
        ``{"uav_positions": [(x, y), ...], "source_position": (x, y)}`` (random draws still happen,
        so a seed gives the same stream with or without them)."""
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        cfg = self.config
        rng = self.np_random
        self.agents = list(self.possible_agents)
        self._reset_state()
        # Source: a key area uniformly by area, then a uniform point in it (docs/model.md §5).
        areas = np.asarray(cfg.key_areas, dtype=np.float64)
        sizes = (areas[:, 2] - areas[:, 0]) * (areas[:, 3] - areas[:, 1])
        area = areas[rng.choice(len(areas), p=sizes / sizes.sum())]
        self._source_area = tuple(area)
        self._source = (float(rng.uniform(area[0], area[2])), float(rng.uniform(area[1], area[3])))
        self._radiation_table = None
        # UAVs: distinct free cells of the patrol zone, at cell centres, so >= 1 m apart (docs/model.md §5).
        picks = rng.choice(len(self._start_cells), size=cfg.n_uavs, replace=False)
        if cfg.safe_distance > 1.0:  # distinct cells are >= 1 m apart; a larger D needs redraws
            picks = self._spread_picks(picks, rng)
        starts = [(float(c) + 0.5, float(r) + 0.5) for c, r in self._start_cells[picks]]
        options = options or {}
        for key in sorted(set(options) - set(RESET_OPTIONS)):
            close = difflib.get_close_matches(key, RESET_OPTIONS, n=1, cutoff=0.8)
            if close:  # a misspelling of an option this env reads: refused, not silently ignored
                raise ValueError(f"reset option {key!r} is unknown: did you mean {close[0]!r}? allowed are "
                                 f"{list(RESET_OPTIONS)}")
            gymnasium.logger.warn(f"reset option {key!r} is not one this env reads ({list(RESET_OPTIONS)}); ignored")
        if options.get("source_position") is not None:
            self._source = self._checked_point(options["source_position"], "source_position")
            if self.obstacles[int(self._source[1]), int(self._source[0])]:
                raise ValueError(f"reset option source_position={self._source} is inside a building: the source "
                                 "must be in a free cell")
        if options.get("uav_positions") is not None:
            starts = self._checked_uav_positions(options["uav_positions"])
        self._position_table = self._base_table.copy()
        for i, (x, y) in enumerate(starts):
            self._x[i], self._y[i] = x, y
            self._position_table[int(y), int(x)] = i + 1
            self._trajectories[i].append((x, y))
        self._estimate_x = list(self._x)  # docs/model.md §6: the UAV's own position before any scan
        self._estimate_y = list(self._y)
        self._sensing_table = np.zeros(self.obstacles.shape, dtype=np.uint8)
        self._team = {**self._team_info(None), **self._episode_info()}
        observations = self._observations()
        infos = self._infos()
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def _spread_picks(self, picks: np.ndarray, rng: np.random.Generator, tries: int = 10_000) -> np.ndarray:
        """Redraw start cells until every pair of UAVs is at least ``safe_distance`` apart (docs/model.md §5)."""
        cells = self._start_cells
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
                         f"patrol zone: could not place n_uavs={self.config.n_uavs} UAVs that far apart")

    def _checked_point(self, point, name: str) -> tuple[float, float]:
        cfg = self.config
        x, y = (float(v) for v in point)
        if not (0 <= x < cfg.map_width and 0 <= y < cfg.map_height):
            raise ValueError(f"reset option {name}={point!r} is outside the map: 0 <= x < {cfg.map_width}, "
                             f"0 <= y < {cfg.map_height}")
        return x, y

    def _checked_uav_positions(self, positions) -> list[tuple[float, float]]:
        """Validate user-placed start positions: in the map, free cells, distinct cells, >= D apart."""
        cfg = self.config
        points = [self._checked_point(p, "uav_positions") for p in positions]
        if len(points) != cfg.n_uavs:
            raise ValueError(f"reset option uav_positions has {len(points)} positions: n_uavs={cfg.n_uavs} needed")
        cells = {(int(x), int(y)) for x, y in points}
        for i, (x, y) in enumerate(points):
            if self.obstacles[int(y), int(x)]:
                raise ValueError(f"reset option uav_positions puts uav_{i} at {(x, y)} inside a building")
        if len(cells) != len(points):
            raise ValueError("reset option uav_positions must put every UAV in its own cell")
        for i in range(len(points)):
            for j in range(i):
                if math.dist(points[i], points[j]) < cfg.safe_distance:
                    raise ValueError(f"reset option uav_positions puts uav_{j} and uav_{i} closer than "
                                     f"safe_distance={cfg.safe_distance}")
        return points

    # ------------------------------------------------------------------- step
    def _parse_actions(self, actions: dict) -> list[tuple[int, int]]:
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict {{agent: (move, scan)}} over {self.agents}, "
                            f"got {type(actions).__name__}")
        if len(actions) != len(self.agents) or any(a not in actions for a in self.agents):
            missing = [a for a in self.agents if a not in actions]
            extra = [a for a in actions if a not in self.agent_name_mapping]
            raise ValueError(f"actions must have exactly one entry per live agent {self.agents}; "
                             f"missing {missing}, unknown {extra}")
        parsed = []
        for agent in self.agents:
            action = np.asarray(actions[agent])
            if action.shape != (2,):
                raise ValueError(f"action of {agent} must have shape (2,) = (move, scan), got shape {action.shape}")
            if action.dtype.kind not in "iu":
                raise TypeError(f"action of {agent} must be integers (MultiDiscrete([9, 9])), "
                                f"got dtype {action.dtype}")
            move, scan = int(action[0]), int(action[1])
            if not (0 <= move < N_MOVES and 0 <= scan < N_SCANS):
                raise ValueError(f"action of {agent} = ({move}, {scan}) is out of range: "
                                 f"move in 0..{N_MOVES - 1}, scan in 0..{N_SCANS - 1}")
            parsed.append((move, scan))
        return parsed

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        parsed = self._parse_actions(actions)
        cfg = self.config
        m = cfg.n_uavs
        if cfg.source_speed > 0:
            self._move_source()
        potentials_before = self._approach_potentials()
        self._resolve_moves(parsed)
        sx, sy = self._source
        radio = self.radio
        rng = self.np_random
        previously = self._detected
        detected = [False] * m
        for i in range(m):
            scan = parsed[i][1]
            self._scan[i] = scan
            if cfg.scan_memory > 0:
                update_scan_trace(self._scan_trace[i], scan, cfg.scan_memory)
            self._rssi[i], self._distance_est[i] = scan_reading(self._x[i], self._y[i], scan, sx, sy, radio, cfg,
                                                                self.obstacles, rng)
            detected[i] = self._distance_est[i] is not None  # i in V_M(t), eq. (13)
        n_detecting = sum(detected)
        localized = n_detecting >= cfg.min_detecting  # I(t), eq. (16)
        result = None
        if localized:
            idx = [i for i in range(m) if detected[i]]
            result = trilaterate(np.array([(self._x[i], self._y[i]) for i in idx]),
                                 np.array([self._distance_est[i] for i in idx]),
                                 cfg.gauss_newton_steps, cfg.degenerate_condition,
                                 bounds=((0.0, 0.0), (float(cfg.map_width), float(cfg.map_height))))
        rewards = self._rewards(detected, previously, localized, potentials_before)
        self._update_estimates(detected, result)
        self._detected = detected
        self._n_detecting = n_detecting
        if self._sectors is not None:
            self._update_sensing_table(detected)
        self._t += 1
        self._team = self._team_info(result)
        if localized:
            self._localized_steps += 1
            self._error_sum += self._team["error"]
            if self._first_localized_step is None:
                self._first_localized_step = self._t
        self._team.update(self._episode_info())
        observations = self._observations()
        infos = self._infos()
        truncated = self._t >= cfg.max_steps
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, truncated)
        if truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _move_source(self) -> None:
        """Random walk at ``source_speed`` m/step, reflected back inside its key area (docs/model.md §5)."""
        x0, y0, x1, y1 = self._source_area
        heading = float(self.np_random.uniform(0.0, 2.0 * math.pi))
        x = self._source[0] + self.config.source_speed * math.cos(heading)
        y = self._source[1] + self.config.source_speed * math.sin(heading)
        x = 2 * x0 - x if x < x0 else (2 * x1 - x if x > x1 else x)
        y = 2 * y0 - y if y < y0 else (2 * y1 - y if y > y1 else y)
        self._source = (min(max(x, x0), x1), min(max(y, y0), y1))
        self._radiation_table = None

    def _resolve_moves(self, parsed: list[tuple[int, int]]) -> None:
        """Kinematics, eq. (4), and the safety rule, eqs. (8)-(10), in agent order (docs/model.md §3)."""
        cfg = self.config
        width, height = cfg.map_width, cfg.map_height
        d2 = cfg.safe_distance ** 2
        table = self._position_table
        xs, ys = self._x, self._y
        m = cfg.n_uavs
        for i in range(m):
            move = parsed[i][0]
            self._collided[i] = False
            if move == 0:
                continue  # hover, v = 0
            cos_phi, sin_phi = UNIT_VECTORS[move - 1]
            nx, ny = xs[i] + cfg.speed * cos_phi, ys[i] + cfg.speed * sin_phi
            blocked = not (0.0 <= nx < width and 0.0 <= ny < height)  # eq. (10)
            if not blocked:
                cell = table[int(ny), int(nx)]
                blocked = cell != EMPTY and cell != i + 1  # obstacle or another UAV's cell
            if not blocked:
                for j in range(m):  # eq. (8) against positions already resolved this step
                    if j != i and (nx - xs[j]) ** 2 + (ny - ys[j]) ** 2 < d2:
                        blocked = True
                        break
            if blocked:
                self._collided[i] = True
                continue
            table[int(ys[i]), int(xs[i])] = EMPTY
            xs[i], ys[i] = nx, ny
            table[int(ny), int(nx)] = i + 1
        for i in range(m):
            self._trajectories[i].append((xs[i], ys[i]))

    def _approach_potentials(self) -> list[float] | None:
        """Φ of every UAV for the approach shaping (docs/model.md §7.2), None while it is off."""
        cfg = self.config
        if cfg.approach_shaping == 0:
            return None
        return [approach_potential(x, y, self._key_centres, cfg.approach_shaping, cfg.d_max)
                for x, y in zip(self._x, self._y)]

    def _rewards(self, detected: list[bool], previously: list[bool], localized: bool,
                 potentials_before: list[float] | None = None) -> dict[str, float]:
        """Per-UAV reward, docs/model.md §7 / Table 3, with named components, plus the optional shaping (§7.2)."""
        cfg = self.config
        potentials_after = self._approach_potentials()
        rewards = {}
        for i, agent in enumerate(self.agents):
            approach = (0.0 if potentials_after is None else
                        potential_shaping(potentials_before[i], potentials_after[i], cfg.shaping_gamma))
            components = reward_components(detected[i], previously[i], self._ever_detected[i], localized,
                                           self._collided[i], self._distance_est[i], cfg, approach)
            self._components[i] = components
            self._ever_detected[i] = self._ever_detected[i] or detected[i]
            rewards[agent] = float(sum(components.values()))
        return rewards

    def _update_estimates(self, detected: list[bool], result) -> None:
        """(x_v, y_v) of each UAV's most recent effective scan (docs/model.md §6)."""
        cfg = self.config
        for i in range(cfg.n_uavs):
            if result is not None:
                ex, ey = result.estimate
            elif detected[i]:
                ux, uy = HEADINGS[self._scan[i] - 1], self._distance_est[i]
                ex = self._x[i] + uy * math.cos(ux)
                ey = self._y[i] + uy * math.sin(ux)
            else:
                continue
            self._estimate_x[i] = min(max(ex, 0.0), float(cfg.map_width))
            self._estimate_y[i] = min(max(ey, 0.0), float(cfg.map_height))

    def _update_sensing_table(self, detected: list[bool]) -> None:
        """ST: active sectors become >= 1; a detecting sector's arc at d̂ ± 10 m becomes 5 (docs/model.md §3)."""
        cfg = self.config
        table = self._sensing_table
        sectors = self._sectors
        for i in range(cfg.n_uavs):
            scan = self._scan[i]
            if scan == 0:
                continue
            rows, cols, mrows, mcols = sectors.window(int(self._x[i]), int(self._y[i]), cfg.map_width,
                                                      cfg.map_height)
            view = table[rows, cols]
            np.maximum(view, self._sector_u8[scan - 1][mrows, mcols], out=view)
            if detected[i]:
                arc = np.abs(sectors.distance[mrows, mcols] - self._distance_est[i]) <= cfg.arc_halfwidth
                arc &= sectors.masks[scan - 1][mrows, mcols]
                view[arc] = SIGNAL

    # --------------------------------------------------------- observations
    def _observations_array(self) -> np.ndarray:
        m = self.config.n_uavs
        obs = np.empty((m, self.config.observation_size), dtype=np.float32)
        for i in range(m):
            if self.config.scan_memory > 0:
                obs[i, OBS_SIZE:] = scan_memory_features(self._scan_trace[i], self._scan[i])
            obs[i, :OBS_SIZE] = uav_observation(self._x[i], self._y[i], self._scan[i], self._detected[i],
                                                self._distance_est[i], self._estimate_x[i], self._estimate_y[i],
                                                self._t, self._n_detecting, self.config)
        return obs

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self._observations_array()
        return {agent: obs[i] for i, agent in enumerate(self.possible_agents)}

    def _team_info(self, result) -> dict[str, Any]:
        localized = result is not None
        if localized:
            estimate = result.estimate
            error = math.hypot(estimate[0] - self._source[0], estimate[1] - self._source[1])
        else:
            estimate, error = None, None
        return {"source_position": self._source, "localized": localized, "estimate": estimate,
                "error": error, "degenerate": bool(result.degenerate) if localized else False,
                "n_detecting": self._n_detecting}

    def _episode_info(self) -> dict[str, Any]:
        """Episode metrics so far (docs/model.md §4): rate (1/T) Σ I(t), mean error, first localized step."""
        n = self._localized_steps
        return {"episode_localization_rate": n / self.config.max_steps,
                "episode_mean_error": self._error_sum / n if n else None,
                "first_localized_step": self._first_localized_step}

    def _infos(self) -> dict[str, dict[str, Any]]:
        team = self._team
        return {
            agent: {
                "position": (self._x[i], self._y[i]),
                "scan": self._scan[i],
                "rssi": self._rssi[i],
                "detected": self._detected[i],
                "distance_est": self._distance_est[i],
                "collided": self._collided[i],
                "components": dict(self._components[i]),
                **team,
            }
            for i, agent in enumerate(self.possible_agents)
        }

    @property
    def localization_rate(self) -> float:
        """(1/T) Σ_t I(t) over the steps taken so far in this episode (docs/model.md §4)."""
        return self._localized_steps / self.config.max_steps

    @property
    def first_localized_step(self) -> int | None:
        return self._first_localized_step

    # -------------------------------------------------------------- render
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from envs.rendering import Renderer

            self._renderer = Renderer(self, interactive=self.render_mode == "human")
        frame = self._renderer.draw()
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state


def parallel_env(**kwargs: Any) -> RadiationSearchEnv:
    """The ParallelEnv (PettingZoo convention)."""
    return RadiationSearchEnv(**kwargs)


def raw_env(**kwargs: Any):
    """The AEC form through PettingZoo's ``parallel_to_aec`` converter."""
    return parallel_to_aec(parallel_env(**kwargs))


env = raw_env
