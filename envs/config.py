"""Configuration of the radiation-search environment (docs/model.md §1-7).

Every number of the model lives in :class:`RadiationSearchConfig`, one field each, so a
scenario is a dataclass value and can be changed from Python, YAML (``env_kwargs``) or
the command line. :func:`make_config` builds one from a named preset (``scenario=``)
plus keyword overrides and validates it.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from envs.contract import POSITIVE_INT_ALLOWED, SECTOR_COUNTS, TEAM_SIZE_ALLOWED, is_team_size, observation_names

# An area is (x_min, y_min, x_max, y_max) in metres.
Area = tuple[float, float, float, float]

SCENARIOS = ("paper", "easy", "hard", "multi")
"""The presets (docs/model.md §5): the paper's three with one emitter, and ``multi`` with three (§11)."""
OBSERVATION_FIELDS = ("scan_memory", "n_sectors", "n_sources", "team_coverage", "team_bearing")
"""The config fields that shape a UAV's observation and actions: saved with every model (``observation_kwargs``),
so that the evaluation and ``enjoy.py`` build an env the model can act in."""
MAX_SOURCES = 8
"""The most emitters ``n_sources`` allows (docs/model.md §11)."""
MAX_MAP_CELLS = 10 ** 8
"""The most cells a map may have (map_width × map_height): the tables are arrays of the map's size."""
NUMBER_FIELDS_ALLOWED: dict[str, str] = {
    "map_width": "a positive integer",
    "map_height": "a positive integer",
    "obstacle_density": "a fraction in [0, 1)",
    "city_seed": "an integer >= 0",
    "n_uavs": TEAM_SIZE_ALLOWED,
    "transmit_power_dbm": "a finite power in dBm",
    "frequency_hz": "a positive frequency in Hz",
    "n_sources": f"an integer in 1..{MAX_SOURCES}",
    "path_loss_exponent": "a positive number",
    "d_max": "a distance in (1, the map's diagonal] m",
    "shadowing_sigma_db": "a standard deviation >= 0 dB",
    "nlos_db_per_cell": "an attenuation >= 0 dB per cell",
    "speed": "a positive distance per step, at most d_max",
    "n_sectors": f"one of {SECTOR_COUNTS}",
    "beam_half_angle": "an angle in (0, π], or None (π / n_sectors)",
    "safe_distance": "a distance >= 0 m",
    "arc_halfwidth": "a distance >= 0 m",
    "max_steps": POSITIVE_INT_ALLOWED,
    "source_speed": "a speed >= 0 m/step, at most d_max",
    "min_detecting": "an integer >= 3 (trilateration needs three ranges)",
    "gauss_newton_steps": "an integer >= 0",
    "degenerate_condition": "a condition number > 1",
    **dict.fromkeys(("r_perception", "r_first_perception", "r_localization"),
                    "a reward >= 0 (docs/model.md §7, Table 3)"),
    **dict.fromkeys(("p_no_detection", "p_lost_track", "p_collision"), "a penalty <= 0 (docs/model.md §7, Table 3)"),
    "reward_d_min": "a distance >= 0 m",
    "reward_d_max": "a distance > reward_d_min, or None (the first key area's diagonal)",
    "approach_shaping": "a coefficient >= 0 (0 = off)",
    "shaping_gamma": "a discount in [0, 1]",
    "scan_memory": "a decay in [0, 1) (0 = off)",
    "team_coverage": "a decay in [0, 1) (0 = off)",
}
"""What each number field of :class:`RadiationSearchConfig` allows, in the words of its one-line error: the
value's type check and its range check in ``validate`` both give this text (a range that depends on other
fields adds their values here)."""

_warned_team_sizes: set[str] = set()
"""The team-size warnings of :func:`make_config` given so far in this process (each is given once)."""


def centred_square(map_width: float, map_height: float, side: float) -> Area:
    """The ``side × side`` square centred on the map, as ``(x_min, y_min, x_max, y_max)``."""
    cx, cy = map_width / 2.0, map_height / 2.0
    return (cx - side / 2.0, cy - side / 2.0, cx + side / 2.0, cy + side / 2.0)


