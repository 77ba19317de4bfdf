"""Several emitters on their own bands (docs/model.md §11): the config, detection per band, localization per
emitter, the generalised rewards, the observation's band blocks, the infos, the reset option, the ``multi``
preset, ``bayes`` and ``oracle`` with several emitters, and the evaluation's ``emitters`` grid."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import envs
from envs.contract import NOT_DETECTING, OBS_DISTANCE, OBS_SIZE, OBS_TEAM, band_field, band_names, observation_names
from envs.radio import RadioModel
from envs.rewards import REWARD_COMPONENTS, perception_reward

# three emitters in the free key area of ``easy`` (no buildings), and four UAVs west of them
SOURCES = [(520.0, 500.0), (520.0, 560.0), (470.0, 440.0)]
UAVS = [(420.5, 500.5), (440.5, 520.5), (440.5, 480.5), (600.5, 600.5)]


def three_emitters(**overrides) -> envs.RadiationSearchEnv:
    kwargs = {"scenario": "easy", "n_uavs": 4, "n_sources": 3, "track_sensing_table": False,
              "source_powers_dbm": (20.0, 20.0, 19.0), "source_frequencies_hz": (2.4e9, 2.6e9, 2.8e9),
              **overrides}
    return envs.RadiationSearchEnv(**kwargs)


def placed(env, seed: int = 0):
    return env.reset(seed=seed, options={"source_positions": SOURCES, "uav_positions": UAVS})


def scans(env, scan_by_uav: dict[int, int]):
    return {agent: np.array([0, scan_by_uav.get(i, 0)]) for i, agent in enumerate(env.agents)}


def test_the_config_checks_every_band_field():
    config = envs.make_config(n_sources=2, source_powers_dbm=[20.0, 18.0])
    assert config.source_powers == (20.0, 18.0) and config.source_frequencies == (2.4e9, 2.4e9)
    assert envs.make_config().source_powers == (20.0,)
    for overrides, field in [({"n_sources": 0}, "n_sources"), ({"n_sources": 9}, "n_sources"),
                             ({"n_sources": 2.0}, "n_sources"),
                             ({"n_sources": 2, "source_powers_dbm": (20.0,)}, "source_powers_dbm"),
                             ({"n_sources": 2, "source_powers_dbm": (20.0, float("nan"))}, "source_powers_dbm"),
                             ({"n_sources": 2, "source_frequencies_hz": (2.4e9, -1.0)}, "source_frequencies_hz"),
                             ({"n_sources": 2, "source_frequencies_hz": (2.4e9, "fast")}, "source_frequencies_hz")]:
        with pytest.raises(ValueError, match=f"RadiationSearchConfig.{field}="):
            envs.make_config(**overrides)
    # a stronger emitter would be heard beyond the beam's radius d_max: refused by name, with the numbers
    with pytest.raises(ValueError, match=r"source_powers_dbm=.*emitter 1 .* heard beyond d_max=200 m"):
        envs.make_config(n_sources=2, source_powers_dbm=(20.0, 23.0))
    with pytest.raises(ValueError, match=r"source_frequencies_hz=.*emitter 0"):
        envs.make_config(source_frequencies_hz=(1.0e9,))


def test_the_multi_preset_and_its_bands_for_fewer_emitters():
    multi = envs.make_config("multi")
    assert (multi.n_uavs, multi.n_sources, multi.obstacle_density) == (6, 3, 0.12)
    assert multi.source_frequencies == (2.4e9, 2.6e9, 2.8e9) and multi.source_powers == (20.0, 20.0, 19.0)
    assert envs.make_config("multi", n_sources=2).source_frequencies == (2.4e9, 2.6e9)
    assert multi.observation_size == OBS_SIZE + 5 * 3 == len(observation_names(0.0, 8, 3))
    assert envs.make_config("multi", scan_memory=0.9).observation_size == OBS_SIZE + 15 + 8
    assert band_names(1) == () and band_names(2)[:5] == ("d_0", "n_0", "x_v_0", "y_v_0", "d_v_0")


def test_a_scan_reads_every_band_and_each_emitter_is_localized_on_its_own():
    """UAVs 0-2 scan east, where emitter 0 is; which emitter each beam covers and hears is worked out here from
    eq. (1), the band's own power and frequency and the shared threshold (docs/model.md §11)."""
    env = three_emitters()
    placed(env)
    _, rewards, _, _, infos = env.step(scans(env, {0: 1, 1: 1, 2: 1}))
    radios = env.radios
    for i in range(3):
        info = infos[f"uav_{i}"]
        x, y = UAVS[i]
        in_beam = [abs(math.atan2(sy - y, sx - x)) <= math.pi / 8 for sx, sy in SOURCES]
        heard = [radios[j].power_at(math.dist((x, y), SOURCES[j])) > radios[j].threshold for j in range(3)]
        expected = [a and b for a, b in zip(in_beam, heard)]
        assert info["detected_sources"] == expected
        for j, seen in enumerate(expected):  # noise-free ranging on each band is exact (eq. 11 with its own P0)
            distance = info["source_distances_est"][j]
            assert (distance is None) == (not seen)
            if seen:
                assert distance == pytest.approx(math.dist((x, y), SOURCES[j]), rel=1e-9)
        assert info["detected"] == any(expected)
    assert infos["uav_0"]["detected_sources"] == [True, False, False]
    assert infos["uav_3"]["detected_sources"] == [False, False, False]
    team = infos["uav_0"]
    assert team["localized_sources"] == [True, False, False]  # three UAVs on emitter 0 only
    assert team["localized"] is False and team["error"] is None  # localized means every emitter
    assert team["source_errors"][0] == pytest.approx(0.0, abs=1e-6) and team["source_errors"][1:] == [None, None]
    assert team["source_estimates"][0] == pytest.approx(SOURCES[0], abs=1e-6)
    assert team["source_estimates"][1:] == [None, None]
    assert team["source_positions"] == SOURCES
    assert team["episode_source_localization_rates"] == [1 / env.config.max_steps, 0.0, 0.0]
    assert team["n_detecting"] == 3


