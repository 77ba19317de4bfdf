"""The env–policy contract: what a UAV observes, what it can do, and the detection-hold rule.

Everything a policy, an exported per-UAV file, a reference policy or the renderer needs to
know about the environment's interface lives here, once (``docs/model.md`` §3 and §6).
Change the number of headings here and every layer follows.

This module needs only the standard library and numpy, so the plain PettingZoo env imports
no RL framework. ``sb3_murppo.common.networks.action_rules`` applies the same rule to torch tensors,
from these constants; a test checks both give the same actions.
"""

from __future__ import annotations

import math

import numpy as np

# --- The team (docs/model.md §2): m UAVs, one name everywhere: n_uavs ---
TEAM_SIZE_ALLOWED = "an integer >= 1"


def is_team_size(n_uavs: object) -> bool:
    """Whether ``n_uavs`` is a valid team size m (env config, vec env, algorithms and policies use this)."""
    return isinstance(n_uavs, (int, np.integer)) and not isinstance(n_uavs, bool) and n_uavs >= 1


def check_team_size(n_uavs: object) -> int:
    """``n_uavs`` as an int, or a ``ValueError`` naming it and what is allowed."""
    if not is_team_size(n_uavs):
        raise ValueError(f"n_uavs={n_uavs!r} is invalid: {TEAM_SIZE_ALLOWED}")
    return int(n_uavs)


# --- Actions (docs/model.md §3): MultiDiscrete([N_MOVES, N_SCANS]) = (move, scan) ---
N_HEADINGS = 8
"""Compass headings of the moves and of the scan sectors: k = 1..8 is (k − 1) · 360° / 8, counter-clockwise from +x."""
HOVER = 0
"""Move action 0: stay (v = 0)."""
SENSOR_OFF = 0
"""Scan action 0: the sensor is off."""
N_MOVES = 1 + N_HEADINGS
N_SCANS = 1 + N_HEADINGS
ACTION_NVEC = (N_MOVES, N_SCANS)
HEADING_ANGLES = tuple(k * 2.0 * math.pi / N_HEADINGS for k in range(N_HEADINGS))
"""φ (eq. 4) and ψ (eq. 14) in radians of actions 1..N_HEADINGS (index k − 1)."""
SECTOR_HALF_ANGLE = math.pi / N_HEADINGS
"""Half-angle of a scan sector when the sectors tile 360°."""

# --- Observation (docs/model.md §6): 9 floats in [0, 1], the paper's state order ---
OBS_NAMES = ("x", "y", "d", "dir", "t", "n", "x_v", "y_v", "d_v")
OBS_SIZE = len(OBS_NAMES)
OBS_X, OBS_Y, OBS_DISTANCE, OBS_SCAN, OBS_TIME, OBS_TEAM, OBS_ESTIMATE_X, OBS_ESTIMATE_Y, OBS_ESTIMATE_DISTANCE = (
    range(OBS_SIZE))
NOT_DETECTING = 1.0
"""Value of d̂/d_max while the UAV does not detect; a detecting UAV observes d̂/d_max < 1."""
SCAN_MEMORY_NAMES = tuple(f"scanned_{offset}" for offset in range(N_HEADINGS))
"""The optional tail of the observation (env option ``scan_memory`` > 0, docs/model.md §6): slot o is the
trace of the heading o sectors counter-clockwise of the current one (1 = scanned at this step, × the decay
per step since, 0 = not scanned this episode); the paper's 9 floats come first, unchanged."""


def observation_names(scan_memory: float = 0.0) -> tuple[str, ...]:
    """The names of a UAV's observation floats, in order: the paper's 9, then the scan memory if it is on."""
    return OBS_NAMES + (SCAN_MEMORY_NAMES if scan_memory > 0 else ())


def scan_feature(scan: int) -> float:
    """The observation's scan field: s / N_HEADINGS (0 = off)."""
    return scan / float(N_HEADINGS)


def scan_from_feature(value: float) -> int:
    """The scan action 0..N_HEADINGS that produced an observation's scan field."""
    return int(round(float(value) * N_HEADINGS))


def heading_towards(dx: float, dy: float) -> int:
    """Action 1..N_HEADINGS whose heading is nearest to the bearing of (dx, dy)."""
    return int(round(math.atan2(dy, dx) / (2.0 * math.pi / N_HEADINGS))) % N_HEADINGS + 1


def next_heading(scan: int, turns: int = 1) -> int:
    """The heading ``turns`` sectors counter-clockwise of ``scan`` (an idle sensor counts as heading 1)."""
    return (max(scan, 1) - 1 + turns) % N_HEADINGS + 1


def is_detecting(observation: np.ndarray) -> bool:
    """Does this observation show a detection at the last step (d̂/d_max < 1)?"""
    return bool(observation[OBS_DISTANCE] < NOT_DETECTING)


def held_action(observation: np.ndarray) -> np.ndarray:
    """The detection hold's action (docs/model.md §9.3): hover and keep the scan heading."""
    return np.array([HOVER, scan_from_feature(observation[OBS_SCAN])], dtype=np.int64)


def apply_detection_hold(observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The detection hold on numpy batches: rows whose observation shows a detection get :func:`held_action`.

    ``observations`` (..., OBS_SIZE), ``actions`` (..., 2) integers; returns a new int64 array.
    """
    observations = np.asarray(observations)
    detecting = observations[..., OBS_DISTANCE] < NOT_DETECTING
    held = np.stack([np.full(detecting.shape, HOVER, dtype=np.int64),
                     np.rint(observations[..., OBS_SCAN] * N_HEADINGS).astype(np.int64)], axis=-1)
    return np.where(detecting[..., None], held, np.asarray(actions, dtype=np.int64))