@dataclass(frozen=True)
class RadiationSearchConfig:
    """Every number of the radiation-search model. Defaults are the ``paper`` preset.

    Distances are metres, powers dBm, angles radians, times steps. Every number must be finite; each field's
    docstring states its range, and :meth:`validate` checks exactly that, naming the field.
    """

    # --- World (docs/model.md §1) ---
    map_width: int = 1000
    """X, the map's extent along x (columns), in 1 m cells."""
    map_height: int = 1000
    """Y, the map's extent along y (rows), in 1 m cells."""
    key_areas: tuple[Area, ...] = (centred_square(1000, 1000, 200),)
    """Key protection areas ("critical areas") where the source is placed; no obstacles inside."""
    patrol_zone: Area = centred_square(1000, 1000, 300)
    """Rectangle in whose free cells the UAVs start (docs/model.md §5)."""
    obstacle_density: float = 0.12
    """Fraction of the map covered by procedural city blocks (ignored when ``obstacle_mask`` is set)."""
    obstacle_mask: str | None = None
    """Path of a ``.npy`` array (non-zero = obstacle) or a PNG (pixels darker than half the image's full scale =
    obstacle: :func:`load_obstacle_mask`), shape (Y, X), indexed [y, x]."""
    city_seed: int = 0
    """Seed of the procedural city: the city is a fixed place, the same in every episode."""
    block_size: tuple[int, int] = (20, 80)
    """Range of city-block side lengths in metres."""

    # --- Team (docs/model.md §3) ---
    n_uavs: int = 3
    """m, the number of red UAVs ``uav_0 … uav_{m-1}``."""

    # --- Radio model (docs/model.md §2) ---
    transmit_power_dbm: float = 20.0
    """Pt of the source, eq. (1); any finite number of dBm. With several emitters, the reference emitter's: the
    receiver's threshold RSSI_th is Pr(d_max) at this power and ``frequency_hz`` (docs/model.md §11)."""
    frequency_hz: float = 2.4e9
    """f, the carrier frequency, eq. (1); > 0 Hz."""
    n_sources: int = 1
    """k, the emitters, each on its own band (docs/model.md §11): 1 (the paper's) to ``MAX_SOURCES``."""
    source_powers_dbm: tuple[float, ...] | None = None
    """Pt of each emitter, k finite dBm values; None = ``transmit_power_dbm`` for every emitter. No emitter may
    be heard beyond d_max (its Pr(d_max) is at most RSSI_th), so the beam's radius holds on every band."""
    source_frequencies_hz: tuple[float, ...] | None = None
    """f of each emitter, k values > 0 Hz; None = ``frequency_hz`` for every emitter."""
    path_loss_exponent: float = 2.0
    """n of the RSSI ranging model, eq. (11); > 0."""
    d_max: float = 200.0
    """Maximum detection distance; RSSI_th = Pr(d_max), eqs. (12)-(13); also the beam radius. In (1 m, the map's
    diagonal]."""
    shadowing_sigma_db: float = 0.0
    """Std of the log-normal shadowing added to each RSSI draw (beyond the paper); >= 0 dB."""
    nlos_db_per_cell: float = 0.0
    """Attenuation per obstacle cell on the line of sight UAV-source (beyond the paper); >= 0 dB."""

    # --- Kinematics, sensing and safety (docs/model.md §3) ---
    speed: float = 1.0
    """v, metres per step for a move action, eq. (4); in (0, d_max]."""
    n_sectors: int = 8
    """Scan sectors tiling 360° (docs/model.md §3): 4, 8 (the paper's), 16 or 32; the scan branch has
    n_sectors + 1 actions, sector s points along (s − 1) · 360° / n_sectors."""
    beam_half_angle: float | None = None
    """Half-angle of the scan sector, in (0, π]; None = π / n_sectors, so the sectors tile 360°."""
    safe_distance: float = 1.0
    """D, the minimum distance between two UAVs, eq. (8); >= 0 m."""
    arc_halfwidth: float = 10.0
    """ST cells within ±this of d̂ in a detecting sector are marked 5 (docs/model.md §3)."""
    track_sensing_table: bool = True
    """Keep the sensing table ST up to date (costs time; rendering panel (b) needs it)."""

    # --- Episode (docs/model.md §5) ---
    max_steps: int = 100
    """T, steps per episode; the episode is truncated at T."""
    source_speed: float = 0.0
    """Random-walk speed of the source in m/step, in [0, d_max]; 0 = the paper's hovering source."""

    # --- Localization (docs/model.md §4) ---
    min_detecting: int = 3
    """|V_M| needed for I(t) = 1, eq. (16)."""
    gauss_newton_steps: int = 5
    """Gauss-Newton refinements after the linear least-squares trilateration."""
    degenerate_condition: float = 1e3
    """Condition number of the trilateration matrix above which the geometry is flagged degenerate; > 1."""

    # --- Rewards (docs/model.md §7, Table 3) ---
    r_perception: float = 0.5
    """r_p, scale of the distance-based detection reward R(d); >= 0."""
    r_first_perception: float = 0.5
    """r_fp, on a UAV's first detection of the episode; >= 0."""
    r_localization: float = 0.5
    """r_pos, to every UAV when I(t) = 1; >= 0."""
    p_no_detection: float = -0.2
    """p_p, a UAV that does not detect; <= 0."""
    p_lost_track: float = -0.2
    """p_ff, a UAV that detected at t-1 and does not at t; <= 0."""
    p_collision: float = -0.2
    """p_c, a UAV whose move was blocked; <= 0."""
    reward_d_min: float = 0.0
    """d_min^m of R(d); >= 0 m."""
    reward_d_max: float | None = None
    """d_max^m of R(d); None = the diagonal of the first key area (docs/model.md §7)."""
    approach_shaping: float = 0.0
    """k of the potential-based approach shaping ``F = γ_s Φ(s') − Φ(s)``, ``Φ = −k · d / d_max`` with d the
    UAV's distance to the nearest key-area centre (``docs/model.md`` §7.2); 0 = the paper's reward."""
    shaping_gamma: float = 0.9
    """γ_s of the approach shaping; set it to the learner's discount γ so the optimal policy is unchanged."""
    scan_memory: float = 0.0
    """Decay per step of the scan memory appended to each observation (``docs/model.md`` §6): n_sectors more
    floats, one trace per sector; 0 = off, the paper's 9 floats."""
    team_coverage: float = 0.0
    """Decay per step of the team coverage appended to each observation (``docs/model.md`` §6): 64 more floats,
    where the team's beams swept the key areas without a detection; in [0, 1), 0 = off."""
    team_bearing: bool = False
    """Append the team bearing to each observation (``docs/model.md`` §6): 6 floats per emitter, the bearing and
    distance from the UAV to the team's pooled estimate of the emitter; False = off."""

    scenario: str = "paper"
    """Name of the preset this config was made from (informational)."""
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        self.validate()  # a config built directly is checked too, not only one from make_config

    # ---------------------------------------------------------------- derived
    @property
    def reward_distance_max(self) -> float:
        """d_max^m of eq. R(d): explicit value or the first key area's diagonal."""
        if self.reward_d_max is not None:
            return float(self.reward_d_max)
        x0, y0, x1, y1 = self.key_areas[0]
        return float(math.hypot(x1 - x0, y1 - y0))

    @property
    def sector_half_angle(self) -> float:
        """The scan sector's half-angle: ``beam_half_angle``, or π / n_sectors (the sectors tile 360°)."""
        return math.pi / self.n_sectors if self.beam_half_angle is None else float(self.beam_half_angle)

    @property
    def source_powers(self) -> tuple[float, ...]:
        """Pt of every emitter (``source_powers_dbm``, or ``transmit_power_dbm`` for each)."""
        if self.source_powers_dbm is None:
            return (float(self.transmit_power_dbm),) * self.n_sources
        return tuple(float(v) for v in self.source_powers_dbm)

    @property
    def source_frequencies(self) -> tuple[float, ...]:
        """f of every emitter (``source_frequencies_hz``, or ``frequency_hz`` for each)."""
        if self.source_frequencies_hz is None:
            return (float(self.frequency_hz),) * self.n_sources
        return tuple(float(v) for v in self.source_frequencies_hz)

    @property
    def observation_size(self) -> int:
        """Floats in one UAV's observation: the paper's 9, one block per band with several emitters, plus
        n_sectors with the scan memory (docs/model.md §6, §11)."""
        return len(observation_names(**self.observation_kwargs()))

    def observation_kwargs(self) -> dict[str, Any]:
        """The fields of :data:`OBSERVATION_FIELDS` as keyword arguments."""
        return {name: getattr(self, name) for name in OBSERVATION_FIELDS}

    def replace(self, **changes: Any) -> RadiationSearchConfig:
        """A validated copy with some fields changed."""
        return make_config(**{**self.to_kwargs(), **changes})

    def to_kwargs(self) -> dict[str, Any]:
        """The fields as keyword arguments of :func:`make_config` (no ``extra``)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        return values

    # ------------------------------------------------------------- validation
    def validate(self) -> None:
        """Raise ``ValueError`` naming the field and what is allowed."""
        def need(cond: bool, name: str, allowed: str) -> None:
            if not cond:
                raise ValueError(f"RadiationSearchConfig.{name}={getattr(self, name)!r} is invalid: {allowed}")

        allowed = NUMBER_FIELDS_ALLOWED

        # Numbers first, so that the range checks below compare numbers (a string from YAML or the command
        # line would otherwise fail with a TypeError that names no field).
        # Every number must be finite too: an inf range or a NaN power would make a team that never detects,
        # or NaN rewards, without any error.
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type in ("float", "int", "float | None") and not (value is None and f.type == "float | None"):
                need(isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool),
                     f.name, allowed[f.name])
                need(math.isfinite(value), f.name, f"{allowed[f.name]} (finite)")

        need(isinstance(self.map_width, int) and self.map_width > 0, "map_width", allowed["map_width"])
        need(isinstance(self.map_height, int) and self.map_height > 0, "map_height", allowed["map_height"])
        need(self.map_width * self.map_height <= MAX_MAP_CELLS, "map_width",
             f"a map of at most {MAX_MAP_CELLS:.0e} cells (map_width × map_height; map_height={self.map_height})")
        need(isinstance(self.track_sensing_table, (bool, np.bool_)), "track_sensing_table", "True or False")
        need(isinstance(self.team_bearing, (bool, np.bool_)), "team_bearing", "True or False")
        need(self.obstacle_mask is None or isinstance(self.obstacle_mask, (str, Path)), "obstacle_mask",
             "None or the path of a .npy or .png file")
        need(is_team_size(self.n_uavs), "n_uavs", allowed["n_uavs"])
        need(0.0 <= self.obstacle_density < 1.0, "obstacle_density", allowed["obstacle_density"])
        diagonal = math.hypot(self.map_width, self.map_height)
        need(1.0 < self.d_max <= diagonal, "d_max", f"{allowed['d_max']}, here {diagonal:g} m")
        need(self.frequency_hz > 0, "frequency_hz", allowed["frequency_hz"])
        need(self.path_loss_exponent > 0, "path_loss_exponent", allowed["path_loss_exponent"])
        need(self.shadowing_sigma_db >= 0, "shadowing_sigma_db", allowed["shadowing_sigma_db"])
        need(self.nlos_db_per_cell >= 0, "nlos_db_per_cell", allowed["nlos_db_per_cell"])
        need(0 < self.speed <= self.d_max, "speed", allowed["speed"])
        need(self.n_sectors in SECTOR_COUNTS, "n_sectors", allowed["n_sectors"])
        need(isinstance(self.n_sources, int) and 1 <= self.n_sources <= MAX_SOURCES, "n_sources",
             allowed["n_sources"])
        self._validate_bands(need)
        if self.beam_half_angle is not None:
            need(0 < self.beam_half_angle <= math.pi, "beam_half_angle", allowed["beam_half_angle"])
        need(self.safe_distance >= 0, "safe_distance", allowed["safe_distance"])
        need(self.arc_halfwidth >= 0, "arc_halfwidth", allowed["arc_halfwidth"])
        need(isinstance(self.max_steps, int) and self.max_steps >= 1, "max_steps", allowed["max_steps"])
        need(0 <= self.source_speed <= self.d_max, "source_speed", allowed["source_speed"])
        need(isinstance(self.city_seed, int) and self.city_seed >= 0, "city_seed", allowed["city_seed"])
        for name in ("r_perception", "r_first_perception", "r_localization"):
            need(getattr(self, name) >= 0, name, allowed[name])
        for name in ("p_no_detection", "p_lost_track", "p_collision"):
            need(getattr(self, name) <= 0, name, allowed[name])
        need(self.reward_d_min >= 0, "reward_d_min", allowed["reward_d_min"])
        need(isinstance(self.min_detecting, int) and self.min_detecting >= 3, "min_detecting",
             allowed["min_detecting"])
        need(isinstance(self.gauss_newton_steps, int) and self.gauss_newton_steps >= 0, "gauss_newton_steps",
             allowed["gauss_newton_steps"])
        need(self.degenerate_condition > 1, "degenerate_condition", allowed["degenerate_condition"])
        draws_blocks = self.obstacle_mask is None and self.obstacle_density > 0  # else block_size is not read
        need(len(self.block_size) == 2 and 1 <= self.block_size[0] <= self.block_size[1]
             and (not draws_blocks or self.block_size[1] <= min(self.map_width, self.map_height)), "block_size",
             "(min_side, max_side) with 1 <= min_side <= max_side <= the map's shorter side, here "
             f"min(map_width={self.map_width}, map_height={self.map_height}) = {min(self.map_width, self.map_height)}"
             " (or obstacle_density=0: no blocks)")
        need(self.scenario in SCENARIOS, "scenario", f"one of {SCENARIOS}")
        need(len(self.key_areas) >= 1, "key_areas", "at least one (x_min, y_min, x_max, y_max) area")
        for area in self.key_areas:
            need(self._area_inside_map(area), "key_areas",
                 f"areas (x_min, y_min, x_max, y_max) with 0 <= x_min < x_max <= {self.map_width} and "
                 f"0 <= y_min < y_max <= {self.map_height}; got {area}")
        need(self._area_inside_map(self.patrol_zone), "patrol_zone",
             f"an area (x_min, y_min, x_max, y_max) inside the {self.map_width} x {self.map_height} map")
        if draws_blocks:  # no block lies in a key area (docs/model.md §1), so the rest of the map is the room
            cells = self.map_width * self.map_height
            room = cells - int(key_area_mask(self).sum())
            need(self.obstacle_density * cells <= room, "obstacle_density",
                 f"{allowed['obstacle_density']} that leaves the key areas clear (no block lies in one): at most "
                 f"{room / cells:.4g} here, where key_areas cover {1 - room / cells:.4g} of the map")
        if self.n_uavs >= 2:
            widest = self._widest_spacing()
            need(self.safe_distance <= widest, "safe_distance",
                 f"a distance >= 0 m at which n_uavs={self.n_uavs} UAVs can start in the patrol zone: at most "
                 f"{widest:.4g} m here")
        need(self.approach_shaping >= 0, "approach_shaping", allowed["approach_shaping"])
        need(0.0 <= self.shaping_gamma <= 1.0, "shaping_gamma", allowed["shaping_gamma"])
        need(0.0 <= self.scan_memory < 1.0, "scan_memory", allowed["scan_memory"])
        need(0.0 <= self.team_coverage < 1.0, "team_coverage", allowed["team_coverage"])
        if self.reward_d_max is not None:
            need(self.reward_d_max > self.reward_d_min, "reward_d_max", allowed["reward_d_max"])
        else:  # R(d)'s span d_max^m − d_min^m (docs/model.md §7.1) must be positive
            need(self.reward_d_min < self.reward_distance_max, "reward_d_min",
                 f"a distance >= 0 m below d_max^m, here the first key area's diagonal "
                 f"{self.reward_distance_max:g} m (or set reward_d_max above it)")
        if self.obstacle_mask is not None:
            need(Path(self.obstacle_mask).is_file(), "obstacle_mask", "the path of an existing .npy or .png file")

    def _widest_spacing(self) -> float:
        """An upper bound on the start spacing D of the team in the patrol zone (docs/model.md §5), a w × h
        rectangle: two points in it are at most its diagonal apart, and m discs of diameter D centred in it
        lie in the (w + D) × (h + D) rectangle, so m π D² / 4 <= (w + D)(h + D). A D above the bound can never
        be met (the reset's redraws would give up); one below it can still be too tight for a crowded zone."""
        x0, y0, x1, y1 = self.patrol_zone
        w, h = x1 - x0, y1 - y0
        a = self.n_uavs * math.pi / 4 - 1.0  # > 0 for m >= 2: the quadratic a D² − (w + h) D − w h <= 0
        area_bound = ((w + h) + math.sqrt((w + h) ** 2 + 4.0 * a * w * h)) / (2.0 * a)
        return min(math.hypot(w, h), area_bound)

    def _validate_bands(self, need) -> None:
        """The emitters' powers and frequencies (docs/model.md §11): k finite numbers each, frequencies > 0, and
        no emitter heard beyond d_max (its noise-free Pr(d_max) at most the receiver's RSSI_th)."""
        from envs.radio import band_radios

        for name, allowed in (("source_powers_dbm", "finite powers in dBm"),
                              ("source_frequencies_hz", "frequencies > 0 Hz")):
            values = getattr(self, name)
            if values is None:
                continue
            need(isinstance(values, tuple) and len(values) == self.n_sources
                 and all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                         and math.isfinite(v) for v in values), name,
                 f"None or {self.n_sources} (n_sources) {allowed}")
        need(self.source_frequencies_hz is None or min(self.source_frequencies_hz) > 0, "source_frequencies_hz",
             f"None or {self.n_sources} (n_sources) frequencies > 0 Hz")
        for j, radio in enumerate(band_radios(self)):  # the receiver's threshold lives there, once
            heard = radio.power_at(self.d_max)
            need(heard <= radio.threshold + 1e-9, "source_powers_dbm" if self.source_powers_dbm is not None
                 else "source_frequencies_hz",
                 f"emitter {j} ({radio.transmit_power_dbm:g} dBm at {radio.frequency_hz:g} Hz) would be heard beyond "
                 f"d_max={self.d_max:g} m: its Pr(d_max) = {heard:.2f} dBm must be <= RSSI_th = "
                 f"{radio.threshold:.2f} dBm (lower its power or raise its frequency)")

    def _area_inside_map(self, area: Any) -> bool:
        try:
            x0, y0, x1, y1 = (float(v) for v in area)
        except (TypeError, ValueError):
            return False
        return 0 <= x0 < x1 <= self.map_width and 0 <= y0 < y1 <= self.map_height