def test_the_rewards_sum_the_emitter_terms_and_pay_the_no_detection_penalty_once():
    """docs/model.md §11: perception, first perception, localization and lost track per emitter, summed."""
    env = three_emitters()
    cfg = env.config
    placed(env)
    _, rewards, _, _, infos = env.step(scans(env, {0: 1, 1: 1, 2: 1}))
    for i in range(4):
        info = infos[f"uav_{i}"]
        terms = info["components"]
        seen = [d for d in info["source_distances_est"] if d is not None]
        assert terms["perception"] == pytest.approx(sum(perception_reward(d, cfg) for d in seen))
        assert terms["first_perception"] == pytest.approx(cfg.r_first_perception * len(seen))
        assert terms["localization"] == pytest.approx(cfg.r_localization * 1)  # emitter 0 only, paid to all
        assert terms["no_detection"] == (0.0 if seen else cfg.p_no_detection)
        assert rewards[f"uav_{i}"] == pytest.approx(sum(terms[name] for name in REWARD_COMPONENTS))
    # the next step every UAV turns its sensor off: each loses what it detected, band by band
    _, rewards, _, _, later = env.step(scans(env, {}))
    for i in range(4):
        lost = sum(infos[f"uav_{i}"]["detected_sources"])
        assert later[f"uav_{i}"]["components"]["lost_track"] == pytest.approx(cfg.p_lost_track * lost)
        assert later[f"uav_{i}"]["components"]["no_detection"] == cfg.p_no_detection


def test_the_observation_summarises_the_bands_then_shows_each():
    env = three_emitters()
    placed(env)
    observations, *_, infos = env.step(scans(env, {0: 1, 1: 1, 2: 1}))
    cfg = env.config
    assert observations["uav_0"].shape == (cfg.observation_size,) == (OBS_SIZE + 15,)
    for i in range(4):
        obs, info = observations[f"uav_{i}"], infos[f"uav_{i}"]
        distances = [d for d in info["source_distances_est"] if d is not None]
        # the paper's d is the nearest detected emitter's (the detection hold reads it), n counts any band
        expected = min(distances) / cfg.d_max if distances else NOT_DETECTING
        assert obs[OBS_DISTANCE] == pytest.approx(expected, abs=1e-6)
        assert obs[OBS_TEAM] == pytest.approx(3 / 4)
        for j in range(3):
            d = info["source_distances_est"][j]
            assert obs[band_field(j, "d")] == pytest.approx(NOT_DETECTING if d is None else d / cfg.d_max, abs=1e-6)
        for j in range(3):
            detecting = sum(infos[f"uav_{u}"]["detected_sources"][j] for u in range(4))
            assert obs[band_field(j, "n")] == pytest.approx(detecting / 4)
        # emitter 0 is localized: every UAV's band-0 estimate is the team's trilateration
        assert obs[band_field(0, "x_v")] == pytest.approx(SOURCES[0][0] / cfg.map_width, abs=1e-6)


