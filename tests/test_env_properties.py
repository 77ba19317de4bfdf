"""Property tests (hypothesis) over random configs and action sequences."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import envs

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