def _preset(name: str, map_width: int, map_height: int) -> dict[str, Any]:
    """The fields a named scenario sets (docs/model.md §5); sizes scale with an overridden map."""
    key = centred_square(map_width, map_height, 200)
    if name == "paper":
        return {"key_areas": (key,), "patrol_zone": centred_square(map_width, map_height, 300),
                "obstacle_density": 0.12}
    if name == "easy":
        return {"key_areas": (key,), "patrol_zone": key, "obstacle_density": 0.0}
    if name == "hard":
        return {"key_areas": (key,), "patrol_zone": centred_square(map_width, map_height, 400),
                "obstacle_density": 0.12, "shadowing_sigma_db": 4.0, "nlos_db_per_cell": 1.0,
                "source_speed": 0.5}
    if name == "multi":  # docs/model.md §11: three emitters on their own bands, six UAVs, the paper's city
        return {"key_areas": (key,), "patrol_zone": centred_square(map_width, map_height, 300),
                "obstacle_density": 0.12, "n_uavs": 6, "n_sources": 3,
                "source_powers_dbm": MULTI_SOURCE_POWERS_DBM, "source_frequencies_hz": MULTI_SOURCE_FREQUENCIES_HZ}
    raise ValueError(f"scenario={name!r} is unknown: allowed scenarios are {SCENARIOS}")