def test_one_emitter_infos_repeat_the_paper_keys():
    env = envs.RadiationSearchEnv(scenario="easy", track_sensing_table=False)
    env.reset(seed=3, options={"source_position": (500.0, 500.0),
                               "uav_positions": [(420.5, 500.5), (440.5, 520.5), (440.5, 480.5)]})
    _, _, _, _, infos = env.step({a: np.array([0, 1]) for a in env.agents})
    info = infos["uav_0"]
    assert info["localized"] and info["localized_sources"] == [True]
    assert info["source_errors"] == [info["error"]] and info["source_estimates"] == [info["estimate"]]
    assert info["source_positions"] == [info["source_position"]] == [(500.0, 500.0)]
    assert info["detected_sources"] == [info["detected"]] and info["source_distances_est"] == [info["distance_est"]]
    assert info["episode_source_localization_rates"] == [info["episode_localization_rate"]]
    # one emitter given as a 1-tuple of powers is the paper's radio
    assert RadioModel(20.0, 2.4e9, 2.0, 200.0).threshold == envs.RadiationSearchEnv(
        source_powers_dbm=(20.0,)).radios[0].threshold


def test_the_source_positions_reset_option_is_checked():
    env = three_emitters()
    with pytest.raises(ValueError, match="source_positions=.* 3 points"):
        env.reset(options={"source_positions": SOURCES[:2]})
    with pytest.raises(ValueError, match="n_sources=3: give source_positions"):
        env.reset(options={"source_position": SOURCES[0]})
    with pytest.raises(ValueError, match="both given"):
        env.reset(options={"source_position": SOURCES[0], "source_positions": SOURCES})
    with pytest.raises(ValueError, match="outside the map"):
        env.reset(options={"source_positions": [SOURCES[0], SOURCES[1], (2000.0, 5.0)]})
    city = envs.RadiationSearchEnv(scenario="multi", track_sensing_table=False)
    building = np.argwhere(city.obstacles)[0]
    with pytest.raises(ValueError, match="inside a building"):
        city.reset(options={"source_positions": [(500.0, 500.0), (500.0, 510.0),
                                                 (float(building[1]) + 0.5, float(building[0]) + 0.5)]})
    observations, infos = city.reset(seed=0, options={"source_positions": SOURCES})
    assert infos["uav_0"]["source_positions"] == SOURCES


def test_a_walking_noisy_multi_world_is_the_same_in_both_backends():
    """Every emitter walks and every covered band draws its shadowing, from each copy's own generator."""
    kwargs = {"scenario": "multi", "max_steps": 15, "n_uavs": 6, "monitor": False, "shadowing_sigma_db": 4.0,
              "nlos_db_per_cell": 1.0, "source_speed": 0.5}
    reference = envs.make_vec_env(n_envs=2, seed=5, backend="supersuit", **kwargs)
    batched = envs.make_vec_env(n_envs=2, seed=5, backend="batched", **kwargs)
    np.testing.assert_array_equal(reference.reset(), batched.reset())
    rng = np.random.default_rng(1)
    detections = 0
    for _ in range(20):
        actions = rng.integers(0, 9, size=(reference.num_envs, 2))
        expected, got = reference.step(actions), batched.step(actions)
        for k in range(3):
            np.testing.assert_array_equal(expected[k], got[k])
        for a, b in zip(expected[3], got[3]):
            a, b = dict(a), b.copy()
            assert a.keys() == b.keys()
            assert all(np.array_equal(a[key], b[key]) if isinstance(a[key], np.ndarray) else a[key] == b[key]
                       for key in a)
        detections += sum(sum(info["detected_sources"]) for info in expected[3])
    assert detections > 0


