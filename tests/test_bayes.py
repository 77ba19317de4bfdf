"""The Bayesian searcher (envs/bayes.py, docs/model.md §8.1): its posterior update by hand, its motion model,
its hold, and its play on every preset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

import envs
from envs.bayes import BayesPolicy
from envs.contract import HOVER, OBS_DISTANCE, OBS_SCAN, OBS_X, OBS_Y
from envs.reference_policies import make_reference_policy
from sb3_murppo.evaluation.episodes import evaluate_team


def coarse_policy(**config) -> BayesPolicy:
    """A 4-cell posterior (100 m cells over the 200 × 200 m key area centred at (500, 500))."""
    env = envs.RadiationSearchEnv(scenario="easy", track_sensing_table=False, **config)
    return BayesPolicy(env, cell_size=100.0)


def hand_terms(policy: BayesPolicy, position, scan: int):
    """Distance, bearing offset, σ and μ of each of the 4 cells, from the model's formulas (docs/model.md §2-3)."""
    cfg = policy.config
    centres = [(450.0, 450.0), (550.0, 450.0), (450.0, 550.0), (550.0, 550.0)]
    constant = 20 * math.log10(cfg.frequency_hz) + 20 * math.log10(4 * math.pi / 3e8)
    half = 0.5 * math.sqrt(2) * 100.0
    terms = []
    for cx, cy in centres:
        d = math.hypot(cx - position[0], cy - position[1])
        heading = (scan - 1) * math.pi / 4
        off = abs((math.atan2(cy - position[1], cx - position[0]) - heading + math.pi) % (2 * math.pi) - math.pi)
        near = max(d, half)
        sigma = math.sqrt(cfg.shadowing_sigma_db ** 2 + (20 / math.log(10) * half / near) ** 2)
        mu = cfg.transmit_power_dbm - (20 * math.log10(max(d, 1.0)) + constant)
        terms.append((d, off, math.atan2(half, near), sigma, mu))
    return terms


def test_the_grid_covers_the_key_area_with_a_uniform_prior():
    policy = coarse_policy()
    np.testing.assert_array_equal(policy.cells, [[450, 450], [550, 450], [450, 550], [550, 550]])
    np.testing.assert_array_equal(policy.prior, [0.25] * 4)


def test_a_non_detection_by_hand():
    """Posterior ∝ prior · (1 − covered · Φ((μ − RSSI_th) / σ)), σ² = σ_shadow² + (8.686 · half-diagonal / d)²."""
    policy = coarse_policy(shadowing_sigma_db=4.0)
    position, scan = np.array([250.0, 450.0]), 1  # west of the area, the beam pointing east (+x)
    policy.update(position, scan, None)
    threshold = policy.radio.threshold
    expected = []
    for _d, off, extent, sigma, mu in hand_terms(policy, position, scan):
        covered = off <= math.pi / 8 - extent
        expected.append(0.25 * (1 - covered * norm.cdf((mu - threshold) / sigma)))
    expected = np.array(expected) / sum(expected)
    np.testing.assert_allclose(policy.posterior, expected, rtol=1e-12)
    # the beam covers the row y = 450: (450, 450) at d_max (P_det = ½) lost more than (550, 450) beyond it
    assert policy.posterior[0] < policy.posterior[1] < policy.posterior[2] == policy.posterior[3]


def test_a_detection_by_hand():
    """Posterior ∝ prior · covered · φ((r̂ − μ) / σ) / σ with r̂ = P0 − 10 n log10 d̂ (eq. 11 inverted)."""
    policy = coarse_policy(shadowing_sigma_db=4.0)
    position, scan, measured = np.array([300.0, 500.0]), 1, 180.0
    policy.update(position, scan, measured)
    rssi = policy.radio.reference_power - 10 * 2.0 * math.log10(measured)
    expected = []
    for _d, off, extent, sigma, mu in hand_terms(policy, position, scan):
        covered = off <= math.pi / 8 + extent
        expected.append(0.25 * max(covered * norm.pdf((rssi - mu) / sigma) / sigma, policy.floor))
    expected = np.array(expected) / sum(expected)
    np.testing.assert_allclose(policy.posterior, expected, rtol=1e-12)
    assert np.argmax(policy.posterior) == 0  # (450, 450) is 158 m away, (550, ·) 255 m: d̂ = 180 m favours it


def test_the_nlos_loss_enters_the_expected_power():
    policy = coarse_policy(nlos_db_per_cell=1.5)
    policy.obstacles = np.zeros_like(policy.obstacles)
    policy.obstacles[440:460, 400:410] = True  # a 10-cell-thick wall across the row y = 450, x = 400..409
    position = np.array([350.5, 450.5])
    distances = np.hypot(*(policy.cells - position).T)
    power = policy._expected_power(position, distances)
    free = policy.radio.powers_at(distances)
    assert power[0] == pytest.approx(free[0] - 1.5 * 10)  # (450, 450): the ray crosses the wall's 10 cells
    assert power[1] == pytest.approx(free[1] - 1.5 * 10)
    np.testing.assert_allclose(power[2:], free[2:])  # the rays to y = 550 pass above the wall


