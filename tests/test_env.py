"""Environment tests: PettingZoo API, hand-computed physics, rewards, errors, pictures."""

import math
import re
import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import envs
from envs import config as config_module
from envs.geometry import in_beam, trilaterate
from envs.radio import RadioModel, free_space_loss_constant, received_power, rssi_to_distance
from envs.reference_policies import make_reference_policy
from sb3_murppo.evaluation.episodes import run_episode

SMALL = {"map_width": 200, "map_height": 200}


def hover(env, scans=None):
    scans = scans or {}
    return {a: np.array([0, scans.get(a, 0)]) for a in env.agents}


# ---------------------------------------------------------------- PettingZoo API
@pytest.mark.parametrize("scenario", envs.SCENARIOS)
def test_parallel_api(scenario):
    parallel_api_test(envs.parallel_env(scenario=scenario, max_steps=30), num_cycles=60)


@pytest.mark.parametrize("scenario", envs.SCENARIOS)
def test_parallel_seed(scenario):
    parallel_seed_test(lambda: envs.parallel_env(scenario=scenario, max_steps=30))


def test_aec_form_runs():
    aec = envs.env(max_steps=5)
    aec.reset(seed=0)
    steps = 0
    for agent in aec.agent_iter():
        _, _, termination, truncation, _ = aec.last()
        aec.step(None if termination or truncation else aec.action_space(agent).sample())
        steps += 1
    assert steps == 3 * 5 + 3


def test_spaces_and_infos():
    env = envs.parallel_env()
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2"]
    assert env.action_space("uav_0") is env.action_space("uav_0")
    assert env.observation_space("uav_1").shape == (9,)
    assert tuple(env.action_space("uav_2").nvec) == (9, 9)
    observations, infos = env.reset(seed=3)
    keys = {"position", "scan", "rssi", "detected", "distance_est", "collided", "components",
            "source_position", "localized", "estimate", "error", "degenerate", "n_detecting"}
    for agent in env.agents:
        assert keys <= set(infos[agent])
        assert env.observation_space(agent).contains(observations[agent])
    assert env.state().shape == (27,)
    np.testing.assert_array_equal(env.state(), np.concatenate([observations[a] for a in env.possible_agents]))
    for _ in range(99):
        _, _, terms, truncs, infos = env.step(hover(env))
        assert not any(terms.values()) and not any(truncs.values())
        assert len(env.agents) == 3
        assert keys <= set(infos["uav_0"])
    _, _, terms, truncs, _ = env.step(hover(env))
    assert all(truncs.values()) and not any(terms.values()) and env.agents == []


def test_tables_are_read_only_and_typed():
    env = envs.parallel_env()
    env.reset(seed=0)
    assert env.position_table.dtype == np.int16 and env.sensing_table.dtype == np.uint8
    assert env.radiation_table.dtype == np.float32
    for table in (env.position_table, env.sensing_table, env.radiation_table):
        with pytest.raises(ValueError):
            table[0, 0] = 1
    pt = env.position_table
    for i, (x, y) in enumerate(env.uav_positions):
        assert pt[int(y), int(x)] == i + 1
    assert (pt == -1).sum() == env.obstacles.sum()
    assert 0.10 < env.obstacles.mean() < 0.14  # docs/model.md §1: about 12 % of the area


def test_a_city_the_key_areas_leave_no_room_for():
    """No obstacle lies in a key area (docs/model.md §1): a density past the room outside them is refused when the
    config is made; one whose blocks seldom fit there is built as far as the draws get, with a warning naming
    the density."""
    from envs.city import generate_city

    crowded = dict(map_width=100, map_height=100, patrol_zone=(0.0, 0.0, 100.0, 100.0), d_max=100.0,
                   block_size=(20, 30))
    with pytest.raises(ValueError, match=r"obstacle_density=0.1 is invalid: .* at most 0.05 here, where key_areas "
                                         r"cover 0.95 of the map$"):
        envs.make_config(**crowded, key_areas=[(0.0, 0.0, 100.0, 95.0)], obstacle_density=0.1)
    envs.make_config(**crowded, key_areas=[(0.0, 0.0, 100.0, 95.0)], obstacle_density=0.05)  # the room itself
    with pytest.warns(UserWarning, match=r"obstacle_density=0.05: the city covers only 0 of the map"):
        city = generate_city(envs.make_config(**crowded, key_areas=[(0.0, 0.0, 100.0, 90.0)], obstacle_density=0.05))
    assert not city.any()  # 10 rows outside the key area: no block of 20 fits


# ------------------------------------------------------------------ physics
def test_friis_by_hand():
    # 20 log10(2.4e9) + 20 log10(4π / 3e8) = 40.046 dB (docs/model.md §2)
    constant = 20 * math.log10(2.4e9) + 20 * math.log10(4 * math.pi / 3e8)
    assert free_space_loss_constant(2.4e9) == pytest.approx(40.046, abs=1e-3)
    assert received_power(1.0, 20.0, 2.4e9) == pytest.approx(20 - constant)
    assert received_power(100.0, 20.0, 2.4e9) == pytest.approx(20 - 40 - constant)
    assert received_power(200.0, 20.0, 2.4e9) == pytest.approx(20 - 20 * math.log10(200) - constant)
    assert received_power(200.0, 20.0, 2.4e9) == pytest.approx(-66.066, abs=1e-3)
    assert received_power(0.2, 20.0, 2.4e9) == received_power(1.0, 20.0, 2.4e9)  # d clipped at 1 m


@pytest.mark.parametrize("distance", [1.0, 7.5, 100.0, 199.0, 350.0])
def test_rssi_distance_round_trip(distance):
    radio = RadioModel(20.0, 2.4e9, 2.0, 200.0)
    assert radio.distance_from_rssi(radio.power_at(distance)) == pytest.approx(distance)
    assert rssi_to_distance(radio.power_at(distance), radio.reference_power, 2.0) == pytest.approx(distance)
    assert (radio.power_at(distance) > radio.threshold) == (distance < 200.0)


def test_beam_edges():
    half = math.pi / 8
    for heading in range(1, 9):
        psi = (heading - 1) * math.pi / 4
        inside = (10 * math.cos(psi + half - 1e-4), 10 * math.sin(psi + half - 1e-4))
        outside = (10 * math.cos(psi + half + 1e-4), 10 * math.sin(psi + half + 1e-4))
        assert in_beam(0.0, 0.0, heading, *inside, half)
        assert not in_beam(0.0, 0.0, heading, *outside, half)
    assert not in_beam(0.0, 0.0, 0, 5.0, 0.0, half)  # sensor off


def test_beam_in_env_includes_and_excludes():
    env = envs.parallel_env(scenario="easy")
    for delta, expected in ((-1e-3, True), (1e-3, False)):
        angle = math.pi / 8 + delta
        source = (500.5 + 100 * math.cos(angle), 500.5 + 100 * math.sin(angle))
        env.reset(seed=0, options={"uav_positions": [(500.5, 500.5), (400.5, 400.5), (450.5, 450.5)],
                                   "source_position": source})
        _, _, _, _, infos = env.step(hover(env, {"uav_0": 1}))
        assert infos["uav_0"]["detected"] is expected
        if expected:
            assert infos["uav_0"]["distance_est"] == pytest.approx(100.0)


def test_trilateration_three_and_five():
    source = np.array([312.0, 207.0])
    for positions in (np.array([[250.0, 180.0], [330.0, 260.0], [360.0, 150.0]]),
                      np.array([[250.0, 180.0], [330.0, 260.0], [360.0, 150.0], [300.0, 300.0], [200.0, 220.0]])):
        distances = np.hypot(*(positions - source).T)
        result = trilaterate(positions, distances)
        assert np.allclose(result.estimate, source, atol=1e-6)
        assert not result.degenerate
    # noisy ranges: Gauss-Newton refines the linear solution
    positions = np.array([[250.0, 180.0], [330.0, 260.0], [360.0, 150.0], [300.0, 300.0]])
    distances = np.hypot(*(positions - source).T) + np.array([1.0, -0.5, 0.7, -1.2])
    assert np.hypot(*(np.array(trilaterate(positions, distances).estimate) - source)) < 2.0