def test_bayes_keeps_one_posterior_per_band_each_from_its_own_reading():
    from envs.bayes import BayesPolicy, MultiBayesPolicy

    env = three_emitters()
    policy = MultiBayesPolicy(env, cell_size=50.0)
    observations, _ = placed(env)
    policy(observations)
    observations, *_ = env.step(scans(env, {0: 1, 1: 1, 2: 1}))
    policy(observations)
    for band in range(3):  # the same update as a lone band filter fed that band's readings
        alone = BayesPolicy(env, cell_size=50.0, band=band)
        for agent in env.possible_agents:
            obs = observations[agent]
            position = np.asarray(obs[:2], dtype=np.float64) * alone.size
            d = obs[band_field(band, "d")]
            alone.update(position, int(round(obs[3] * 8)), float(d) * env.config.d_max if d < 1.0 else None)
        np.testing.assert_allclose(policy.filters[band].posterior, alone.posterior, rtol=1e-12)
    # band 0's detections pulled its posterior towards emitter 0; band 2 learned only where it is not
    for band in range(3):
        assert policy.filters[band].posterior.sum() == pytest.approx(1.0)
    assert math.dist(policy.filters[0].mean, SOURCES[0]) < 30.0


@pytest.mark.parametrize("name", ["sweep", "bayes", "oracle"])
def test_the_reference_policies_play_multi(name):
    from envs.reference_policies import make_reference_policy
    from sb3_murppo.evaluation.episodes import evaluate_team

    env = envs.RadiationSearchEnv(scenario="multi", max_steps=40, track_sensing_table=False)
    result = evaluate_team(env, make_reference_policy(name, env), n_episodes=2, seed=0)
    assert 0.0 <= result["localization_rate"] <= result["emitter_localization_rate"] <= 1.0
    assert result["emitter_localization_rate"] > 0.0  # every one of them localizes some emitter


def test_the_emitters_grid_and_its_cell_names():
    from sb3_murppo.evaluation import protocol

    cells = protocol.grid_cells("emitters")
    assert [(c.n_sources, c.city) for c in cells] == [(1, 0), (2, 0), (3, 0), (3, 1), (3, 2)]
    assert all(c.scenario == "multi" and c.n_uavs == 6 for c in cells)
    assert cells[2].name == "multi,sigma=0,density=0.12,m=6,city=0,sources=3"
    assert protocol.cell_from_name(cells[2].name) == cells[2]
    assert protocol.cell_from_name("paper,sigma=0,density=0.12,m=3,city=0").n_sources == 1
    config = envs.make_config(**cells[1].env_kwargs({"scenario": "paper", "n_sources": 3}))
    assert (config.n_sources, config.source_frequencies) == (2, (2.4e9, 2.6e9))
    assert all(c.n_sources == 1 for c in protocol.grid_cells("presets"))


def test_a_multi_model_records_its_emitters_and_plays_only_their_cells(tmp_path):
    from sb3_murppo import MURPPO
    from sb3_murppo.evaluation import protocol

    venv = envs.make_vec_env(n_envs=1, seed=0, scenario="multi", max_steps=10, track_sensing_table=False)
    model = MURPPO("MlpPolicy", venv, n_steps=10, batch_size=60, n_epochs=1, seed=0)
    model.learn(60)
    model.save(tmp_path / "multi.zip")
    assert protocol.saved_cell_shape(str(tmp_path / "multi.zip")) == (6, 8, 3)
    assert protocol.model_env_kwargs(str(tmp_path / "multi.zip"))["n_sources"] == 3
    with pytest.raises(ValueError, match=r"\(n_uavs, n_sectors, n_sources\)=\[\(6, 8, 3\)\].*pick a grid with "
                                         r"them: --grid emitters$"):
        protocol.evaluate([protocol.parse_policy(str(tmp_path / "multi.zip"))], grid="presets", episodes=1)


