"""Reference policies with no learning (docs/model.md §8): the floor and the ceiling of the task.

Each is a callable ``policy(observations) -> actions`` over PettingZoo dicts; a policy with
memory has ``reset()``, which the episode loop calls at the start of every episode. ``random``
and ``sweep`` read only what a UAV can know (its observation and the public scenario:
map size and key areas). ``bayes`` (:mod:`envs.bayes`) reads every UAV's observation, the public
city map and the scenario's constants, and keeps a posterior over the source. ``oracle`` also
reads the environment's privileged state (the source position, the obstacles and the other UAVs)
and is the bound learned policies are measured against. It is greedy (no path planning), so it
is an upper reference, not a proven optimum.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from envs.bayes import KnownSourcesPolicy, make_bayes_policy
from envs.config import check_distance
from envs.contract import (
    HOVER,
    N_MOVES,
    OBS_SCAN,
    OBS_X,
    OBS_Y,
    action_nvec,
    band_hold_of,
    heading_towards,
    held_action,
    is_detecting,
    next_heading,
    scan_from_feature,
)
from envs.geometry import UNIT_VECTORS
from envs.radiation_search import RadiationSearchEnv
from envs.rewards import key_area_centres


class RandomPolicy:
    """Uniform random (move, scan) for every UAV."""

    def __init__(self, env: RadiationSearchEnv, seed: int | None = None):
        self.rng = np.random.default_rng(seed)
        self.agents = list(env.possible_agents)
        self.nvec = action_nvec(env.config.n_sectors)

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {agent: self.rng.integers(0, self.nvec) for agent in observations}


class SweepPolicy:
    """Rotate the scanner through its sectors, fly to the nearest key area, hold once detecting.

    Uses the observation (position, d̂, scan heading) and the public scenario only. A UAV
    that did not move after a move action was blocked and turns its heading by 45° until free.
    """

    def __init__(self, env: RadiationSearchEnv, arrive_radius: float = 30.0):
        check_distance("SweepPolicy", "arrive_radius", arrive_radius, allow_zero=True)
        cfg = env.config
        self.size = np.array([cfg.map_width, cfg.map_height], dtype=np.float64)
        self.centres = np.array(key_area_centres(cfg.key_areas))
        self.arrive_radius = arrive_radius
        self.n_sectors = cfg.n_sectors
        self.band_hold = band_hold_of(cfg)
        self.reset()

    def reset(self) -> None:
        """Forget the last episode's positions and turns (the episode loop calls it at every reset)."""
        self._last: dict[str, tuple[np.ndarray, int]] = {}
        self._turn: dict[str, int] = {}

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        actions = {}
        for agent, obs in observations.items():
            scan = scan_from_feature(obs[OBS_SCAN], self.n_sectors)
            position = np.asarray(obs[[OBS_X, OBS_Y]], dtype=np.float64) * self.size
            if is_detecting(obs, self.band_hold):  # hover and keep the beam (the detection hold)
                actions[agent] = held_action(obs, self.n_sectors)
                continue
            last = self._last.get(agent)
            if last is not None and last[1] != 0 and np.allclose(last[0], position):
                self._turn[agent] = self._turn.get(agent, 0) + 1  # blocked: turn 45°
            offsets = self.centres - position
            target = offsets[np.argmin(np.hypot(offsets[:, 0], offsets[:, 1]))]
            move = HOVER
            if math.hypot(*target) > self.arrive_radius:
                move = next_heading(heading_towards(*target), self._turn.get(agent, 0))
            actions[agent] = np.array([move, scan % self.n_sectors + 1])
            self._last[agent] = (position, move)
        return actions


class OraclePolicy:
    """Knows the source: points every beam at it and flies towards it, keeping ``D`` apart.

    Each UAV approaches to within ``approach_distance`` (default d_max / 4, where noise
    rarely pushes the RSSI under the threshold), taking the free heading that brings it
    closest (obstacles, map edges and UAVs already moved this step are checked).
    """

    def __init__(self, env: RadiationSearchEnv, approach_distance: float | None = None):
        check_distance("OraclePolicy", "approach_distance", approach_distance, allow_zero=True, optional=True)
        self.env = env
        cfg = env.config
        self.approach_distance = cfg.d_max / 4.0 if approach_distance is None else approach_distance

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        env = self.env
        cfg = env.config
        sx, sy = env.source_position
        positions = env.uav_positions.copy()
        actions = {}
        for agent in observations:
            i = env.agent_name_mapping[agent]
            x, y = positions[i]
            move = HOVER
            if math.hypot(sx - x, sy - y) > self.approach_distance:
                best = math.hypot(sx - x, sy - y)
                for k in range(1, N_MOVES):
                    cos_phi, sin_phi = UNIT_VECTORS[k - 1]
                    nx, ny = x + cfg.speed * cos_phi, y + cfg.speed * sin_phi
                    if not (0 <= nx < cfg.map_width and 0 <= ny < cfg.map_height):
                        continue
                    if env.obstacles[int(ny), int(nx)]:
                        continue
                    others = np.delete(positions, i, axis=0)
                    if len(others) and np.min(np.hypot(others[:, 0] - nx, others[:, 1] - ny)) < cfg.safe_distance:
                        continue
                    if any(int(ox) == int(nx) and int(oy) == int(ny) for ox, oy in others):
                        continue
                    distance = math.hypot(sx - nx, sy - ny)
                    if distance < best:
                        best, move = distance, k
                if move:
                    cos_phi, sin_phi = UNIT_VECTORS[move - 1]
                    positions[i] = (x + cfg.speed * cos_phi, y + cfg.speed * sin_phi)
            x, y = positions[i]  # the beam is pointed from where the UAV will be after its move
            scan = heading_towards(sx - x, sy - y, cfg.n_sectors) if (sx, sy) != (x, y) else 1
            actions[agent] = np.array([move, scan])
        return actions


def make_oracle_policy(env: RadiationSearchEnv, **kwargs: Any):
    """``oracle`` for ``env``: :class:`OraclePolicy` with one emitter; with several, ``bayes``'s planner on the
    true positions (:class:`envs.bayes.KnownSourcesPolicy`)."""
    return OraclePolicy(env, **kwargs) if env.config.n_sources == 1 else KnownSourcesPolicy(env, **kwargs)


POLICIES = {"random": RandomPolicy, "sweep": SweepPolicy, "bayes": make_bayes_policy, "oracle": make_oracle_policy}
"""The reference policies by name: the one list the commands and the evaluation offer."""


def make_reference_policy(name: str, env: RadiationSearchEnv, **kwargs: Any):
    """``random``, ``sweep``, ``bayes`` or ``oracle`` for ``env`` (the oracle keeps a reference to it)."""
    if name not in POLICIES:
        raise ValueError(f"reference policy {name!r} is unknown: allowed are {sorted(POLICIES)}")
    return POLICIES[name](env, **kwargs)
