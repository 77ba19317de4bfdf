"""Property tests (hypothesis) over random configs and action sequences."""

import math

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import envs
from envs.reference_policies import POLICIES, make_reference_policy
from envs.vec_env import make_vec_env

configs = st.fixed_dictionaries({
    "n_uavs": st.integers(3, 6),
    "obstacle_density": st.sampled_from([0.0, 0.12, 0.3]),
    "safe_distance": st.sampled_from([1.0, 1.5, 3.0]),
    "city_seed": st.integers(0, 5),
    "patrol_side": st.sampled_from([40, 80, 160]),
    "shadowing_sigma_db": st.sampled_from([0.0, 4.0]),
    "source_speed": st.sampled_from([0.0, 0.5]),
})


def build(params):
    side = params["patrol_side"]
    c = 100.0
    return envs.parallel_env(
        map_width=200, map_height=200, n_uavs=params["n_uavs"], obstacle_density=params["obstacle_density"],
        safe_distance=params["safe_distance"], city_seed=params["city_seed"], block_size=(5, 20),
        key_areas=[(80.0, 80.0, 120.0, 120.0)], patrol_zone=(c - side / 2, c - side / 2, c + side / 2, c + side / 2),
        shadowing_sigma_db=params["shadowing_sigma_db"], source_speed=params["source_speed"], d_max=60.0,
        max_steps=40,
    )


# database=None: no .hypothesis/ folder in the tree
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
@given(params=configs, seed=st.integers(0, 2**16), actions=st.lists(
    st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=6, max_size=6), min_size=40, max_size=40))
def test_invariants_hold_for_random_configs_and_actions(params, seed, actions):
    env = build(params)
    cfg = env.config
    observations, _ = env.reset(seed=seed)
    sensing = env.sensing_table.copy()
    space = env.observation_space("uav_0")
    for step_actions in actions:
        act = {agent: np.array(step_actions[i]) for i, agent in enumerate(env.agents)}
        observations, _, _, _, infos = env.step(act)
        positions = env.uav_positions
        # never leave the map
        assert np.all(positions >= 0) and np.all(positions[:, 0] < cfg.map_width)
        assert np.all(positions[:, 1] < cfg.map_height)
        # never inside an obstacle
        assert not env.obstacles[positions[:, 1].astype(int), positions[:, 0].astype(int)].any()
        # never closer than D
        for i in range(cfg.n_uavs):
            for j in range(i):
                assert math.dist(positions[i], positions[j]) >= cfg.safe_distance - 1e-9
        # PT shows every UAV in its cell
        pt = env.position_table
        for i, (x, y) in enumerate(positions):
            assert pt[int(y), int(x)] == i + 1
        # observations inside the observation space
        for agent, obs in observations.items():
            assert space.contains(obs), (agent, obs)
        # ST only grows
        now = env.sensing_table
        assert np.all(now >= sensing)
        sensing = now.copy()
        assert infos["uav_0"]["n_detecting"] == sum(infos[a]["detected"] for a in infos)
    assert env.agents == []


# Every preset with options drawn over their whole ranges (None: the preset's own value). Map sides of
# 400 m and more hold every preset's patrol zone.
PRESET_OPTIONS = st.fixed_dictionaries({
    "scenario": st.sampled_from(list(envs.SCENARIOS)),
    "n_uavs": st.one_of(st.none(), st.integers(3, 8)),
    "n_sectors": st.sampled_from([None, 4, 16, 32]),
    "n_sources": st.one_of(st.none(), st.integers(1, 3)),
    "map_width": st.sampled_from([None, 400, 1500]),
    "map_height": st.sampled_from([None, 400, 1500]),
    "obstacle_density": st.sampled_from([None, 0.0, 0.3]),
    "shadowing_sigma_db": st.sampled_from([None, 0.0, 6.0]),
    "nlos_db_per_cell": st.sampled_from([None, 2.0]),
    "source_speed": st.sampled_from([None, 0.0, 2.0]),
    "speed": st.sampled_from([None, 0.5, 10.0]),
    "max_steps": st.sampled_from([None, 1, 5, 30]),
    "scan_memory": st.sampled_from([None, 0.9]),
    "team_coverage": st.sampled_from([None, 0.8]),
    "team_bearing": st.sampled_from([None, True]),
    "approach_shaping": st.sampled_from([None, 10.0]),
    "city_seed": st.one_of(st.none(), st.integers(0, 10**6)),
})


@settings(suppress_health_check=[HealthCheck.too_slow])  # the example count is the profile's (tests/conftest.py)
@given(options=PRESET_OPTIONS, seed=st.integers(0, 2**16))
def test_presets_with_random_options_step_on_every_world_and_play_every_reference_policy(options, seed):
    """A preset with any valid options is either refused by make_config in one line naming a field, or it
    plays: every reference policy scores a rate in [0, 1], the batched world and the SuperSuit reference give
    the same observations and rewards under the same actions, and the torch world's observations lie in
    the space with finite rewards."""
    kwargs = {name: value for name, value in options.items() if value is not None}
    try:
        envs.make_config(**kwargs)
    except ValueError as error:
        message = str(error)
        assert message.startswith("RadiationSearchConfig.") and "\n" not in message, message
        event(f"refused: {message.split('=')[0]}")  # counted by --hypothesis-show-statistics
        return
    event("played")
    env = envs.RadiationSearchEnv(track_sensing_table=False, **kwargs)
    for name in POLICIES:
        policy = make_reference_policy(name, env, **({"seed": seed} if name == "random" else {}))
        observations, _ = env.reset(seed=seed)
        steps = localized = 0
        while env.agents:
            observations, _, _, _, infos = env.step(policy(observations))
            localized += bool(infos[env.possible_agents[0]]["localized"])
            steps += 1
        assert steps == env.config.max_steps and env.localization_rate == localized / steps, name
    rng = np.random.default_rng(seed)
    worlds = {backend: make_vec_env(n_envs=2, seed=seed, backend=backend, track_sensing_table=False, **kwargs)
              for backend in ("batched", "supersuit")}
    worlds["torch"] = make_vec_env(n_envs=2, seed=seed, world_device="cpu", track_sensing_table=False, **kwargs)
    space = worlds["batched"].observation_space
    first = {name: world.reset() for name, world in worlds.items()}
    np.testing.assert_array_equal(first["batched"], first["supersuit"])
    for _ in range(min(env.config.max_steps, 30) + 2):  # past an episode's end: the copies reset
        actions = rng.integers(0, worlds["batched"].action_space.nvec, size=(worlds["batched"].num_envs, 2))
        stepped = {name: world.step(actions.copy()) for name, world in worlds.items()}
        for name, (observations, rewards, _, _) in stepped.items():
            assert np.all(np.isfinite(rewards)), name
            assert np.all(observations >= space.low) and np.all(observations <= space.high), name
        np.testing.assert_array_equal(stepped["batched"][0], stepped["supersuit"][0])
        np.testing.assert_array_equal(stepped["batched"][1], stepped["supersuit"][1])
        np.testing.assert_array_equal(stepped["batched"][2], stepped["supersuit"][2])
    for world in worlds.values():
        world.close()
