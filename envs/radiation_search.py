"""The radiation-search environment of Chen et al. (Drones 2025, 9(3), 216) as a PettingZoo ParallelEnv.

A team of ``m`` red UAVs searches a city for one blue radio source hovering (or walking)
in a key protection area. Each step every UAV picks ``(move, scan)`` from
``MultiDiscrete([9, 9])``; when three or more UAVs detect the source at once it is
trilaterated and the step counts as localized, ``I(t) = 1`` (eq. 16). docs/model.md §1-7
are the model; every formula below cites its equation or section of docs/model.md.

Choices the paper leaves open, made here and documented in docs/model.md:

* A UAV's RSSI is eq. (1) at its exact (continuous) position; RT holds the same function
  at cell centres. Noise-free ranging is therefore exact and the localization error is 0.
* The world itself is ``envs.world`` (arrays over copies of the city); this env is its N = 1 view and
  holds the API: action parsing, reset options, infos (``envs.infos``), the trajectories and rendering.
* RT is computed lazily: at most once per episode while the source hovers (on the first
  read of :attr:`radiation_table`), again only after the source moved.
* A cell holds at most one UAV: a move into a cell already holding another UAV is blocked
  like a move closer than ``D``, so ``position_table`` always shows every UAV.
* ``rssi`` in infos is None while the sensor is off or the source is outside the beam;
  ``distance_est``, ``estimate``, ``error`` and ``episode_mean_error`` are None while
  undefined (None rather than NaN so that equal episodes have equal infos; ``envs.infos``).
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
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from envs.config import RadiationSearchConfig, make_config
from envs.contract import N_MOVES, action_nvec, check_seed
from envs.infos import StepInfos
from envs.world import NO_STEP, World

RESET_OPTIONS = ("uav_positions", "source_position", "source_positions")


NO_RENDER_MODE = "render() called without render_mode; pass render_mode='rgb_array' or 'human'"


class WorldCopyView:
    """One copy of a :class:`envs.world.World` under the ParallelEnv's attribute names, read-only: the tables,
    positions, clock and infos of copy ``copy``. The ParallelEnv is this view of its own one-copy world; the
    batched vector env gives one per copy for ``get_attr`` and rendering."""

    world: World
    possible_agents: list[str]

    def _init_view(self, world: World, copy: int) -> None:
        self.world, self._copy = world, copy
        self.radio, self.radios, self.obstacles = world.radio, world.radios, world.obstacles
        self._radiation_table: np.ndarray | None = None
        self._radiation_source: list[tuple[float, float]] | None = None

    @property
    def position_table(self) -> np.ndarray:
        """PT (int16, read-only): 0 free, −1 obstacle, i + 1 the cell of UAV i (docs/model.md §1)."""
        table = self.world.position_table(self._copy)
        table.setflags(write=False)
        return table

    @property
    def sensing_table(self) -> np.ndarray:
        """ST (uint8, read-only view): 0 never scanned, 1 scanned, 5 source signal there (docs/model.md §1, 3)."""
        if self.world.sensing_tables is None:
            view = np.zeros(self.obstacles.shape, dtype=np.uint8)
        else:
            view = self.world.sensing_tables[self._copy].view()
        view.setflags(write=False)
        return view

    @property
    def radiation_table(self) -> np.ndarray:
        """RT (float32 dBm, read-only): eq. (1) at every cell centre; computed on first read after the source moved."""
        if self._radiation_table is None or self._radiation_source != self.source_positions:
            self._radiation_table = self.world.radiation_table(self._copy)
            self._radiation_table.setflags(write=False)
            self._radiation_source = self.source_positions
        return self._radiation_table

    @property
    def source_position(self) -> tuple[float, float]:
        """The source's (x, y); with several emitters, emitter 0's (``source_positions`` has them all)."""
        x, y = self.world.sources[self._copy, 0].tolist()
        return x, y

    @property
    def source_positions(self) -> list[tuple[float, float]]:
        """Every emitter's (x, y), in band order (docs/model.md §11)."""
        return [(x, y) for x, y in self.world.sources[self._copy].tolist()]

    @property
    def uav_positions(self) -> np.ndarray:
        """(m, 2) float array of the UAVs' continuous positions (x, y)."""
        return np.stack([self.world.x[self._copy], self.world.y[self._copy]], axis=1)

    @property
    def time_step(self) -> int:
        return int(self.world.t[self._copy])

    @property
    def localization_rate(self) -> float:
        """(1/T) Σ_t I(t) over the steps taken so far in this episode (docs/model.md §4)."""
        return int(self.world.localized_steps[self._copy]) / self.world.config.max_steps

    @property
    def first_localized_step(self) -> int | None:
        step = int(self.world.first_localized_step[self._copy])
        return None if step == NO_STEP else step

    def state(self) -> np.ndarray:
        """Global state for centralized critics: all local observations concatenated (docs/model.md §6)."""
        return self.world.observations()[self._copy].reshape(-1)

    def _infos(self) -> dict[str, dict[str, Any]]:
        return StepInfos(self.world, np.array([self._copy])).copy_infos(0, self.possible_agents)