def test_collinear_uavs_flagged_degenerate():
    positions = np.array([[100.0, 100.0], [150.0, 100.0], [200.0, 100.0]])
    source = np.array([160.0, 140.0])
    result = trilaterate(positions, np.hypot(*(positions - source).T))
    assert result.degenerate
    nearly = positions + np.array([[0, 0], [0, 1e-3], [0, 0]])
    assert trilaterate(nearly, np.hypot(*(nearly - source).T)).degenerate


def test_localization_in_env_exact_without_noise():
    env = envs.parallel_env(scenario="easy")
    uavs = [(450.5, 450.5), (550.5, 450.5), (500.5, 560.5)]
    source = (505.0, 495.0)
    env.reset(seed=0, options={"uav_positions": uavs, "source_position": source})
    scans = {f"uav_{i}": int(round(math.atan2(source[1] - y, source[0] - x) / (math.pi / 4))) % 8 + 1
             for i, (x, y) in enumerate(uavs)}
    observations, rewards, _, _, infos = env.step(hover(env, scans))
    team = infos["uav_0"]
    assert team["localized"] and team["n_detecting"] == 3 and not team["degenerate"]
    assert team["error"] == pytest.approx(0.0, abs=1e-6)
    assert np.allclose(team["estimate"], source, atol=1e-6)
    assert observations["uav_0"][5] == pytest.approx(1.0)  # n/m
    assert observations["uav_1"][6] == pytest.approx(source[0] / 1000)  # x_v = team estimate
    assert env.localization_rate == pytest.approx(0.01)


def test_noise_options_change_rssi_draws():
    uavs = [(450.5, 450.5), (550.5, 450.5), (500.5, 560.5)]
    source = (505.0, 495.0)
    readings = {}
    for sigma in (0.0, 4.0):
        env = envs.parallel_env(scenario="easy", shadowing_sigma_db=sigma)
        env.reset(seed=0, options={"uav_positions": uavs, "source_position": source})
        _, _, _, _, infos = env.step(hover(env, {"uav_0": 2}))  # bearing 39°: sector 2 (45°)
        readings[sigma] = infos["uav_0"]["rssi"]
    assert readings[0.0] == pytest.approx(RadioModel(20.0, 2.4e9, 2.0, 200).power_at(math.dist(uavs[0], source)))
    assert readings[4.0] != pytest.approx(readings[0.0])
    # NLOS: one wall of obstacle cells between UAV and source costs dB per cell
    mask = np.zeros((200, 200), dtype=bool)
    mask[:, 100:110] = True
    path = "/tmp/_nlos_mask.npy"
    np.save(path, mask)
    env = envs.parallel_env(**SMALL, key_areas=[(150, 50, 190, 150)], patrol_zone=(0, 0, 200, 200),
                            obstacle_mask=path, nlos_db_per_cell=1.0)
    env.reset(seed=0, options={"uav_positions": [(50.5, 100.5), (20.5, 20.5), (30.5, 30.5)],
                               "source_position": (160.5, 100.5)})
    _, _, _, _, infos = env.step(hover(env, {"uav_0": 1}))
    free_space = env.radio.power_at(110.0)
    assert infos["uav_0"]["rssi"] == pytest.approx(free_space - 10.0)


def test_scan_readings_pure_function():
    """Outside the beam: no reading; inside: eq. (1), NLOS loss per obstacle cell, detection iff above threshold.
    One call reads every UAV of every copy: rows are copies, columns UAVs."""
    from envs.sensing import beam_covers, scan_readings

    config = envs.make_config(scenario="easy")
    radio = RadioModel(config.transmit_power_dbm, config.frequency_hz, config.path_loss_exponent, config.d_max)
    free = np.zeros((config.map_height, config.map_width), dtype=bool)
    far = config.d_max + 10.0
    ux = np.array([[100.0, 100.0, 100.0], [100.0, 100.0, 100.0]])
    uy = np.full((2, 3), 100.0)
    scan = np.array([[0, 5, 1], [1, 1, 3]])  # off, facing away, +x | +x, +x, +y
    sx, sy = np.array([[150.0], [100.0 + far]]), np.array([[100.0], [100.0]])
    covered = beam_covers(ux, uy, scan, sx, sy, config)
    np.testing.assert_array_equal(covered, [[False, False, True], [True, True, False]])
    rssi, d_hat = scan_readings(ux, uy, covered, sx, sy, radio, config, free)
    assert np.isnan(rssi[0, :2]).all() and np.isnan(d_hat[0, :2]).all()  # no reading without the beam
    assert rssi[0, 2] == pytest.approx(radio.power_at(50.0)) and d_hat[0, 2] == pytest.approx(50.0)
    assert rssi[1, 0] == pytest.approx(radio.power_at(far)) and rssi[1, 0] < radio.threshold
    assert np.isnan(d_hat[1, 0])  # below the threshold: no detection
    shadowing = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 0.0]])
    shadowed, _ = scan_readings(ux, uy, covered, sx, sy, radio, config, free, shadowing)
    assert shadowed[0, 2] == pytest.approx(radio.power_at(50.0) + 3.0)
    walls = free.copy()
    walls[100, 110:120] = True  # ten obstacle cells on the line of sight
    nlos = envs.make_config(scenario="easy", nlos_db_per_cell=1.0)
    rssi, _ = scan_readings(np.array([100.5]), np.array([100.5]), np.array([True]), np.array([150.5]),
                            np.array([100.5]), radio, nlos, walls)
    assert rssi[0] == pytest.approx(radio.power_at(50.0) - 10.0)


@pytest.mark.parametrize("chunk", [1 << 21, 97, 1])
@pytest.mark.parametrize("edge", [False, True])
@pytest.mark.parametrize("density", [0.3, 0.01])
@pytest.mark.parametrize("with_table", [False, True])
def test_line_of_sight_counts_distinct_cells(monkeypatch, chunk, edge, density, with_table):
    """The batched line-of-sight count equals a plain per-segment count of the distinct sampled cells, in one
    run of samples or in many (down to one segment a run), and with segments that end on the map's edge
    (whose last samples are clipped back onto the map); with the grid's obstacle table too, which skips the
    segments with no obstacle in their rectangle of cells (most of them in the sparse city)."""
    import envs.geometry
    from envs.geometry import line_of_sight_cells, obstacle_table

    monkeypatch.setattr(envs.geometry, "_LINE_OF_SIGHT_CHUNK", chunk)
    rng = np.random.default_rng(3)
    obstacles = rng.random((60, 80)) < density
    x0, x1 = rng.uniform(0, 80, 200), rng.uniform(0, 80, 200)
    y0, y1 = rng.uniform(0, 60, 200), rng.uniform(0, 60, 200)
    x1[:5], y1[:5] = x0[:5], y0[:5]  # zero-length segments: the UAV's own cell
    if edge:
        x1[5:40], y1[40:80] = 80.0, 60.0
    expected = []
    for a, b, c, d in zip(x0, y0, x1, y1):
        n = max(int(math.ceil(math.hypot(c - a, d - b) * 2.0)), 1) + 1
        t = np.linspace(0.0, 1.0, n)
        cells = {(min(int(math.floor(a + s * (c - a))), 79), min(int(math.floor(b + s * (d - b))), 59)) for s in t}
        expected.append(sum(bool(obstacles[r, q]) for q, r in cells))  # a sample off the map: the edge cell
    table = obstacle_table(obstacles) if with_table else None
    np.testing.assert_array_equal(line_of_sight_cells(x0, y0, x1, y1, obstacles, table), expected)
    if density < 0.1:
        assert 0 < sum(count > 0 for count in expected) < len(expected) // 2  # both kinds of segment


