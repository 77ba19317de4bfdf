"""The SB3 vector view and the SuperSuit 3.11 / SB3 2.9 fixes of issue 2, point 4."""

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

import envs

TINY = {"scenario": "easy", "max_steps": 10}


def run(venv, steps, seed=0):
    rng = np.random.default_rng(seed)
    trace = [venv.reset()]
    for _ in range(steps):
        obs, rewards, dones, infos = venv.step(rng.integers(0, 9, size=(venv.num_envs, 2)))
        trace.append(obs)
    return np.stack(trace)


def test_slots_and_agent_index():
    venv = envs.make_vec_env(n_envs=3, seed=0, **TINY)
    assert isinstance(venv, VecEnv)
    assert venv.num_envs == 9
    np.testing.assert_array_equal(venv.agent_index, [0, 1, 2] * 3)
    np.testing.assert_array_equal(venv.copy_index, [0, 0, 0, 1, 1, 1, 2, 2, 2])
    obs = venv.reset()
    assert obs.shape == (9, 9) and obs.dtype == np.float32
    # slot = copy * m + agent: the x coordinate of slot 4 is copy 1's uav_1
    first = venv.unwrapped.get_attr("uav_positions", indices=[4])[0]
    assert obs[4, 0] == pytest.approx(first[1, 0] / 1000)
    venv.close()


def test_sb3_seed_call_works():
    venv = envs.make_vec_env(n_envs=1, **TINY)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0)  # calls env.seed()
    model.learn(48)


def test_copies_distinct_and_reproducible():
    venv = envs.make_vec_env(n_envs=4, seed=7, **TINY)
    first = run(venv, 25)
    copies = first[0].reshape(4, 3, 9)
    assert len({copies[c].tobytes() for c in range(4)}) == 4
    again = envs.make_vec_env(n_envs=4, seed=7, **TINY)
    np.testing.assert_array_equal(first, run(again, 25))
    other = envs.make_vec_env(n_envs=4, seed=8, **TINY)
    assert not np.array_equal(first, run(other, 25))


def test_unseeded_copies_differ():
    venv = envs.make_vec_env(n_envs=3, **TINY)
    copies = venv.reset().reshape(3, 3, 9)
    assert len({copies[c].tobytes() for c in range(3)}) == 3


def test_multiprocess_seeds_distinct_and_match_in_process():
    venv = envs.make_vec_env(n_envs=4, seed=3, num_cpus=2, **TINY)
    try:
        multi = run(venv, 12)
    finally:
        venv.close()
    copies = multi[0].reshape(4, 3, 9)
    assert len({copies[c].tobytes() for c in range(4)}) == 4
    local = run(envs.make_vec_env(n_envs=4, seed=3, **TINY), 12)
    np.testing.assert_array_equal(multi, local)


def test_truncation_dones_and_infos():
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY)
    venv.reset()
    for t in range(10):
        obs, rewards, dones, infos = venv.step(np.zeros((6, 2), dtype=np.int64))
        assert dones.dtype == np.bool_
        assert len({id(info) for info in infos}) == 6
        if t < 9:
            assert not dones.any()
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (9,)
        assert info["terminal_observation"][4] == pytest.approx(1.0)  # t/T = 1 at the end
        assert "episode" in info and info["episode"]["l"] == 10
        assert "episode_localization_rate" in info
        assert "reset_info" not in info
    assert obs[0, 4] == 0.0  # auto-reset: the next episode's first observation


def test_multiprocess_infos_are_distinct_objects():
    venv = envs.make_vec_env(n_envs=2, seed=0, num_cpus=2, **TINY)
    try:
        venv.reset()
        _, _, _, infos = venv.step(np.zeros((6, 2), dtype=np.int64))
        assert len({id(info) for info in infos}) == 6
    finally:
        venv.close()


def test_render_mode_attribute_and_frame():
    venv = envs.make_vec_env(n_envs=2, seed=0, render_mode="rgb_array", **TINY)
    assert venv.get_attr("render_mode") == ["rgb_array"] * 6
    venv.reset()
    frame = venv.render()
    assert frame.ndim == 3


def test_bad_vec_actions():
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY)
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 2), dtype=np.int64))
    with pytest.raises(TypeError, match="integers"):
        venv.step(np.zeros((3, 2), dtype=np.float32))


def test_bad_env_kwarg_in_vec_env():
    with pytest.raises(ValueError, match="not_a_field"):
        envs.make_vec_env(n_envs=1, not_a_field=3)