class RadiationSearchEnv(WorldCopyView, ParallelEnv):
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
        nvec = list(action_nvec(config.n_sectors))  # (move, scan): 9 and n_sectors + 1
        self._action_spaces = {a: spaces.MultiDiscrete(nvec) for a in self.possible_agents}
        self.state_space = spaces.Box(0.0, 1.0, (config.observation_size * m,), np.float32)

        self._init_view(World(config, n_copies=1), 0)
        self._renderer = None
        self._trajectories: list[list[tuple[float, float]]] = [[] for _ in range(m)]

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ tables
    @property
    def np_random(self) -> np.random.Generator:
        """The episode's random generator (the world's copy 0)."""
        return self.world.rngs[0]

    @np_random.setter
    def np_random(self, generator: np.random.Generator) -> None:
        self.world.rngs[0] = generator

    @property
    def np_random_seed(self) -> int:
        return self.world.rng_seeds[0]

    @property
    def trajectories(self) -> list[list[tuple[float, float]]]:
        return self._trajectories

    # ---------------------------------------------------------------- episode
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` may place the team and the source for analysis or tests:
        ``{"uav_positions": [(x, y), ...], "source_position": (x, y)}``, or with several emitters
        ``"source_positions": [(x, y), ...]``, one per emitter (random draws still happen, so a seed gives the
        same stream with or without them)."""
        if seed is not None:
            self.world.seed([check_seed(seed, "reset seed")])
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict with keys from {list(RESET_OPTIONS)} or None, "
                            f"got {type(options).__name__}")
        options = options or {}
        for key in sorted(set(options) - set(RESET_OPTIONS)):
            close = difflib.get_close_matches(key, RESET_OPTIONS, n=1, cutoff=0.8)
            if close:  # a misspelling of an option this env reads: refused, not silently ignored
                raise ValueError(f"reset option {key!r} is unknown: did you mean {close[0]!r}? allowed are "
                                 f"{list(RESET_OPTIONS)}")
            gymnasium.logger.warn(f"reset option {key!r} is not one this env reads ({list(RESET_OPTIONS)}); ignored")
        sources = self._checked_sources(options)
        uavs = None
        if options.get("uav_positions") is not None:
            uavs = self._checked_uav_positions(options["uav_positions"])
        self.agents = list(self.possible_agents)
        self.world.reset([0], source_positions=None if sources is None else np.array([sources]),
                         uav_positions=None if uavs is None else np.array([uavs]))
        self._trajectories = [[(x, y)] for x, y in zip(self.world.x[0].tolist(), self.world.y[0].tolist())]
        self._radiation_table = None
        observations = self._observations()
        infos = self._infos()
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def _checked_point(self, point, name: str) -> tuple[float, float]:
        cfg = self.config
        try:
            x, y = (float(v) for v in point)
        except (TypeError, ValueError):
            raise ValueError(f"reset option {name}={point!r} is invalid: a point (x, y) of two numbers") from None
        if not (0 <= x < cfg.map_width and 0 <= y < cfg.map_height):
            raise ValueError(f"reset option {name}={point!r} is outside the map: 0 <= x < {cfg.map_width}, "
                             f"0 <= y < {cfg.map_height}")
        return x, y

    def _checked_sources(self, options: dict) -> list[tuple[float, float]] | None:
        """The emitters' positions from ``source_position`` (one emitter) or ``source_positions`` (one per
        emitter), each in the map and in a free cell; None where neither is given."""
        single, several = options.get("source_position"), options.get("source_positions")
        k = self.config.n_sources
        if single is not None and several is not None:
            raise ValueError("reset options source_position and source_positions are both given: give one")
        if single is not None:
            if k != 1:
                raise ValueError(f"reset option source_position places one emitter; n_sources={k}: give "
                                 f"source_positions, {k} points (x, y)")
            several, name = [single], "source_position"
        elif several is not None:
            name = "source_positions"
            if isinstance(several, (str, bytes)) or not hasattr(several, "__len__") or len(several) != k:
                raise ValueError(f"reset option source_positions={several!r} is invalid: {k} points (x, y), one "
                                 f"per emitter (n_sources={k})")
        else:
            return None
        points = []
        for point in several:
            x, y = self._checked_point(point, name)
            if self.obstacles[int(y), int(x)]:
                raise ValueError(f"reset option {name}={(x, y)} is inside a building: the source must be in a "
                                 "free cell")
            points.append((x, y))
        return points

    def _checked_uav_positions(self, positions) -> list[tuple[float, float]]:
        """Validate user-placed start positions: in the map, free cells, distinct cells, >= D apart."""
        cfg = self.config
        if isinstance(positions, (str, bytes)) or not hasattr(positions, "__iter__"):
            raise ValueError(f"reset option uav_positions={positions!r} is invalid: n_uavs={cfg.n_uavs} points (x, y)")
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
                raise TypeError(f"action of {agent} must be integers (MultiDiscrete("
                                f"{list(action_nvec(self.config.n_sectors))})), "
                                f"got dtype {action.dtype}")
            move, scan = int(action[0]), int(action[1])
            if not (0 <= move < N_MOVES and 0 <= scan <= self.config.n_sectors):
                raise ValueError(f"action of {agent} = ({move}, {scan}) is out of range: "
                                 f"move in 0..{N_MOVES - 1}, scan in 0..{self.config.n_sectors}")
            parsed.append((move, scan))
        return parsed

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        parsed = np.array(self._parse_actions(actions), dtype=np.int64)
        result = self.world.step(parsed[None, :, 0], parsed[None, :, 1])
        for trajectory, x, y in zip(self._trajectories, self.world.x[0].tolist(), self.world.y[0].tolist()):
            trajectory.append((x, y))
        observations = self._observations()
        infos = self._infos()
        rewards = dict(zip(self.agents, result.rewards[0].tolist()))
        truncated = bool(result.truncated[0])
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, truncated)
        if truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    # --------------------------------------------------------- observations
    def _observations(self) -> dict[str, np.ndarray]:
        obs = self.world.observations()[0]
        return {agent: obs[i] for i, agent in enumerate(self.possible_agents)}

    # -------------------------------------------------------------- render
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn(NO_RENDER_MODE)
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