def test_obstacle_table_counts_rectangles():
    """``obstacle_table``: the obstacles of any rectangle of cells in four reads, as a direct count."""
    from envs.geometry import obstacle_table

    rng = np.random.default_rng(8)
    obstacles = rng.random((30, 45)) < 0.2
    table = obstacle_table(obstacles)
    assert table.shape == (31, 46) and table[-1, -1] == obstacles.sum()
    for _ in range(200):
        r0, r1 = sorted(rng.integers(0, 30, size=2))
        c0, c1 = sorted(rng.integers(0, 45, size=2))
        count = table[r1 + 1, c1 + 1] - table[r0, c1 + 1] - table[r1 + 1, c0] + table[r0, c0]
        assert count == obstacles[r0:r1 + 1, c0:c1 + 1].sum()


def test_reward_components_by_hand():
    """Table 3's terms (docs/model.md §7.1), by name, in summation order, for a batch of UAVs."""
    from envs.rewards import REWARD_COMPONENTS, perception_reward, reward_components, reward_total

    config = envs.make_config()

    def one_band(values):  # the band axis: one emitter
        return np.array(values)[:, None]

    terms = reward_components(one_band([True, False]), one_band([False, True]), one_band([False, True]),
                              np.array([True]), np.array([False, True]), one_band([config.reward_d_min, np.nan]),
                              config, approach=np.array([0.0, 0.25]))
    assert terms.shape == (2, len(REWARD_COMPONENTS))
    first, lost = (dict(zip(REWARD_COMPONENTS, row)) for row in terms.tolist())
    # R(d_min) = r_p (1 − e^−3)
    assert first["perception"] == pytest.approx(config.r_perception * (1 - math.exp(-3.0)))
    assert first["first_perception"] == config.r_first_perception and first["localization"] == config.r_localization
    assert first["no_detection"] == first["lost_track"] == first["collision"] == first["approach"] == 0.0
    assert perception_reward(config.reward_distance_max, config) == pytest.approx(0.0)
    assert lost == {"perception": 0.0, "first_perception": 0.0, "localization": config.r_localization,
                    "no_detection": config.p_no_detection, "lost_track": config.p_lost_track,
                    "collision": config.p_collision, "approach": 0.25}
    assert reward_total(terms).tolist() == [sum(first.values()), sum(lost.values())]


@pytest.mark.parametrize("overrides", [{"path_loss_exponent": 0.5}, {"path_loss_exponent": 1.5}, {"d_max": 1000.0}],
                         ids=["n=0.5", "n=1.5", "d_max=1000"])
def test_perception_reward_stays_in_its_range_where_ranging_reads_past_the_key_area(overrides):
    """R(d̂) is taken at d̂ <= d_max^m (docs/model.md §7.1): a detection ranged past the key area's diagonal
    earns 0 for its distance, where the bare formula would give a penalty growing as exp(d̂) (−1e3 at
    d̂ = 1000 m, an overflow at n = 0.5)."""
    from envs.rewards import perception_reward

    config = envs.make_config(**overrides)
    far = np.array([config.reward_distance_max, 2.0 * config.reward_distance_max, 1e12])
    assert perception_reward(far, config).tolist() == [0.0, 0.0, 0.0]
    near = np.array([config.reward_d_min, 0.5 * config.reward_distance_max])
    assert np.all(perception_reward(near, config) > 0.0)
    env = envs.RadiationSearchEnv(**overrides)
    env.reset(seed=3)
    for agent in env.agents:
        env.action_space(agent).seed(3)
    lowest = config.p_no_detection + config.p_lost_track + config.p_collision  # every penalty at once, R >= 0
    while env.agents:
        _, rewards, _, _, _ = env.step({agent: env.action_space(agent).sample() for agent in env.agents})
        assert all(math.isfinite(r) and r >= lowest - 1e-12 for r in rewards.values()), rewards

def test_uav_observation_scaling():
    from envs.contract import NOT_DETECTING, OBS_SIZE, scan_feature
    from envs.observation import uav_observations

    config = envs.make_config(n_uavs=4)
    obs = uav_observations(np.array([50.0, 50.0]), np.array([100.0, 100.0]), np.array([3, 0]),
                           np.array([True, False]), np.array([config.d_max / 2, np.nan]), np.array([80.0, 50.0]),
                           np.array([140.0, 100.0]), np.array([20, 0]), np.array([2, 0]), config)
    assert obs.shape == (2, OBS_SIZE) and obs.dtype == np.float32
    assert obs[0] == pytest.approx((50.0 / config.map_width, 100.0 / config.map_height, 0.5, scan_feature(3),
                                    20 / config.max_steps, 0.5, 80.0 / config.map_width, 140.0 / config.map_height,
                                    min(50.0 / config.d_max, 1.0)))
    assert obs[1, 2] == NOT_DETECTING


def test_scan_memory_traces_by_hand():
    from envs.contract import OBS_SIZE, SCAN_MEMORY_NAMES, observation_names

    plain = envs.RadiationSearchEnv(scenario="easy")
    assert plain.observation_space("uav_0").shape == (OBS_SIZE,)  # off by default: the paper's 9 floats
    env = envs.RadiationSearchEnv(scenario="easy", scan_memory=0.5)
    assert env.observation_space("uav_0").shape == (OBS_SIZE + 8,) == (env.config.observation_size,)
    assert env.state_space.shape == (3 * (OBS_SIZE + 8),)
    assert observation_names(0.5) == observation_names() + SCAN_MEMORY_NAMES
    obs, _ = env.reset(seed=0)
    assert (obs["uav_0"][OBS_SIZE:] == 0).all()  # nothing scanned yet
    for scan in (2, 3, 0, 7):  # headings 2, 3, sensor off, 7
        obs, *_ = env.step(hover(env, {"uav_0": scan}))
    memory = obs["uav_0"][OBS_SIZE:]
    # Traces by heading: 7 scanned now (1), 3 three steps ago (0.5^2 = 0.25), 2 before that (0.125); the
    # observation rotates them so that slot o is heading 7 + o: slot 0 = heading 7, slot 3 = heading 2.
    expected = np.zeros(8)
    expected[0], expected[3], expected[4] = 1.0, 0.125, 0.25
    np.testing.assert_allclose(memory, expected)
    assert (obs["uav_1"][OBS_SIZE:] == 0).all()  # every UAV has its own memory
    obs, _ = env.reset(seed=1)
    assert (obs["uav_0"][OBS_SIZE:] == 0).all()  # and a new episode forgets it
    parallel_api_test(envs.RadiationSearchEnv(scenario="easy", scan_memory=0.9), num_cycles=30)


def test_moving_source_moves_inside_key_area():
    env = envs.parallel_env(scenario="hard")
    env.reset(seed=1)
    start = env.source_position
    for _ in range(30):
        env.step(hover(env))
        x, y = env.source_position
        x0, y0, x1, y1 = env.config.key_areas[0]
        assert x0 <= x <= x1 and y0 <= y <= y1
    assert math.dist(start, env.source_position) > 0.0
    rt_before = env.radiation_table.copy()
    env.step(hover(env))
    assert not np.array_equal(rt_before, env.radiation_table)


# ------------------------------------------------------------------ rewards
def test_reward_first_detection_and_lost_track():
    env = envs.parallel_env(scenario="easy")
    env.reset(seed=0, options={"uav_positions": [(500.5, 500.5), (400.5, 400.5), (410.5, 410.5)],
                               "source_position": (600.5, 500.5)})
    _, rewards, _, _, infos = env.step(hover(env, {"uav_0": 1}))
    c = infos["uav_0"]["components"]
    d = 100.0
    expected_perception = 0.5 * (1 - math.exp(-3 * (1 - d / math.hypot(200, 200))))
    assert c["perception"] == pytest.approx(expected_perception)
    assert c["first_perception"] == 0.5 and c["no_detection"] == 0.0 and c["lost_track"] == 0.0
    assert rewards["uav_0"] == pytest.approx(expected_perception + 0.5)
    assert rewards["uav_1"] == pytest.approx(-0.2)  # p_p
    _, rewards, _, _, infos = env.step(hover(env, {"uav_0": 1}))
    assert infos["uav_0"]["components"]["first_perception"] == 0.0  # only the first detection
    _, rewards, _, _, infos = env.step(hover(env, {"uav_0": 5}))  # turned away: lost track
    c = infos["uav_0"]["components"]
    assert c["lost_track"] == -0.2 and c["no_detection"] == -0.2
    assert rewards["uav_0"] == pytest.approx(-0.4)