MULTI_SOURCE_POWERS_DBM = (20.0, 20.0, 19.0)
"""The ``multi`` preset's emitters: Pt in dBm (docs/model.md §11)."""
MULTI_SOURCE_FREQUENCIES_HZ = (2.4e9, 2.6e9, 2.8e9)
"""... and their bands: heard to 200, 185 and 153 m noise-free with RSSI_th = Pr(200 m) of 20 dBm at 2.4 GHz."""


NORMALISED_FORMS = {
    "key_areas": "a list of areas (x_min, y_min, x_max, y_max), four numbers each",
    "patrol_zone": "an area (x_min, y_min, x_max, y_max) of four numbers",
    "block_size": "(min_side, max_side), two integers",
}
"""The fields given as lists in YAML and on the command line, and the form each must have."""


def _normalise(name: str, value: Any) -> Any:
    """Turn YAML/CLI forms (lists) into the dataclass's tuple forms, and numpy scalars (a sweep's ``np.int64``)
    into Python's, so that every field holds what YAML and JSON write; a value of the wrong form is refused by
    name."""
    if isinstance(value, np.generic):
        value = value.item()  # np.int64 -> int, np.float32 -> float, np.bool_ -> bool; validate() checks the type
    if name not in NORMALISED_FORMS:
        if name in ("source_powers_dbm", "source_frequencies_hz") and isinstance(value, list):
            return tuple(value)  # YAML and the command line give lists; the values are checked by validate()
        return value
    try:
        if name == "key_areas":
            value = [value] if len(value) == 4 and not isinstance(value[0], (list, tuple)) else value
            areas = tuple(tuple(float(v) for v in area) for area in value)
            if not all(len(area) == 4 for area in areas):
                raise ValueError
            return areas
        if name == "patrol_zone":
            area = tuple(float(v) for v in value)
            if len(area) != 4:
                raise ValueError
            return area
        sides = tuple(value)
        if len(sides) != 2 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in sides):
            raise ValueError
        return tuple(int(v) for v in sides)
    except (TypeError, ValueError):
        raise ValueError(f"RadiationSearchConfig.{name}={value!r} is invalid: {NORMALISED_FORMS[name]}") from None


