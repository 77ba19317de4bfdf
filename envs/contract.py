"""The env–policy contract: what a UAV observes, what it can do, and the detection-hold rule.

Everything a policy, an exported per-UAV file, a reference policy or the renderer needs to
know about the environment's interface lives here, once (``docs/model.md`` §3 and §6).
The scanner's sector count is the config field ``n_sectors`` (docs/model.md §3); the functions here take
it, with the paper's 8 as their default, and every layer reads it from the config or the action space.

This module needs only the standard library and numpy, so the plain PettingZoo env imports
no RL framework. ``sb3_murppo.common.networks.action_rules`` applies the same rule to torch tensors,
from these constants; a test checks both give the same actions.
"""

from __future__ import annotations

import math

import numpy as np

# --- The team (docs/model.md §2): m UAVs, one name everywhere: n_uavs ---
POSITIVE_INT_ALLOWED = "an integer >= 1"
"""What a count takes (copies, episodes, timesteps, epochs, seeds, workers): :func:`check_positive_int` says it for
the library, ``sb3_murppo.scripts.help.count_error`` for the command lines' flags."""
TEAM_SIZE_ALLOWED = POSITIVE_INT_ALLOWED


def is_positive_int(value: object) -> bool:
    """Whether ``value`` is a count, :data:`POSITIVE_INT_ALLOWED`: a Python or numpy integer >= 1 (a bool is not)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1


def is_team_size(n_uavs: object) -> bool:
    """Whether ``n_uavs`` is a valid team size m (env config, vec env, algorithms and policies use this)."""
    return is_positive_int(n_uavs)


def check_positive_int(value: object, name: str) -> int:
    """``value`` as an int, or a ``ValueError`` naming ``name``: an integer >= 1 (a bool is not). Counts of the
    env's side (copies) and of the algorithms' (timesteps, epochs) alike."""
    if not is_positive_int(value):
        raise ValueError(f"{name}={value!r} is invalid: {POSITIVE_INT_ALLOWED}")
    return int(value)


def check_seed(seed: object, name: str = "seed") -> int | None:
    """A seed as an int (None stays None), or a ``ValueError`` naming ``name``: an integer >= 0, as
    ``gymnasium.utils.seeding.np_random`` and ``numpy.random.SeedSequence`` need."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{name}={seed!r} is invalid: an integer >= 0 or None")
    return int(seed)


def check_env_kwargs(env_kwargs: object) -> dict:
    """The env's keyword arguments given as one dict (SB3's ``env_kwargs``), copied; None is no arguments."""
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs={env_kwargs!r} is invalid: a dict of the env's keyword arguments (scenario=, "
                         "render_mode= and RadiationSearchConfig fields), or None")
    return dict(env_kwargs or {})


def check_team_size(n_uavs: object) -> int:
    """``n_uavs`` as an int, or a ``ValueError`` naming it and what is allowed."""
    if not is_team_size(n_uavs):
        raise ValueError(f"n_uavs={n_uavs!r} is invalid: {TEAM_SIZE_ALLOWED}")
    return int(n_uavs)


# --- Actions (docs/model.md §3): MultiDiscrete([N_MOVES, n_sectors + 1]) = (move, scan) ---
N_HEADINGS = 8
"""Compass headings of the moves, and the paper's number of scan sectors: k = 1..8 is (k − 1) · 360° / 8,
counter-clockwise from +x."""
SECTOR_COUNTS = (4, 8, 16, 32)
"""The allowed ``n_sectors`` of the scanner (the config field); 8, the paper's, is the default."""
HOVER = 0
"""Move action 0: stay (v = 0)."""
SENSOR_OFF = 0
"""Scan action 0: the sensor is off."""
N_MOVES = 1 + N_HEADINGS
N_SCANS = 1 + N_HEADINGS
"""Scan actions with the paper's 8 sectors; ``scan_actions(n_sectors)`` in general."""
ACTION_NVEC = (N_MOVES, N_SCANS)
"""The paper's action space; ``action_nvec(n_sectors)`` in general."""
HEADING_ANGLES = tuple(k * 2.0 * math.pi / N_HEADINGS for k in range(N_HEADINGS))
"""φ (eq. 4) of move actions 1..8 and ψ (eq. 14) of the paper's scan actions (index k − 1)."""
SECTOR_HALF_ANGLE = math.pi / N_HEADINGS
"""Half-angle of a scan sector when the paper's 8 sectors tile 360°; π / n_sectors in general."""


def scan_actions(n_sectors: int = N_HEADINGS) -> int:
    """How many scan actions ``n_sectors`` sectors give: the sectors and "off"."""
    return 1 + n_sectors


def action_nvec(n_sectors: int = N_HEADINGS) -> tuple[int, int]:
    """The action space ``MultiDiscrete(action_nvec(n_sectors))`` = (move, scan)."""
    return (N_MOVES, scan_actions(n_sectors))