def test_reward_blocked_moves():
    env = envs.parallel_env(scenario="easy")
    env.reset(seed=0, options={"uav_positions": [(0.5, 500.5), (400.5, 400.5), (401.5, 400.5)],
                               "source_position": (500.5, 500.5)})
    # uav_0 flies west off the map; uav_1 east into uav_2 (closer than D = 1 m)
    _, rewards, _, _, infos = env.step({"uav_0": np.array([5, 0]), "uav_1": np.array([1, 0]),
                                        "uav_2": np.array([0, 0])})
    assert infos["uav_0"]["collided"] and infos["uav_1"]["collided"] and not infos["uav_2"]["collided"]
    assert infos["uav_0"]["position"] == (0.5, 500.5) and infos["uav_1"]["position"] == (400.5, 400.5)
    assert rewards["uav_0"] == pytest.approx(-0.4) and rewards["uav_2"] == pytest.approx(-0.2)


def test_reward_blocked_by_obstacle():
    env = envs.parallel_env()
    rows, cols = np.nonzero(env.obstacles)
    r, c = rows[0], cols[0]
    # find a free cell just west of an obstacle cell
    for r, c in zip(rows, cols):
        if c > 0 and not env.obstacles[r, c - 1]:
            break
    env.reset(seed=0, options={"uav_positions": [(c - 0.5, r + 0.5), (500.5, 500.5), (510.5, 510.5)]})
    _, _, _, _, infos = env.step({"uav_0": np.array([1, 0]), "uav_1": np.array([0, 0]), "uav_2": np.array([0, 0])})
    assert infos["uav_0"]["collided"] and infos["uav_0"]["components"]["collision"] == -0.2


def test_reward_localization_bonus_to_every_uav():
    env = envs.parallel_env(scenario="easy", n_uavs=4)
    uavs = [(450.5, 450.5), (550.5, 450.5), (500.5, 560.5), (405.5, 405.5)]
    source = (505.0, 495.0)
    env.reset(seed=0, options={"uav_positions": uavs, "source_position": source})
    scans = {f"uav_{i}": int(round(math.atan2(source[1] - y, source[0] - x) / (math.pi / 4))) % 8 + 1
             for i, (x, y) in enumerate(uavs[:3])}
    _, rewards, _, _, infos = env.step(hover(env, scans))
    for agent in env.possible_agents:
        assert infos[agent]["components"]["localization"] == 0.5
    assert rewards["uav_3"] == pytest.approx(0.5 - 0.2)


@pytest.mark.parametrize("scenario", ["paper", "multi"])
def test_a_steps_infos_read_after_the_next_steps_and_a_reset_are_that_steps(scenario):
    """The ParallelEnv's infos are read from its world's arrays without copies, which the world replaces at
    its next step or reset instead of writing into them (envs.world.REPLACED_STATE)."""
    import copy

    env = envs.parallel_env(scenario=scenario, max_steps=5, source_speed=1.0)
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    kept, read_at_once = [], []
    for _ in range(12):
        if not env.agents:
            env.reset()
        _, _, _, _, infos = env.step({a: rng.integers(0, 9, size=2) for a in env.agents})
        kept.append(infos)
        read_at_once.append(copy.deepcopy(dict(infos)))
    env.reset(seed=4)
    for infos, expected in zip(kept, read_at_once):
        assert {agent: dict(info) for agent, info in infos.items()} == expected


# --------------------------------------------------------------- sensing table
def test_sensing_table_marks_sector_and_arc():
    env = envs.parallel_env(scenario="easy")
    env.reset(seed=0, options={"uav_positions": [(500.5, 500.5), (400.5, 400.5), (410.5, 410.5)],
                               "source_position": (600.5, 500.5)})
    env.step(hover(env, {"uav_0": 1}))
    st = env.sensing_table
    assert st[500, 550] == 1 and st[500, 600] == 5 and st[500, 450] == 0 and st[500, 701] == 0
    assert set(np.unique(st)) == {0, 1, 5}
    off = envs.parallel_env(scenario="easy", track_sensing_table=False)
    off.reset(seed=0)
    off.step(hover(off, {"uav_0": 1}))
    assert off.sensing_table.max() == 0


def _sensing_tables_by_whole_windows(world, detected: np.ndarray) -> np.ndarray:
    """The sensing-table update over each scanning UAV's whole (2R+1)² window (docs/model.md §3), as the
    world did before it clipped the window to the sector's box: the reference the clipped update must equal."""
    tables, sectors, cfg = world.sensing_tables.copy(), world._sectors, world.config
    for copy, i in zip(*np.nonzero(world.scan)):
        scan = int(world.scan[copy, i])
        rows, cols, mrows, mcols = sectors.window(int(world.x[copy, i]), int(world.y[copy, i]), cfg.map_width,
                                                  cfg.map_height)
        view = tables[copy][rows, cols]
        np.maximum(view, sectors.masks[scan - 1][mrows, mcols].astype(np.uint8), out=view)
        for band in np.flatnonzero(detected[copy, i]):
            arc = np.abs(sectors.distance[mrows, mcols] - world.distance_estimate[copy, i, band]) <= cfg.arc_halfwidth
            view[arc & sectors.masks[scan - 1][mrows, mcols]] = 5
    return tables


@pytest.mark.parametrize("env_kwargs", [
    {"scenario": "paper"}, {"scenario": "multi"}, {"scenario": "easy", "n_sectors": 16},
    {"scenario": "hard", "n_sectors": 4, "arc_halfwidth": 0.5},
], ids=["paper", "multi-bands", "16-sectors", "4-sectors-thin-arcs"])
def test_the_sensing_table_update_clipped_to_each_sectors_box_is_the_whole_windows_update(env_kwargs):
    """Each scanning UAV's sector and arcs, on copies whose UAVs sit anywhere, map corners included, with every
    heading, detection and range (the update clips the window to the sector's bounding box)."""
    from envs.world import World

    config = envs.make_config(**env_kwargs)
    world = World(config, n_copies=6)
    world.seed(list(range(6)))
    world.reset()
    rng = np.random.default_rng(7)
    n, m, k = world.n_copies, world.n_uavs, world.n_sources
    for _ in range(20):
        world.x = rng.uniform(0, config.map_width, (n, m))
        world.y = rng.uniform(0, config.map_height, (n, m))
        world.x[0] = rng.choice([0.2, config.map_width - 0.2], m)  # copy 0's UAVs in the map's corners
        world.y[0] = rng.choice([0.2, config.map_height - 0.2], m)
        world.scan = rng.integers(0, config.n_sectors + 1, (n, m))
        world.distance_estimate = rng.uniform(0, config.d_max, (n, m, k))
        detected = rng.random((n, m, k)) < 0.5
        expected = _sensing_tables_by_whole_windows(world, detected)
        world._update_sensing_tables(detected)
        np.testing.assert_array_equal(world.sensing_tables, expected)
    assert set(np.unique(world.sensing_tables)) == {0, 1, 5}


# ------------------------------------------------------------- configuration
@pytest.mark.parametrize("kwargs, field", [
    ({"n_uavs": 0}, "n_uavs"),
    ({"map_width": -5}, "map_width"),
    ({"key_areas": [(900, 900, 1100, 1100)]}, "key_areas"),
    ({"patrol_zone": (0, 0, 2000, 10)}, "patrol_zone"),
    ({"d_max": -1.0}, "d_max"),
    ({"obstacle_density": 1.5}, "obstacle_density"),
    ({"scenario": "medium"}, "scenario"),
    ({"not_a_field": 1}, "not_a_field"),
    ({"obstacle_mask": "/nonexistent/mask.npy"}, "obstacle_mask"),
    ({"scan_memory": 1.0}, "scan_memory"),
    ({"scan_memory": -0.5}, "scan_memory"),
    ({"scan_memory": "high"}, "scan_memory"),  # not a number: a ValueError naming the field, not a TypeError
    ({"d_max": "far"}, "d_max"),
])
def test_bad_config_raises_naming_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        envs.parallel_env(**kwargs)