def test_the_band_hold_is_one_rule_in_numpy_and_torch():
    """With several emitters a UAV holds only while a band it detects has at most min_detecting UAVs on it
    (envs.contract.holds); the policies' torch form and the numpy form agree row by row."""
    import torch as th

    from envs.contract import apply_detection_hold, band_hold_fields, band_team_at_most, holds
    from sb3_murppo.common.networks.action_rules import apply_detection_hold as torch_hold

    rng = np.random.default_rng(0)
    n_sources, n_uavs, min_detecting = 3, 6, 3
    rows = 400
    obs = rng.random((rows, OBS_SIZE + 15)).astype(np.float32)
    distances, teams = band_hold_fields(n_sources)
    for d, n in zip(distances, teams):
        obs[:, d] = np.where(rng.random(rows) < 0.5, NOT_DETECTING, obs[:, d])
        obs[:, n] = rng.integers(0, n_uavs + 1, rows) / n_uavs
    obs[:, OBS_DISTANCE] = obs[:, list(distances)].min(axis=1)
    obs[:, 3] = rng.integers(0, 9, rows) / 8
    band_hold = (n_sources, n_uavs, min_detecting)
    expected = np.array([any(obs[r, d] < 1.0 and round(obs[r, n] * n_uavs) <= min_detecting
                             for d, n in zip(distances, teams)) for r in range(rows)])
    np.testing.assert_array_equal(holds(obs, band_hold), expected)
    assert expected.any() and (~expected & (obs[:, OBS_DISTANCE] < 1.0)).any()  # some detecting rows move on
    np.testing.assert_array_equal(holds(obs), obs[:, OBS_DISTANCE] < 1.0)  # one emitter: the paper's rule
    actions = rng.integers(0, 9, (rows, 2))
    got = torch_hold(th.as_tensor(obs), th.as_tensor(actions), n_sectors=8,
                     distance_fields=th.tensor(distances), team_fields=th.tensor(teams),
                     team_at_most=band_team_at_most(n_uavs, min_detecting)).numpy()
    np.testing.assert_array_equal(got, apply_detection_hold(obs, actions, 8, band_hold))


def test_a_multi_policy_holds_by_band_and_its_exported_actors_do_too(tmp_path):
    import torch as th

    from sb3_murppo import MURPPO

    venv = envs.make_vec_env(n_envs=2, seed=0, scenario="multi", max_steps=10, track_sensing_table=False)
    model = MURPPO("MlpPolicy", venv, n_steps=10, batch_size=60, n_epochs=1, seed=0)
    assert model.policy.band_hold == (3, 6, 3)
    assert "hold_distance_fields" not in model.policy.state_dict()  # a constructor parameter, not a weight
    plain = MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, max_steps=10), n_steps=10, batch_size=30)
    assert plain.policy.band_hold is None
    model.learn(120)
    model.save(tmp_path / "multi.zip")
    loaded = MURPPO.load(tmp_path / "multi.zip", device="cpu")
    assert loaded.policy.band_hold == (3, 6, 3)
    files = loaded.export_uav_policies(tmp_path / "export")
    venv.reset()
    rng = np.random.default_rng(2)
    for _ in range(8):
        obs, *_ = venv.step(rng.integers(0, 9, size=(venv.num_envs, 2)))
    actions, _ = loaded.predict(obs, deterministic=True)
    for i, path in enumerate(p for p in files if p.suffix == ".pt"):
        actor = th.jit.load(str(path))
        slots = obs.reshape(2, 6, -1)[:, i]
        np.testing.assert_array_equal(actor(th.as_tensor(slots)).numpy(), actions.reshape(2, 6, 2)[:, i])


def test_enjoy_reports_the_rate_per_emitter_with_several(capsys):
    """With several emitters a step counts when every one is localized; the replay's line also gives the
    emitters' mean rate (an oracle that finds them one at a time is not a team that finds none)."""
    from tests.conftest import load_script

    enjoy = load_script("enjoy")
    assert enjoy.main(["--algo", "oracle", "--n-episodes", "1", "--no-render", "--env-kwargs", "n_uavs:4",
                       "n_sources:2", "max_steps:30"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert re.search(r"over 1 episode; per emitter \d\.\d{3} \(the 2 emitters' mean\); team reward", line), line
    assert enjoy.main(["--algo", "oracle", "--n-episodes", "1", "--no-render", "--env-kwargs", "max_steps:30"]) == 0
    assert "per emitter" not in capsys.readouterr().out


def test_training_summary_reports_the_rate_per_emitter_with_several(tmp_path, capsys):
    from tests.conftest import load_script

    train = load_script("train")
    assert train.main(["-f", str(tmp_path), "--verbose", "0", "-n", "240", "--seed", "0", "--eval-freq", "-1",
                       "--eval-episodes", "2", "--env-kwargs", "n_uavs:4", "n_sources:2", "max_steps:20"]) == 0
    line = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("Evaluation localization"))
    assert re.search(r"as enjoy.py replays it\); per emitter \d\.\d{3} \(the 2 emitters' mean\)$", line), line