def scan_angles(n_sectors: int = N_HEADINGS) -> tuple[float, ...]:
    """ψ (eq. 14) in radians of scan actions 1..n_sectors (index s − 1): (s − 1) · 2π / n_sectors; the paper's
    ``HEADING_ANGLES`` for 8."""
    return tuple(k * 2.0 * math.pi / n_sectors for k in range(n_sectors))


def n_sectors_of(action_space_nvec) -> int:
    """The scanner's sector count from an action space's ``nvec`` (move, scan)."""
    return int(action_space_nvec[1]) - 1

# --- Observation (docs/model.md §6): 9 floats in [0, 1], the paper's state order ---
OBS_NAMES = ("x", "y", "d", "dir", "t", "n", "x_v", "y_v", "d_v")
OBS_SIZE = len(OBS_NAMES)
OBS_X, OBS_Y, OBS_DISTANCE, OBS_SCAN, OBS_TIME, OBS_TEAM, OBS_ESTIMATE_X, OBS_ESTIMATE_Y, OBS_ESTIMATE_DISTANCE = (
    range(OBS_SIZE))
NOT_DETECTING = 1.0
"""Value of d̂/d_max while the UAV does not detect; a detecting UAV observes d̂/d_max < 1."""
def scan_memory_names(n_sectors: int = N_HEADINGS) -> tuple[str, ...]:
    """The optional tail of the observation (env option ``scan_memory`` > 0, docs/model.md §6), one float per
    sector: slot o is the trace of the sector o sectors counter-clockwise of the current one (1 = scanned at
    this step, × the decay per step since, 0 = not scanned this episode); the paper's 9 floats come first."""
    return tuple(f"scanned_{offset}" for offset in range(n_sectors))


SCAN_MEMORY_NAMES = scan_memory_names()
"""The scan memory's names with the paper's 8 sectors."""


BAND_NAMES = ("d", "n", "x_v", "y_v", "d_v")
"""The fields of one band's block in the observation with several emitters (docs/model.md §11): the paper's
band-specific fields for that band alone."""


def band_names(n_sources: int = 1) -> tuple[str, ...]:
    """The band blocks of the observation: none with one emitter (the paper's 9 floats are its band); with
    k > 1, ``d_j, n_j, x_v_j, y_v_j, d_v_j`` for every band j = 0..k−1, after the paper's 9, which then
    summarise the bands (docs/model.md §11)."""
    if n_sources <= 1:
        return ()
    return tuple(f"{name}_{band}" for band in range(n_sources) for name in BAND_NAMES)


def band_field(band: int, name: str) -> int:
    """The index in the observation of band ``band``'s field ``name`` (one of ``BAND_NAMES``), with several
    emitters."""
    return OBS_SIZE + len(BAND_NAMES) * band + BAND_NAMES.index(name)


COVERAGE_SIDE = 8
"""The team coverage (env option ``team_coverage``, docs/model.md §6) splits the key areas' bounding box into
COVERAGE_SIDE × COVERAGE_SIDE cells."""
TEAM_COVERAGE_NAMES = tuple(f"swept_{row}_{col}" for row in range(COVERAGE_SIDE) for col in range(COVERAGE_SIDE))
"""The team coverage's floats, row by row (row 0 at the smallest y): 1 where a beam that detected nothing
swept the cell's centre at this step, times the decay per step since, 0 if not this episode."""


TEAM_BEARING_FIELDS = ("seen", "move_cos", "move_sin", "scan_cos", "scan_sin", "distance")
"""The team bearing of one emitter (env option ``team_bearing``, docs/model.md §6): 1 once a UAV of the team
has detected it this episode, else 0; then the target, the team's pooled estimate once it has one, else this
UAV's nearest key-area centre: cos and sin of the bearing from this UAV to the target, measured from the
bearing to that centre (the relative move's frame) and from its scan heading (the relative scan's frame),
each v as (1 + v) / 2, and the target's distance over d_max, capped at 1."""


def team_bearing_names(n_sources: int = 1) -> tuple[str, ...]:
    """The team bearing's floats: ``team_<field>`` with one emitter, ``team_<field>_<j>`` per band with k > 1."""
    if n_sources <= 1:
        return tuple(f"team_{field}" for field in TEAM_BEARING_FIELDS)
    return tuple(f"team_{field}_{band}" for band in range(n_sources) for field in TEAM_BEARING_FIELDS)