def test_a_small_map_without_blocks_keeps_the_default_block_size():
    """block_size is read only where blocks are drawn: a 60 m map with obstacle_density=0 (or a mask) takes the
    default (20, 80); with blocks to draw, the bound is the map's shorter side."""
    small = dict(map_width=60, map_height=60, key_areas=[(20, 20, 40, 40)], patrol_zone=(10, 10, 50, 50), d_max=50.0)
    env = envs.parallel_env(**small, obstacle_density=0.0)
    env.reset(seed=0)
    assert env.config.block_size == (20, 80) and not env.obstacles.any()
    with pytest.raises(ValueError, match=r"block_size=\(20, 80\) is invalid: .* = 60 \(or obstacle_density=0"):
        envs.make_config(**small, obstacle_density=0.12)
    assert envs.parallel_env(**small, obstacle_density=0.12, block_size=(5, 20)).obstacles.any()


def test_mask_of_wrong_shape_and_too_many_uavs(tmp_path):
    path = tmp_path / "mask.npy"
    np.save(path, np.zeros((10, 10), dtype=bool))
    with pytest.raises(ValueError, match="obstacle_mask.*shape"):
        envs.parallel_env(obstacle_mask=str(path))
    with pytest.raises(ValueError, match="n_uavs"):
        envs.parallel_env(**SMALL, key_areas=[(0, 0, 3, 3)], patrol_zone=(0, 0, 2, 2), n_uavs=5,
                          obstacle_density=0.0)


def test_an_unreadable_mask_file_is_refused_naming_the_field(tmp_path):
    import imageio.v3 as iio

    (tmp_path / "text.png").write_text("not an image")
    iio.imwrite(tmp_path / "whole.png", np.full((200, 200), 255, dtype=np.uint8))
    (tmp_path / "truncated.png").write_bytes((tmp_path / "whole.png").read_bytes()[:60])
    np.save(tmp_path / "objects.npy", np.array([{"a": 1}], dtype=object))
    np.save(tmp_path / "words.npy", np.array(["a", "b"]))
    (tmp_path / "text.npy").write_text("not an array")
    for name, reason in (("text.png", "not a readable PNG image"), ("truncated.png", "not a readable PNG image"),
                         ("objects.npy", "not a readable .npy array"),
                         ("words.npy", "an .npy array of numbers or bools, not of <U1"),
                         ("text.npy", "not a readable .npy array")):
        with pytest.raises(ValueError, match=f"obstacle_mask='{re.escape(str(tmp_path / name))}' is invalid: {reason}"
                           ) as caught:
            envs.parallel_env(obstacle_mask=str(tmp_path / name))
        assert "\n" not in str(caught.value)  # one line


def test_png_mask(tmp_path):
    import imageio.v3 as iio

    image = np.full((200, 200), 255, dtype=np.uint8)
    image[10:30, 10:30] = 0
    path = tmp_path / "city.png"
    iio.imwrite(path, image)
    env = envs.parallel_env(**SMALL, key_areas=[(100, 100, 150, 150)], patrol_zone=(100, 100, 150, 150),
                            obstacle_mask=str(path))
    assert env.obstacles.sum() == 400 and env.obstacles[15, 15]


@pytest.mark.parametrize("mode", ["1", "L", "I;16", "LA", "P", "RGB", "RGBA"])
def test_a_png_mask_is_read_on_its_own_scale(mode, tmp_path):
    """Black is an obstacle and white is free in every PNG kind a paint program writes: a 1-bit PNG's black
    (False) and a 16-bit grey's dark values too, not only 8-bit ones; grey + alpha reads the grey."""
    from PIL import Image

    from envs.config import load_obstacle_mask

    grey = np.full((200, 200), 255, dtype=np.uint8)
    grey[10:30, 10:30] = 0  # the obstacle
    grey[50:60, 50:60] = 100  # dark grey: an obstacle
    grey[70:80, 70:80] = 160  # light grey: free
    image = Image.fromarray(grey)
    if mode == "I;16":
        image = Image.fromarray(grey.astype(np.uint16) * 257)
    elif mode == "LA":
        image = Image.merge("LA", [image, Image.fromarray(np.full_like(grey, 255))])
    elif mode != "L":
        image = image.convert(mode)
    path = tmp_path / "city.png"
    image.save(path)
    mask = load_obstacle_mask(str(path), (200, 200))
    expected = grey < 128
    if mode == "1":  # one bit: Pillow's conversion dithers the greys, so only black and white are sure
        expected, mask = expected[:40], mask[:40]
    assert np.array_equal(mask, expected)


def test_small_team_warns_once():
    config_module._warned_team_sizes.discard("small team")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        envs.parallel_env(n_uavs=2)
        envs.parallel_env(n_uavs=2)
    assert sum("localization needs" in str(w.message) for w in caught) == 1


def test_a_team_of_min_detecting_with_several_emitters_warns_once():
    """m = 3 with 2 emitters: I(t) needs all three UAVs to hear both emitters in one beam at once (docs/model.md
    §11); the oracle localizes in no episode of 20 (m = 4: 3 of 20). m = 4 and the multi preset do not warn."""
    config_module._warned_team_sizes.discard("one beam for every emitter")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        envs.make_config(n_uavs=4, n_sources=2)
        envs.make_config("multi")
        assert not any("in its one beam" in str(w.message) for w in caught)
        envs.make_config(n_sources=2)
        envs.make_config(n_sources=3)
    messages = [str(w.message) for w in caught if "in its one beam" in str(w.message)]
    assert messages == ["n_uavs=3 with n_sources=2: I(t) needs every emitter detected by >= 3 UAVs at once "
                        "(docs/model.md §11), so each of the 3 UAVs must hear all 2 emitters in its one beam at "
                        "the same step, which is rare; emitter_localization_rate scores each emitter alone, and "
                        "more UAVs give the team room"]


def test_presets_and_overrides():
    easy = envs.make_config("easy")
    assert easy.obstacle_density == 0.0 and easy.patrol_zone == easy.key_areas[0]
    hard = envs.make_config("hard", n_uavs=5)
    assert hard.shadowing_sigma_db == 4.0 and hard.source_speed == 0.5 and hard.n_uavs == 5
    assert envs.make_config().reward_distance_max == pytest.approx(math.hypot(200, 200))
    assert envs.make_config().replace(d_max=150.0).d_max == 150.0


# -------------------------------------------------------------- bad actions
@pytest.mark.parametrize("action, error", [
    (np.array([1, 2, 3]), ValueError),
    (np.array([1.0, 2.0]), TypeError),
    (np.array([9, 0]), ValueError),
    (np.array([0, -1]), ValueError),
])
def test_bad_actions_raise(action, error):
    env = envs.parallel_env()
    env.reset(seed=0)
    actions = hover(env)
    actions["uav_1"] = action
    with pytest.raises(error, match="uav_1"):
        env.step(actions)


def test_missing_agent_raises():
    env = envs.parallel_env()
    env.reset(seed=0)
    actions = hover(env)
    del actions["uav_2"]
    with pytest.raises(ValueError, match="uav_2"):
        env.step(actions)


# -------------------------------------------------------- reference policies
def test_reference_policies_floor_and_ceiling():
    env = envs.parallel_env(scenario="easy", track_sensing_table=False)
    rates = {}
    for name in ("random", "sweep", "oracle"):
        policy = make_reference_policy(name, env)
        rates[name] = np.mean([run_episode(env, policy, seed=s)["localization_rate"] for s in range(6)])
    assert rates["random"] < 0.05
    assert rates["oracle"] > 0.9
    assert rates["sweep"] > 0.5


def test_render_rgb_array_frame():
    env = envs.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    env.step({a: np.array([1, 1]) for a in env.agents})
    second = env.render()
    assert second.shape == frame.shape and not np.array_equal(frame, second)
    env.close()