def test_the_walk_spreads_the_posterior_inside_the_key_area():
    env = envs.RadiationSearchEnv(scenario="hard", track_sensing_table=False)
    policy = BayesPolicy(env)
    policy.posterior = np.zeros_like(policy.posterior)
    policy.posterior[len(policy.posterior) // 2 + policy.shape[1] // 2] = 1.0  # all mass on one central cell
    for _ in range(100):  # 100 steps at 0.5 m/step: 100 · 0.5² / 2 = 12.5 m² per axis
        policy.walk()
    assert policy.posterior.sum() == pytest.approx(1.0)
    assert np.count_nonzero(policy.posterior > 1e-6) > 1
    spread = policy.posterior @ np.sum((policy.cells - policy.mean) ** 2, axis=1)
    assert spread == pytest.approx(2 * 12.5, rel=1e-9)  # the walk's variance, exactly (both axes)
    still = BayesPolicy(envs.RadiationSearchEnv(scenario="paper", track_sensing_table=False))
    before = still.posterior.copy()
    still.walk()
    np.testing.assert_array_equal(still.posterior, before)  # a hovering source: nothing to spread


def test_a_detecting_uav_holds_and_the_others_scan_where_the_source_may_be():
    env = envs.RadiationSearchEnv(scenario="easy", track_sensing_table=False)
    policy = BayesPolicy(env)
    observations, _ = env.reset(seed=3)
    policy.reset()
    policy(observations)
    detecting = dict(observations)
    obs = detecting["uav_0"].copy()
    obs[OBS_DISTANCE], obs[OBS_SCAN] = 0.4, 3 / 8
    detecting["uav_0"] = obs
    actions = policy(detecting)
    np.testing.assert_array_equal(actions["uav_0"], [HOVER, 3])
    for agent in ("uav_1", "uav_2"):
        position = np.asarray(observations[agent][[OBS_X, OBS_Y]], dtype=float) * 1000
        move, scan = (int(a) for a in actions[agent])
        chances = [policy.posterior @ policy.detection_probability(position, s) for s in range(1, 9)]
        assert 1 <= scan <= 8 and chances[scan - 1] >= max(chances) - 0.05  # (chances from before the move)


@pytest.mark.parametrize("scenario", ["paper", "easy", "hard"])
def test_bayes_plays_every_preset_and_localizes(scenario):
    env = envs.RadiationSearchEnv(scenario=scenario, track_sensing_table=False)
    metrics = evaluate_team(env, make_reference_policy("bayes", env), 3, seed=0)
    assert metrics["episodes_localized"] >= 2 and 0 < metrics["localization_rate"] <= 1


def test_bad_cell_size_is_refused():
    env = envs.RadiationSearchEnv(scenario="easy")
    with pytest.raises(ValueError, match="cell_size=0"):
        BayesPolicy(env, cell_size=0)


def test_enjoy_and_the_evaluation_take_bayes_by_name(tmp_path, capsys):
    import json

    from sb3_murppo.evaluation import protocol
    from sb3_murppo.scripts import enjoy

    assert protocol.parse_policy("bayes") == protocol.PolicySpec("bayes")
    out = tmp_path / "bayes.json"
    assert enjoy.main(["--algo", "bayes", "--n-episodes", "2", "--no-render", "--scenario", "easy",
                       "--json", str(out)]) == 0
    episodes = json.loads(out.read_text())
    assert "bayes: mean localization rate" in capsys.readouterr().out
    assert len(episodes["episodes"] if isinstance(episodes, dict) else episodes) == 2


def test_with_own_readings_each_uav_learns_only_from_its_own_scans():
    """own_readings (the information a per-UAV policy has): UAV i's posterior is the shared filter fed UAV i's
    readings alone."""
    env = envs.RadiationSearchEnv(scenario="easy", track_sensing_table=False)
    own = BayesPolicy(env, own_readings=True)
    observations, _ = env.reset(seed=4)
    own.reset()
    own(observations)
    observations, *_ = env.step({a: np.array([0, 1 + i]) for i, a in enumerate(env.agents)})
    own(observations)
    for agent in env.possible_agents:
        alone = BayesPolicy(env)
        obs = observations[agent]
        position = np.asarray(obs[[OBS_X, OBS_Y]], dtype=np.float64) * 1000.0
        distance = float(obs[OBS_DISTANCE]) * env.config.d_max if obs[OBS_DISTANCE] < 1.0 else None
        alone.update(position, int(round(obs[OBS_SCAN] * 8)), distance)
        np.testing.assert_allclose(own._own[agent], alone.posterior, rtol=1e-12)
    assert not np.allclose(own._own["uav_0"], own._own["uav_1"])  # different sectors, different posteriors
    with pytest.raises(ValueError, match="own_readings='yes'"):
        BayesPolicy(env, own_readings="yes")
    with pytest.raises(ValueError, match="own_readings=True is invalid with several emitters"):
        make_reference_policy("bayes", envs.RadiationSearchEnv(scenario="multi"), own_readings=True)


def test_the_line_of_sight_table_follows_the_grid():
    """The searcher's line of sight uses an obstacle table made once for the env's read-only grid, a new one
    for a new read-only grid, and none for a grid that can change in place; the same powers either way."""
    policy = coarse_policy(nlos_db_per_cell=1.5)
    position = np.array([350.5, 450.5])
    distances = np.hypot(*(policy.cells - position).T)
    assert not policy.obstacles.flags.writeable  # the env's grid
    table = policy._obstacle_table()
    assert table is not None and policy._obstacle_table() is table
    sampled = policy.obstacles.copy()  # writeable: no table
    policy.obstacles = sampled
    assert policy._obstacle_table() is None
    expected = policy._expected_power(position, distances)
    sampled.setflags(write=False)
    assert policy._obstacle_table() is not table
    np.testing.assert_array_equal(policy._expected_power(position, distances), expected)