def observation_names(scan_memory: float = 0.0, n_sectors: int = N_HEADINGS, n_sources: int = 1,
                      team_coverage: float = 0.0, team_bearing: bool = False) -> tuple[str, ...]:
    """The names of a UAV's observation floats, in order: the paper's 9, the band blocks with several emitters,
    the scan memory if it is on, the team coverage if it is on, then the team bearing if it is on. The keywords
    are the config's observation fields (``envs.config.OBSERVATION_FIELDS``)."""
    return (OBS_NAMES + band_names(n_sources) + (scan_memory_names(n_sectors) if scan_memory > 0 else ())
            + (TEAM_COVERAGE_NAMES if team_coverage > 0 else ())
            + (team_bearing_names(n_sources) if team_bearing else ()))


def scan_feature(scan: int, n_sectors: int = N_HEADINGS) -> float:
    """The observation's scan field: s / n_sectors (0 = off)."""
    return scan / float(n_sectors)


def scan_from_feature(value: float, n_sectors: int = N_HEADINGS) -> int:
    """The scan action 0..n_sectors that produced an observation's scan field."""
    return int(round(float(value) * n_sectors))


def heading_towards(dx: float, dy: float, n_headings: int = N_HEADINGS) -> int:
    """Action 1..n_headings whose heading is nearest to the bearing of (dx, dy): a move (8 headings) or a scan
    (``n_headings`` = the sectors)."""
    return int(round(math.atan2(dy, dx) / (2.0 * math.pi / n_headings))) % n_headings + 1


def next_heading(scan: int, turns: int = 1, n_headings: int = N_HEADINGS) -> int:
    """The heading ``turns`` sectors counter-clockwise of ``scan`` (an idle sensor counts as heading 1)."""
    return (max(scan, 1) - 1 + turns) % n_headings + 1


def band_hold_fields(n_sources: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The observation indices of every band's d and n, which the detection hold reads with several emitters
    (docs/model.md §11); ``((), ())`` with one emitter."""
    if n_sources <= 1:
        return (), ()
    return (tuple(band_field(band, "d") for band in range(n_sources)),
            tuple(band_field(band, "n") for band in range(n_sources)))


def band_team_at_most(n_uavs: int, min_detecting: int) -> float:
    """The band hold's bound on a band's n field (|V_M^j| / m): at most min_detecting UAVs detect it, read
    halfway to the next count so that float32 rounding cannot move it."""
    return (min_detecting + 0.5) / n_uavs


def holds(observations: np.ndarray, band_hold: tuple[int, int, int] | None = None) -> np.ndarray:
    """Where the detection hold decides the action (docs/model.md §9.3): the observation shows a detection
    (d̂/d_max < 1). With several emitters (``band_hold`` = (n_sources, n_uavs, min_detecting), docs/model.md
    §11) only while a band the UAV detects needs it: one that at most min_detecting UAVs detect."""
    observations = np.asarray(observations)
    if band_hold is None or band_hold[0] <= 1:
        return observations[..., OBS_DISTANCE] < NOT_DETECTING
    n_sources, n_uavs, min_detecting = band_hold
    distances, teams = band_hold_fields(n_sources)
    needed = ((observations[..., list(distances)] < NOT_DETECTING)
              & (observations[..., list(teams)] <= band_team_at_most(n_uavs, min_detecting)))
    return needed.any(axis=-1)


def is_detecting(observation: np.ndarray, band_hold: tuple[int, int, int] | None = None) -> bool:
    """Does the detection hold act on this observation (:func:`holds`; with one emitter: a detection at the last
    step, d̂/d_max < 1)?"""
    return bool(holds(observation, band_hold))


def held_action(observation: np.ndarray, n_sectors: int = N_HEADINGS) -> np.ndarray:
    """The detection hold's action (docs/model.md §9.3): hover and keep the scan heading."""
    return np.array([HOVER, scan_from_feature(observation[OBS_SCAN], n_sectors)], dtype=np.int64)


def apply_detection_hold(observations: np.ndarray, actions: np.ndarray, n_sectors: int = N_HEADINGS,
                         band_hold: tuple[int, int, int] | None = None) -> np.ndarray:
    """The detection hold on numpy batches: rows where :func:`holds` get :func:`held_action`.

    ``observations`` (..., observation size), ``actions`` (..., 2) integers; returns a new int64 array.
    """
    observations = np.asarray(observations)
    detecting = holds(observations, band_hold)
    held = np.stack([np.full(detecting.shape, HOVER, dtype=np.int64),
                     np.rint(observations[..., OBS_SCAN] * n_sectors).astype(np.int64)], axis=-1)
    return np.where(detecting[..., None], held, np.asarray(actions, dtype=np.int64))


def band_hold_of(config) -> tuple[int, int, int] | None:
    """``band_hold`` for a ``RadiationSearchConfig``: (n_sources, n_uavs, min_detecting) with several emitters,
    None with one (the paper's hold)."""
    return None if config.n_sources == 1 else (config.n_sources, config.n_uavs, config.min_detecting)