def make_config(scenario: str = "paper", **overrides: Any) -> RadiationSearchConfig:
    """Build and validate a config from a preset name and field overrides.

    :param scenario: ``paper`` (default), ``easy``, ``hard`` (docs/model.md §5) or ``multi`` (§11).
    :param overrides: any field of :class:`RadiationSearchConfig`.
    :raises ValueError: for an unknown scenario or field, or an invalid value.
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario={scenario!r} is unknown: allowed scenarios are {SCENARIOS}")
    names = {f.name for f in dataclasses.fields(RadiationSearchConfig)} - {"extra", "scenario"}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"unknown RadiationSearchConfig field(s) {unknown}: allowed fields are {sorted(names)}")
    map_width = overrides.get("map_width", RadiationSearchConfig.map_width)
    map_height = overrides.get("map_height", RadiationSearchConfig.map_height)
    try:
        values: dict[str, Any] = _preset(scenario, map_width, map_height)
    except TypeError:  # a side that is not a number: the preset's areas on the default map, and validate()
        # refuses the side by name
        values = _preset(scenario, RadiationSearchConfig.map_width, RadiationSearchConfig.map_height)
    if "n_sources" in overrides and isinstance(overrides["n_sources"], int):
        for name in ("source_powers_dbm", "source_frequencies_hz"):  # a preset's bands: its first n_sources
            if name in values and name not in overrides and overrides["n_sources"] <= len(values[name]):
                values[name] = values[name][:overrides["n_sources"]]
    values.update({k: _normalise(k, v) for k, v in overrides.items()})
    try:
        config = RadiationSearchConfig(scenario=scenario, **values)  # validated in __post_init__
    except ValueError as error:
        # a preset's areas are squares of fixed sides centred on the map (docs/model.md §5): on a smaller map
        # the message also says where the area came from and what to give instead
        name = next((name for name in ("key_areas", "patrol_zone") if name not in overrides
                     and str(error).startswith(f"RadiationSearchConfig.{name}=")), None)
        if name is None:
            raise
        x_min, _, x_max, _ = values[name][0] if name == "key_areas" else values[name]
        raise ValueError(f"{error} (the {scenario!r} preset's {name}: a {x_max - x_min:g} m square centred on "
                         f"the map; set {name} yourself on a map under {x_max - x_min:g} m a side)") from None
    if config.n_uavs < config.min_detecting:
        _warn_once("small team", f"n_uavs={config.n_uavs} < {config.min_detecting}: localization needs |V_M| >= "
                   f"{config.min_detecting} detecting UAVs (eq. 16), so I(t) is always 0 with this team")
    elif config.n_sources > 1 and config.n_uavs == config.min_detecting:
        _warn_once("one beam for every emitter",
                   f"n_uavs={config.n_uavs} with n_sources={config.n_sources}: I(t) needs every emitter detected by "
                   f">= {config.min_detecting} UAVs at once (docs/model.md §11), so each of the {config.n_uavs} UAVs "
                   f"must hear all {config.n_sources} emitters in its one beam at the same step, which is rare; "
                   "emitter_localization_rate scores each emitter alone, and more UAVs give the team room")
    return config


def _warn_once(kind: str, message: str) -> None:
    """A team-size warning of :func:`make_config`, given the first time its kind comes up in this process."""
    if kind not in _warned_team_sizes:
        _warned_team_sizes.add(kind)
        warnings.warn(message, stacklevel=3)  # at make_config's caller


def load_obstacle_mask(path: str, shape: tuple[int, int]) -> np.ndarray:
    """Read a user obstacle mask: ``.npy`` (non-zero = obstacle) or PNG (dark = obstacle).

    A PNG's brightness is taken on its own scale: 1-bit (black = obstacle), 8- or 16-bit grey, grey with alpha
    (the grey), palette, RGB or RGBA (the mean of R, G and B); a pixel is dark below half the full scale.
    The alpha channel is not read."""
    suffix = Path(path).suffix.lower()
    field = f"RadiationSearchConfig.obstacle_mask={str(path)!r}"
    if suffix == ".npy":
        try:
            mask = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:  # not an .npy file, or an object array (pickled)
            raise ValueError(f"{field} is invalid: not a readable .npy array of numbers or bools "
                             f"({first_line(error)})") from None
        if not (mask.dtype == bool or np.issubdtype(mask.dtype, np.number)):
            raise ValueError(f"{field} is invalid: an .npy array of numbers or bools, not of {mask.dtype}")
        mask = mask.astype(bool)
    elif suffix == ".png":
        import imageio.v3 as iio

        try:
            image = np.asarray(iio.imread(path))
        except (OSError, ValueError, SyntaxError) as error:  # no backend reads it; Pillow: a broken PNG
            raise ValueError(f"{field} is invalid: not a readable PNG image ({first_line(error)})") from None
        full_scale = 1.0 if image.dtype == bool else float(np.iinfo(image.dtype).max)
        brightness = image.astype(np.float64) / full_scale
        if brightness.ndim == 3:  # grey + alpha: the grey; RGB(A): the mean of the colours
            brightness = brightness[..., 0] if brightness.shape[-1] == 2 else brightness[..., :3].mean(axis=-1)
        mask = brightness < 0.5
    else:
        raise ValueError(f"{field} is invalid: a .npy or .png file")
    if mask.shape != shape:
        raise ValueError(f"{field} has shape {mask.shape}: the allowed shape is (map_height, map_width) = {shape}")
    return mask


def message_line(error: BaseException) -> str:
    """The first line of an exception's message, or its type's name where the message is empty."""
    lines = str(error).strip().splitlines()
    return lines[0] if lines else type(error).__name__


def counted(number: int, noun: str) -> str:
    """``number`` and ``noun``, the noun in the plural (an s added) unless the number is 1: "1 run", "3 runs"
    (every message and report of the package counts this way)."""
    return f"{number} {noun}{'' if number == 1 else 's'}"


def first_line(error: BaseException) -> str:
    """An exception as one line: its type and the first line of its message."""
    lines = str(error).splitlines()
    return f"{type(error).__name__}: {lines[0] if lines else ''}".rstrip(": ")


def check_distance(owner: str, name: str, value: Any, allow_zero: bool = False, optional: bool = False) -> None:
    """A ``ValueError`` naming ``owner.name`` unless ``value`` is a finite distance in metres, > 0 (>= 0 with
    ``allow_zero``), or None with ``optional``."""
    if optional and value is None:
        return
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{owner}.{name}={value!r} is invalid: a finite distance {bound} m"
                         + (", or None (the default)" if optional else ""))


def observation_defaults() -> dict[str, Any]:
    """The defaults of :data:`OBSERVATION_FIELDS`."""
    defaults = {f.name: f.default for f in dataclasses.fields(RadiationSearchConfig)}
    return {name: defaults[name] for name in OBSERVATION_FIELDS}


def complete_observation_kwargs(recorded: dict[str, Any] | None) -> dict[str, Any]:
    """A model's recorded observation options with every field of :data:`OBSERVATION_FIELDS`: one it does not
    record (a field added later) had its default when it was saved. {} (nothing recorded) stays {}."""
    return {**observation_defaults(), **recorded} if recorded else {}


def key_area_mask(config: RadiationSearchConfig) -> np.ndarray:
    """Bool (Y, X) mask of the cells whose centre lies in a key protection area."""
    mask = np.zeros((config.map_height, config.map_width), dtype=bool)
    for area in config.key_areas:
        rows, cols = area_slices(area, config)
        mask[rows, cols] = True
    return mask


def area_slices(area, config: RadiationSearchConfig) -> tuple[slice, slice]:
    """Row and column slices of the cells whose centre lies inside ``area``."""
    x0, y0, x1, y1 = area
    c0, c1 = int(np.ceil(x0 - 0.5)), int(np.floor(x1 - 0.5)) + 1
    r0, r1 = int(np.ceil(y0 - 0.5)), int(np.floor(y1 - 0.5)) + 1
    return slice(max(r0, 0), min(r1, config.map_height)), slice(max(c0, 0), min(c1, config.map_width))
