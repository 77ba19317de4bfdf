"""``n_sectors``: the scanner's sector count, 4, 8 (the paper's), 16 or 32 (docs/model.md §3). One config field;
the contract, the observation, the hold, the reference policies, the policies and the exported files follow."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch as th

import envs
from envs.contract import scan_from_feature
from envs.geometry import in_beam
from envs.reference_policies import make_reference_policy
from sb3_murppo import IPPO, MAPPO, MURPPO
from sb3_murppo.common.networks.action_rules import relative_scan_index
from sb3_murppo.evaluation.episodes import evaluate_team
from tests.conftest import TINY_ENV


@pytest.mark.parametrize("n", [4, 8, 16, 32])
def test_the_sectors_tile_the_circle(n):
    config = envs.make_config(n_sectors=n)
    assert config.sector_half_angle == pytest.approx(math.pi / n)
    bearings = np.random.default_rng(0).uniform(0, 2 * math.pi, 2000)
    x, y = 500 + 50 * np.cos(bearings), 500 + 50 * np.sin(bearings)
    covering = np.stack([in_beam(500.0, 500.0, s, x, y, config.sector_half_angle, n) for s in range(1, n + 1)])
    assert (covering.sum(axis=0) == 1).all()  # every bearing in exactly one sector (no point on a boundary here)
    # sector s points along (s − 1) · 360° / n
    expected = (np.round(bearings / (2 * math.pi / n)).astype(int) % n) + 1
    np.testing.assert_array_equal(np.argmax(covering, axis=0) + 1, expected)


def test_n_sectors_is_checked_and_sets_the_default_half_angle():
    with pytest.raises(ValueError) as error:
        envs.make_config(n_sectors=12)
    assert "RadiationSearchConfig.n_sectors=12 is invalid: one of (4, 8, 16, 32)" in str(error.value)
    assert envs.make_config(n_sectors=16, beam_half_angle=0.5).sector_half_angle == 0.5  # an explicit angle stays
    assert envs.make_config().sector_half_angle == math.pi / 8  # the paper's, as before


@pytest.mark.parametrize("n", [4, 16, 32])
def test_the_env_follows_the_sector_count(n):
    env = envs.RadiationSearchEnv(**TINY_ENV, n_sectors=n, scan_memory=0.9)
    assert tuple(env.action_space("uav_0").nvec) == (9, n + 1)
    assert env.observation_space("uav_0").shape == (9 + n,)
    observations, _ = env.reset(seed=0)
    actions = {agent: np.array([0, n]) for agent in env.agents}  # the last sector
    observations, _, _, _, infos = env.step(actions)
    obs = observations["uav_0"]
    assert scan_from_feature(obs[3], n) == n and obs[3] == pytest.approx(1.0)
    assert obs[9] == 1.0 and not obs[10:].any()  # the scan memory: the current sector's trace, slot 0
    with pytest.raises(ValueError, match=f"scan in 0..{n}"):
        env.step({agent: np.array([0, n + 1]) for agent in env.agents})
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV, n_sectors=n)
    venv.reset()
    with pytest.raises(ValueError, match=f"scan in 0..{n}"):
        venv.step(np.tile([[0, n + 1]], (venv.num_envs, 1)))


@pytest.mark.parametrize("n", [4, 16])
def test_the_reference_policies_use_every_sector(n):
    env = envs.RadiationSearchEnv(**{**TINY_ENV, "scenario": "paper", "max_steps": 60}, n_sectors=n)
    sweep = make_reference_policy("sweep", env)
    observations, _ = env.reset(seed=1)
    sweep.reset()
    scans = set()
    for _ in range(n):
        actions = sweep(observations)
        scans |= {int(a[1]) for agent, a in actions.items() if observations[agent][2] >= 1.0}
        observations, *_ = env.step(actions)
    assert scans <= set(range(1, n + 1)) and len(scans) >= n - 1
    for name in ("random", "oracle", "bayes"):
        policy = make_reference_policy(name, env, **({"seed": 0} if name == "random" else {}))
        metrics = evaluate_team(env, policy, 2, seed=0)
        assert 0.0 <= metrics["localization_rate"] <= 1.0
    oracle = make_reference_policy("oracle", env)
    observations, _ = env.reset(seed=2)
    actions = oracle(observations)
    sx, sy = env.source_position
    for agent, action in actions.items():
        x, y = env.uav_positions[env.agent_name_mapping[agent]]
        assert in_beam(x, y, int(action[1]), sx, sy, env.config.sector_half_angle, n) or action[0] != 0


def test_the_relative_scan_frame_is_a_permutation_with_16_sectors():
    obs = th.zeros(17, 9)
    obs[:, 3] = th.arange(17) / 16.0  # every scan heading 0..16
    index = relative_scan_index(obs, 16)
    assert index.shape == (17, 17)
    for row in index:
        assert sorted(row.tolist()) == list(range(17)) and row[0] == 0
    assert index[5, 5] == 1  # the current heading is the "no turn" logit


@pytest.mark.parametrize("algorithm", [MURPPO, IPPO, MAPPO])
@pytest.mark.parametrize("n", [4, 16])
def test_the_algorithms_train_act_save_and_export_with_n_sectors(algorithm, n, tmp_path):
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV, n_sectors=n)
    kwargs = {"policy_kwargs": {"relative_scan": True}} if algorithm is not MAPPO else {}
    model = algorithm("MlpPolicy", venv, n_steps=20, batch_size=20, n_epochs=1, seed=0, **kwargs)
    model.learn(240)
    scans = model.rollout_buffer.actions[..., 1]
    assert scans.min() >= 0 and scans.max() <= n
    if n == 16 and algorithm is MURPPO:
        assert scans.max() > 8  # ε and the policy reach the sectors beyond the paper's 8
    observations = venv.reset()
    actions, _ = model.predict(observations, deterministic=False)
    assert actions[:, 1].max() <= n and actions[:, 0].max() <= 8
    model.save(tmp_path / "model.zip")
    loaded = algorithm.load(tmp_path / "model.zip", env=venv)
    np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0],
                                  model.predict(observations, deterministic=True)[0])
    from sb3_murppo.evaluation.protocol import model_env_kwargs

    assert model_env_kwargs(str(tmp_path / "model.zip"))["n_sectors"] == n
    with pytest.raises(ValueError, match="n_sectors"):
        algorithm.load(tmp_path / "model.zip", env=envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV))
    if algorithm is MAPPO:
        return
    paths = model.export_uav_policies(tmp_path / "export")
    manifest = json.loads((tmp_path / "export" / "manifest.json").read_text())
    assert manifest["action_nvec"] == [9, n + 1]
    greedy, _ = model.predict(observations, deterministic=True)
    for slot in range(venv.num_envs):
        module = th.jit.load(str(paths[slot % 3]))
        np.testing.assert_array_equal(module(th.as_tensor(observations[slot])).numpy(), greedy[slot])