def test_a_recorded_gif_and_mp4_hold_the_rendered_frames(tmp_path):
    """enjoy.py's recording: every frame, in order, close to the rendered one (a GIF's 256-colour palette,
    an MP4's lossy codec), and the GIF loops at the env's frame rate."""
    import imageio.v3 as iio
    from PIL import Image

    from sb3_murppo.scripts.enjoy import write_recording

    env = envs.parallel_env(render_mode="rgb_array", max_steps=6)
    env.reset(seed=0)
    frames = [env.render()]
    while env.agents:
        env.step({agent: np.array([3, 2]) for agent in env.agents})
        frames.append(env.render())
    env.close()
    for suffix, tolerance in ((".gif", 2.0), (".mp4", 2.0)):  # measured: about 1.1 and 0.5
        path = write_recording(tmp_path / f"replay{suffix}", frames, env.metadata["render_fps"])
        written = iio.imread(path, index=None)[..., :3].astype(np.float64)
        assert written.shape[0] == len(frames) == 7
        errors = np.abs(written - np.stack(frames)).mean(axis=(1, 2, 3))  # mean error per frame, 0-255 scale
        assert errors.max() < tolerance, (suffix, errors)
    with Image.open(tmp_path / "replay.gif") as gif:
        assert gif.info["loop"] == 0 and gif.info["duration"] == 1000 / env.metadata["render_fps"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["replay.gif", "replay.mp4"]  # no partial file


def test_trilateration_stays_bounded_with_noisy_near_collinear_ranges():
    rng = np.random.default_rng(0)
    source = np.array([500.0, 500.0])
    worst = 0.0
    for _ in range(200):
        positions = source + rng.normal(0, 1, size=(3, 2)) * np.array([20.0, 0.5]) + np.array([30.0, 0.0])
        distances = np.hypot(*(positions - source).T) * 10 ** (rng.normal(0, 4, size=3) / 20)
        result = trilaterate(positions, distances, bounds=((0, 0), (1000, 1000)))
        assert 0 <= result.estimate[0] <= 1000 and 0 <= result.estimate[1] <= 1000
        worst = max(worst, result.residual)
    assert np.isfinite(worst)


def test_trilateration_memo_answers_as_the_batch_does():
    from envs.geometry import TrilaterationMemo, trilaterate_batch

    rng = np.random.default_rng(1)
    bounds = ((0.0, 0.0), (1000.0, 1000.0))
    memo = TrilaterationMemo(5, 4, 5, 1e3, bounds)
    positions = rng.uniform(0, 1000, size=(5, 4, 2))
    distances = rng.uniform(50, 150, size=(5, 4))
    used = np.ones((5, 4), dtype=bool)
    used[2, 3] = False
    distances[2, 3] = 0.0
    rows = np.array([0, 2, 4])
    for step in range(4):
        if step == 2:  # copy 2's UAVs move and copy 4's ranges change; copy 0 asks the same problem again
            positions[2] += 1.5
            distances[4, 1] += 0.25
        estimate, degenerate = memo.solve(rows, positions[rows], distances[rows], used[rows])
        expected = trilaterate_batch(positions[rows], distances[rows], used[rows], 5, 1e3, bounds)
        assert np.array_equal(estimate, expected.estimate) and np.array_equal(degenerate, expected.degenerate)
    assert memo.asked == 4 * 3 and memo.solved == 3 + 2  # all three at first; then only the two changed ones


def _trilateration_problems(rng, count: int):
    """Random problems of 3 to 7 UAVs: spread, at cell centres, collinear, in one point, in a corner of the map,
    at very small and very large scales; exact and noisy ranges, none at all; some UAVs not used."""
    for trial in range(count):
        m, rows, kind = int(rng.integers(3, 8)), int(rng.integers(1, 6)), trial % 6
        source = rng.uniform(0, 1000, size=(rows, 1, 2))
        if kind == 0:
            positions = source + rng.normal(size=(rows, m, 2)) * 50
        elif kind == 1:
            positions = np.round(source + rng.normal(size=(rows, m, 2)) * 20) + 0.5
        elif kind == 2:
            along = rng.normal(size=(rows, m, 1))
            positions = source + np.concatenate([along * 30, along * 30 * rng.normal()], axis=-1)
        elif kind == 3:
            positions = np.repeat(source + rng.normal(size=(rows, 1, 2)), m, axis=1)
        elif kind == 4:
            positions = np.clip(rng.uniform(-5, 8, size=(rows, m, 2)), 0, 1000)
        else:
            positions = source + rng.normal(size=(rows, m, 2)) * rng.choice([1e-6, 1.0, 1e3])
        distances = np.hypot(*(positions - source).transpose(2, 0, 1))
        if trial % 3 == 0:
            distances = distances * np.exp(rng.normal(size=distances.shape) * 0.2)
        if trial % 7 == 0:
            distances = distances * 0
        used = np.ones((rows, m), dtype=bool)
        for row in range(rows):
            used[row, rng.choice(m, size=int(rng.integers(0, m - 2)), replace=False)] = False
        yield positions, np.where(used, distances, 0.0), used


def test_trilateration_in_floats_is_the_array_trilateration(monkeypatch):
    """A few problems are solved one by one in Python floats, more as arrays: the same estimates, condition
    numbers, degenerate flags and residuals, bit for bit, whatever the geometry (docs/model.md §4)."""
    import envs.geometry as geometry

    rng = np.random.default_rng(0)
    compared = 0
    for positions, distances, used in _trilateration_problems(rng, 600):
        for bounds in (((0.0, 0.0), (1000.0, 1000.0)), None):
            for steps in (0, 1, 5):
                answers = []
                for few in (10 ** 9, 0):  # every problem in floats, then every problem as arrays
                    monkeypatch.setattr(geometry, "FEW_PROBLEMS_IN_FLOATS", few)
                    answers.append(geometry.trilaterate_batch(positions, distances, used, steps, 1e3, bounds))
                in_floats, as_arrays = answers
                for name in ("estimate", "condition_number", "residual", "degenerate"):
                    expected, got = getattr(as_arrays, name), getattr(in_floats, name)
                    assert got.dtype == expected.dtype and got.shape == expected.shape
                    assert got.tobytes() == expected.tobytes(), (name, positions, distances, used, bounds, steps)
                compared += 1
    assert compared == 600 * 6


def test_approach_shaping_reads_the_positions_after_a_reset():
    from envs.rewards import approach_potential, potential_shaping
    from envs.world import World

    config = envs.make_config(scenario="paper", approach_shaping=30.0, shaping_gamma=1.0, track_sensing_table=False)
    world = World(config, 2)
    world.seed([3, 4])
    world.reset()
    world.step(np.ones((2, config.n_uavs), dtype=np.int64), np.zeros((2, config.n_uavs), dtype=np.int64))
    starts = np.array([[[700.5, 700.5], [702.5, 700.5], [704.5, 700.5]]])
    world.reset(copies=[1], uav_positions=starts)
    x0, y0 = world.x.copy(), world.y.copy()
    moves = np.full((2, config.n_uavs), 3, dtype=np.int64)
    world.step(moves, np.zeros((2, config.n_uavs), dtype=np.int64))
    expected = potential_shaping(approach_potential(x0, y0, world.key_centres, 30.0, config.d_max),
                                 approach_potential(world.x, world.y, world.key_centres, 30.0, config.d_max), 1.0)
    assert np.array_equal(world.components[..., -1], expected)


def test_render_human_mode_headless(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    env = envs.parallel_env(render_mode="human", max_steps=3)
    env.reset(seed=0)
    assert env.render() is None
    env.step({a: np.array([1, 1]) for a in env.agents})
    env.close()


def test_start_positions_respect_safe_distance():
    env = envs.parallel_env(**SMALL, key_areas=[(90, 90, 110, 110)], patrol_zone=(90, 90, 110, 110), n_uavs=6,
                            safe_distance=4.0, obstacle_density=0.0)
    for seed in range(30):
        env.reset(seed=seed)
        positions = env.uav_positions
        gaps = np.hypot(*(positions[:, None, :] - positions[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= 4.0


def test_safety_rule_in_agent_order_on_crowded_teams():
    """The batched move resolution equals the safety rule applied UAV by UAV (eqs. 8-10, docs/model.md §3),
    on teams packed so tightly that most steps have UAVs checking each other."""
    from envs.geometry import UNIT_VECTORS
    from envs.world import World

    for safe_distance in (1.0, 2.5):
        config = envs.make_config(scenario="paper", n_uavs=6, patrol_zone=(490, 490, 500, 500),
                                  safe_distance=safe_distance, track_sensing_table=False)
        world = World(config, n_copies=8)
        world.seed(list(range(8)))
        world.reset()
        rng = np.random.default_rng(1)
        blocked_by_others = 0
        for _ in range(40):
            moves = rng.integers(0, 9, size=(8, 6))
            xs, ys = world.x.copy(), world.y.copy()
            expected_collided = np.zeros((8, 6), dtype=bool)
            for c in range(8):
                for i in range(6):
                    if moves[c, i] == 0:
                        continue
                    cos_phi, sin_phi = UNIT_VECTORS[moves[c, i] - 1]
                    nx, ny = xs[c, i] + config.speed * cos_phi, ys[c, i] + config.speed * sin_phi
                    inside = 0 <= nx < config.map_width and 0 <= ny < config.map_height
                    others = [j for j in range(6) if j != i]
                    blocked = (not inside or world.obstacles[int(ny), int(nx)]
                               or any(int(xs[c, j]) == int(nx) and int(ys[c, j]) == int(ny) for j in others)
                               or any((nx - xs[c, j]) ** 2 + (ny - ys[c, j]) ** 2 < safe_distance ** 2
                                      for j in others))
                    blocked_by_others += bool(blocked and inside and not world.obstacles[int(ny), int(nx)])
                    expected_collided[c, i] = blocked
                    if not blocked:
                        xs[c, i], ys[c, i] = nx, ny
            world.step(moves, np.zeros((8, 6), dtype=np.int64))
            np.testing.assert_array_equal(world.collided, expected_collided)
            np.testing.assert_array_equal(world.x, xs)
            np.testing.assert_array_equal(world.y, ys)
        assert blocked_by_others > 20  # the UAVs did get in each other's way


def test_team_coverage_by_hand():
    """docs/model.md §6: 64 shared traces of where the team's beams swept the key area without a detection."""
    from envs.contract import COVERAGE_SIDE, OBS_SIZE, TEAM_COVERAGE_NAMES, observation_names
    from envs.geometry import in_beam

    env = envs.RadiationSearchEnv(scenario="easy", team_coverage=0.5, track_sensing_table=False)
    cells = env.world.coverage_cells
    assert len(TEAM_COVERAGE_NAMES) == COVERAGE_SIDE ** 2 == len(cells)
    assert observation_names(team_coverage=0.5) == observation_names() + TEAM_COVERAGE_NAMES
    assert env.config.observation_size == OBS_SIZE + len(cells)
    assert cells[0] == pytest.approx((412.5, 412.5)) and cells[-1] == pytest.approx((587.5, 587.5))
    uavs = [(405.5, 405.5), (595.5, 405.5), (500.5, 595.5)]
    obs, _ = env.reset(seed=0, options={"source_position": (590.0, 590.0), "uav_positions": uavs})
    assert (obs["uav_0"][OBS_SIZE:] == 0).all()
    obs, *_ = env.step({"uav_0": np.array([0, 1]), "uav_1": np.array([0, 0]), "uav_2": np.array([0, 7])})
    obs, _, _, _, infos = env.step({"uav_0": np.array([0, 3]), "uav_1": np.array([0, 0]), "uav_2": np.array([0, 0])})
    coverage = obs["uav_0"][OBS_SIZE:]
    assert all((obs[a][OBS_SIZE:] == coverage).all() for a in env.agents)  # shared over the team link
    expected = np.zeros(len(cells))
    assert not any(infos[a]["detected"] for a in env.agents)  # the source is in none of these beams
    for step, (i, scan) in enumerate([(0, 1), (2, 7), (0, 3)]):  # (UAV, scan); the last step's weigh 1
        x, y = uavs[i]
        swept = in_beam(x, y, scan, cells[:, 0], cells[:, 1], env.config.sector_half_angle)
        swept &= np.hypot(cells[:, 0] - x, cells[:, 1] - y) <= env.config.d_max
        expected[swept] = np.maximum(expected[swept], 0.5 if step < 2 else 1.0)
    np.testing.assert_allclose(coverage, expected)
    assert coverage.max() == 1.0 and (coverage == 0).any()
    obs, _ = env.reset(seed=1)
    assert (obs["uav_0"][OBS_SIZE:] == 0).all()
    parallel_api_test(envs.RadiationSearchEnv(scenario="easy", team_coverage=0.9, scan_memory=0.9), num_cycles=30)


def test_team_bearing_by_hand():
    """docs/model.md §6: the bearing and distance to the team's pooled estimate, else to the nearest key-area
    centre, in the relative move's and the relative scan's frames."""
    from envs.contract import OBS_ESTIMATE_X, OBS_ESTIMATE_Y, OBS_SIZE, observation_names, team_bearing_names

    env = envs.RadiationSearchEnv(scenario="easy", team_bearing=True, track_sensing_table=False)
    assert observation_names(team_bearing=True) == observation_names() + team_bearing_names()
    assert env.config.observation_size == OBS_SIZE + 6
    (centre,) = env.world.key_centres
    d_max = env.config.d_max

    def expected(position, target, scan, seen):
        bearing = math.atan2(target[1] - position[1], target[0] - position[0])
        reference = math.atan2(centre[1] - position[1], centre[0] - position[0])
        heading = (max(scan, 1) - 1) * 2 * math.pi / 8
        return [float(seen), (1 + math.cos(bearing - reference)) / 2, (1 + math.sin(bearing - reference)) / 2,
                (1 + math.cos(bearing - heading)) / 2, (1 + math.sin(bearing - heading)) / 2,
                min(math.hypot(target[0] - position[0], target[1] - position[1]) / d_max, 1.0)]

    uavs = [(440.5, 500.5), (360.5, 300.5), (300.5, 700.5)]
    obs, _ = env.reset(seed=0, options={"source_position": (470.0, 500.0), "uav_positions": uavs})
    for agent, position in zip(env.agents, uavs):  # nothing detected yet: the target is the key area's centre
        np.testing.assert_allclose(obs[agent][OBS_SIZE:], expected(position, centre, 0, False), atol=1e-6)
    obs, _, _, _, infos = env.step({"uav_0": np.array([0, 1]), "uav_1": np.array([0, 3]), "uav_2": np.array([0, 0])})
    assert infos["uav_0"]["detected"] and not infos["uav_1"]["detected"] and not infos["uav_2"]["detected"]
    width, height = env.config.map_width, env.config.map_height
    pooled = (float(obs["uav_0"][OBS_ESTIMATE_X]) * width, float(obs["uav_0"][OBS_ESTIMATE_Y]) * height)
    assert pooled == pytest.approx((470.0, 500.0), abs=1.0)  # the one detecting UAV's own estimate
    for agent, position, scan in zip(env.agents, uavs, (1, 3, 0)):
        np.testing.assert_allclose(obs[agent][OBS_SIZE:], expected(position, pooled, scan, True), atol=1e-4)
    for _ in range(3):  # nobody detects any more: the pooled estimate stays
        obs, *_ = env.step({a: np.array([0, 5]) for a in env.agents})
    np.testing.assert_allclose(obs["uav_1"][OBS_SIZE:], expected(uavs[1], pooled, 5, True), atol=1e-4)
    obs, _ = env.reset(seed=1)
    assert obs["uav_0"][OBS_SIZE] == 0.0
    parallel_api_test(envs.RadiationSearchEnv(scenario="multi", team_bearing=True, max_steps=30), num_cycles=30)


def test_parallel_env_infos_read_themselves_on_first_use():
    import json

    from envs.infos import PAPER_INFO_KEYS, SlotInfo

    env = envs.parallel_env(scenario="hard", max_steps=5, track_sensing_table=False)
    env.reset(seed=0)
    *_, infos = env.step({a: np.array([1, 1]) for a in env.agents})
    info = infos["uav_1"]
    assert isinstance(info, SlotInfo) and info.get("episode") is None  # a key the env never sets: not filled
    unread = json.loads(json.dumps(infos["uav_0"]))  # json's C encoder, first to read it
    assert set(PAPER_INFO_KEYS) <= set(unread) and unread["position"] == list(infos["uav_0"]["position"])
    assert set(PAPER_INFO_KEYS) <= set(info) and dict(info) == info.copy()
    decoded = json.loads(json.dumps(info))
    assert decoded["scan"] == 1 and decoded["position"] == list(info["position"])
    env.step({a: np.array([0, 0]) for a in env.agents})
    assert info["scan"] == 1  # a step's infos keep that step's values


@pytest.mark.parametrize("overrides", [{"scenario": "paper"},
                                       {"scenario": "multi"},
                                       {"scenario": "paper", "n_sources": 2,
                                        "key_areas": ((100.0, 100.0, 300.0, 250.0), (500.0, 600.0, 900.0, 700.0),
                                                      (700.0, 100.0, 730.0, 500.0))}])
def test_reset_draws_are_numpys_choice_and_uniform(overrides):
    """The world's reset draws each source's key area and point as ``Generator.choice(p=...)`` and
    ``Generator.uniform`` draw them (its cheaper form of the same arithmetic): the same areas, the same
    floats, and each copy's generator left in the same state, over many seeds."""
    from gymnasium.utils import seeding

    from envs.world import World

    config = envs.make_config(track_sensing_table=False, **overrides)
    world = World(config, n_copies=64)
    world.seed(list(range(100, 164)))
    references = [seeding.np_random(seed)[0] for seed in range(100, 164)]
    for _ in range(3):  # successive resets of the same streams
        world.reset()
        for copy, rng in enumerate(references):
            for band in range(config.n_sources):
                area = np.asarray(config.key_areas, dtype=np.float64)[
                    rng.choice(len(config.key_areas), p=world.area_probabilities)]
                point = (rng.uniform(area[0], area[2]), rng.uniform(area[1], area[3]))
                assert world.source_areas[copy, band].tolist() == area.tolist()
                assert world.sources[copy, band].tolist() == [float(point[0]), float(point[1])]
            picks = rng.choice(len(world.start_cells), size=config.n_uavs, replace=False)
            if config.safe_distance > 1.0:
                picks = world._spread_picks(picks, rng)
            assert world.x[copy].tolist() == (world.start_cells[picks, 0] + 0.5).tolist()
            assert world.rngs[copy].bit_generator.state == rng.bit_generator.state
    assert len(set(world.source_areas[:, :, 0].ravel().tolist())) == len(config.key_areas)  # every area drawn


def test_shadowing_draws_are_numpys_normal():
    """The world draws each copy's shadowing as ``Generator.normal(0, σ, size)`` draws it (its cheaper form of
    the same arithmetic): the same floats for every covering beam, each copy's generator left in the same
    state."""
    from gymnasium.utils import seeding

    from envs.world import World

    config = envs.make_config(scenario="hard", track_sensing_table=False)
    world = World(config, n_copies=40)
    world.seed(list(range(40)))
    references = [seeding.np_random(seed)[0] for seed in range(40)]
    rng = np.random.default_rng(1)
    for _ in range(3):
        covered = rng.random((40, config.n_uavs, 1)) < 0.6
        shadowing = world._draw_shadowing(covered)
        for copy, reference in enumerate(references):
            expected = reference.normal(0.0, config.shadowing_sigma_db, size=int(covered[copy].sum()))
            assert shadowing[copy][covered[copy]].tolist() == expected.tolist()
            assert (shadowing[copy][~covered[copy]] == 0.0).all()
            assert world.rngs[copy].bit_generator.state == reference.bit_generator.state


@pytest.mark.parametrize("overrides", [{"scenario": "easy"}, {"scenario": "hard", "source_speed": 2.0, "n_sources": 2}])
def test_world_replaces_the_state_it_has_returned(overrides):
    """``World.step`` and ``World.reset`` give the arrays of ``REPLACED_STATE`` new objects and never write into the
    ones a step returned, so the infos keep them as their step's snapshot without copying (``SNAPSHOT_ARRAYS``)."""
    from envs.geometry import scan_angle_array
    from envs.infos import SNAPSHOT_ARRAYS
    from envs.world import REPLACED_STATE, World

    assert set(SNAPSHOT_ARRAYS) <= set(REPLACED_STATE)
    config = envs.make_config(track_sensing_table=False, max_steps=6, **overrides)
    n, m, k = 6, config.n_uavs, config.n_sources
    world = World(config, n_copies=n)
    world.seed(list(range(n)))
    centre = np.mean(np.asarray(config.key_areas[0]).reshape(2, 2), axis=0) + 0.37
    around = centre + 8.0 * np.stack([np.cos(np.arange(m)), np.sin(np.arange(m))], axis=1)  # the team near it

    def restart(copies):  # every emitter at the first key area's centre, the team around it: it localizes
        world.reset(copies, source_positions=np.tile(centre, (len(copies), k, 1)),
                    uav_positions=np.tile(around, (len(copies), 1, 1)))

    restart(np.arange(n))
    rng = np.random.default_rng(0)
    sector = 2 * np.pi / config.n_sectors
    changed = dict.fromkeys(REPLACED_STATE, 0)
    for step in range(14):
        kept = {name: getattr(world, name) for name in REPLACED_STATE}
        values = {name: array.copy() for name, array in kept.items()}
        bearing = np.arctan2(centre[1] - world.y, centre[0] - world.x)  # each UAV's beam on the emitters
        scans = (np.round(bearing / sector).astype(np.int64) % config.n_sectors) + 1
        assert np.allclose(np.cos(scan_angle_array(config.n_sectors)[scans - 1] - bearing), 1.0, atol=0.1)
        result = world.step(rng.integers(0, 9, (n, m)) * (rng.random((n, m)) < 0.3), scans)
        if step % 4 == 3:
            restart(np.array([1, 4]))  # some copies start again, as the vector env resets them
        if result.truncated.any():
            restart(np.flatnonzero(result.truncated))
        for name, array in kept.items():
            np.testing.assert_array_equal(array, values[name], err_msg=name)  # as the step returned it
            changed[name] += not np.array_equal(getattr(world, name), array, equal_nan=True)
    still = ("collided", "degenerate") + (() if config.source_speed > 0 else ("sources",))  # no collision, no walk,
    still += () if config.shadowing_sigma_db > 0 else ("error_sum",)  # and exact ranges: no error
    assert all(changed[name] for name in REPLACED_STATE if name not in still), str(changed)


@pytest.mark.parametrize("overrides", [
    {"scenario": "paper", "n_uavs": 8, "patrol_zone": (490.0, 490.0, 506.0, 506.0), "safe_distance": 2.0, "speed": 3.0},
    {"scenario": "easy", "n_uavs": 5, "patrol_zone": (495.0, 495.0, 505.0, 505.0), "speed": 0.7, "safe_distance": 0.5}])
def test_safety_rule_in_order_is_the_same_copy_by_copy_and_over_copies(overrides):
    """The copies that need the safety rule in agent order (eqs. 8-10) get the same positions and collisions
    whether they are resolved one by one in Python floats or agent by agent over all of them at once."""
    from envs.world import World

    config = envs.make_config(track_sensing_table=False, **overrides)
    by_copy, over_copies = World(config, n_copies=24), World(config, n_copies=24)
    by_copy.FEW_COPIES_IN_ORDER, over_copies.FEW_COPIES_IN_ORDER = 10 ** 9, 0
    for world in (by_copy, over_copies):
        world.seed(list(range(24)))
        world.reset()
    rng = np.random.default_rng(0)
    collisions = 0
    for _ in range(60):
        moves, scans = rng.integers(0, 9, (2, 24, config.n_uavs))
        for world in (by_copy, over_copies):
            world.step(moves, scans)
        for name in ("x", "y", "collided"):
            np.testing.assert_array_equal(getattr(by_copy, name), getattr(over_copies, name), err_msg=name)
        collisions += int(by_copy.collided.sum())
    assert collisions > 20  # the teams are crowded: the rule blocks moves
