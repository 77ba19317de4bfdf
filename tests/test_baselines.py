"""IPPO, MAPPO and MAA2C: learning, parameter sharing, centralized critic, save/load, export."""

import copy
import math

import numpy as np
import pytest
import torch as th

import envs
from sb3_murppo import ALGOS, IPPO, MAA2C, MAPPO, MURPPO
from sb3_murppo.common.networks.action_rules import scan_heading
from tests.conftest import TINY_ENV, evaluate_identity
from tests.team_identity_env import make_identity_env


def test_algorithm_registry():
    assert ALGOS == {"murppo": MURPPO, "ippo": IPPO, "mappo": MAPPO, "maa2c": MAA2C}


def test_ippo_is_murppo_without_its_ingredients():
    model = IPPO("MlpPolicy", make_identity_env(n_uavs=3, n_copies=1), n_steps=20, batch_size=20)
    assert not model.separate_clip and not model.epsilon_greedy and not model.policy.detection_hold
    assert model.critic_learning_rate is None and model.exploration_rate == 0.0
    switched = IPPO("MlpPolicy", make_identity_env(n_uavs=3, n_copies=1), separate_clip=True, n_steps=20,
                    batch_size=20)
    assert switched.separate_clip


@pytest.mark.parametrize("cls, kwargs, steps", [
    (IPPO, dict(learning_rate=3e-3, n_steps=32, batch_size=64, n_epochs=4), 12_000),
    (MAPPO, dict(learning_rate=3e-3, critic_learning_rate=3e-3, n_steps=32, batch_size=32, n_epochs=4,
                 agent_id_input=True), 12_000),
    (MAA2C, dict(learning_rate=3e-3, critic_learning_rate=3e-3, n_steps=8, agent_id_input=True,
                 use_rms_prop=False, normalize_advantage=True), 30_000),
])
def test_baselines_learn_known_answer_env(cls, kwargs, steps):
    env = make_identity_env(n_uavs=3, n_copies=4, seed=1)
    model = cls("MlpPolicy", env, seed=1, policy_kwargs=dict(net_arch=[32, 32]), **kwargs)
    model.learn(steps)
    accuracy = evaluate_identity(model, make_identity_env(n_uavs=3, n_copies=4, seed=2))
    assert accuracy > 0.9, (cls.__name__, accuracy)


@pytest.mark.parametrize("cls", [MAPPO, MAA2C])
def test_centralized_critic_reads_global_state(cls):
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    model = cls("MlpPolicy", venv, n_steps=20, batch_size=10) if cls is MAPPO else cls("MlpPolicy", venv)
    policy = model.policy
    assert policy.critic_trunk.layers[0].weight.shape[1] == venv.state_space.shape[0] == 27
    obs = th.as_tensor(venv.reset())
    state = policy.global_state(obs)
    raw = venv.unwrapped.env_method("state")
    np.testing.assert_allclose(state.numpy(), np.stack([raw[0], raw[3]]), atol=1e-7)


@pytest.mark.parametrize("cls", [MAPPO, MAA2C])
def test_actor_parameters_are_shared(cls):
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    model = cls("MlpPolicy", venv)
    policy = model.policy
    for parameter in policy.actor_parameters():
        assert parameter.shape[0] == 1  # one parameter set for every UAV
    obs = th.as_tensor(venv.reset())
    same_obs = obs[:1].repeat(3, 1)  # three UAVs seeing the same thing act the same
    before = policy.get_distribution(same_obs).distribution[0].logits.detach().clone()
    assert th.allclose(before[0], before[1]) and th.allclose(before[1], before[2])
    with th.no_grad():
        policy.move_branch.bias[0, 0, 3] += 1.0  # "change UAV 0's actor"
    after = policy.get_distribution(same_obs).distribution[0].logits.detach()
    for agent in range(3):
        assert not th.allclose(after[agent], before[agent])  # ... changes every UAV's


@pytest.mark.parametrize("cls", [MAPPO, MAA2C, IPPO])
def test_finite_losses_on_real_env_and_team_logs(cls, tmp_path):
    from stable_baselines3.common.logger import configure

    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    kwargs = dict(n_steps=20, batch_size=20) if cls is not MAA2C else dict(n_steps=10)
    model = cls("MlpPolicy", venv, seed=0, **kwargs)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(6 * 20 * 4, log_interval=1)
    values = model.logger.name_to_value
    for key in ("train/value_loss", "train/policy_gradient_loss", "train/entropy_loss", "train/approx_kl"):
        assert key in values and math.isfinite(values[key]), key
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("rollout/localization_rate", "rollout/ep_rew_mean/uav_0", "train/approx_kl/uav_2",
                "train/learning_rate_critic"):
        assert key in header, key


RELATIVE = {"relative_scan": True, "relative_move": True}


@pytest.mark.parametrize("cls", [MAPPO, MAA2C, IPPO])
@pytest.mark.parametrize("env_kwargs, policy_kwargs", [
    ({}, {}),
    ({"scan_memory": 0.9}, {}),  # 17 floats, the critic's state too
    ({"scan_memory": 0.9}, RELATIVE),  # the relative frames of docs/model.md §9.5, the move frame in the file
])
def test_save_load_predict_and_export(cls, env_kwargs, policy_kwargs, tmp_path):
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV, **env_kwargs)
    kwargs = dict(n_steps=20, batch_size=20) if cls is not MAA2C else dict(n_steps=10)
    model = cls("MlpPolicy", venv, seed=0, policy_kwargs=dict(policy_kwargs), **kwargs)
    model.learn(240)
    model.save(tmp_path / "model.zip")
    from sb3_murppo.evaluation.protocol import model_env_kwargs

    assert model_env_kwargs(str(tmp_path / "model.zip")) == {"scan_memory": env_kwargs.get("scan_memory", 0.0),
                                                            "n_sectors": 8, "n_sources": 1, "team_coverage": 0.0,
                                                            "team_bearing": False}
    loaded = cls.load(tmp_path / "model.zip", env=envs.make_vec_env(n_envs=1, seed=1, **TINY_ENV, **env_kwargs))
    for p1, p2 in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values()):
        assert th.allclose(p1, p2)
    obs = venv.reset()
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(expected, loaded.predict(obs, deterministic=True)[0])
    paths = loaded.export_uav_policies(tmp_path / "export")
    for slot in range(venv.num_envs):
        exported = th.jit.load(str(paths[slot % 3]))(th.as_tensor(obs[slot])).numpy()
        np.testing.assert_array_equal(exported, expected[slot])
    with pytest.raises(ValueError, match="n_uavs=3"):
        cls.load(tmp_path / "model.zip", env=envs.make_vec_env(n_envs=1, n_uavs=4, **TINY_ENV, **env_kwargs))


@pytest.mark.parametrize("cls", [MAPPO, MAA2C])
def test_shared_actor_relative_frames_relabel_its_logits(cls):
    """The shared actor's relative law is its network's law relabelled, as MURPPO's (docs/model.md §9.5):
    relative move logit 1 scores the heading towards the key-area centre, relative scan logit 1 the
    current heading; hover and "off" stay themselves. The frame comes from the env and is saved."""
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    config = venv.config
    model = cls("MlpPolicy", venv, seed=0, policy_kwargs=dict(RELATIVE))
    x0, y0, x1, y1 = config.key_areas[0]
    centre = ((x0 + x1) / 2, (y0 + y1) / 2)
    assert model.policy.key_area_centres == [centre]
    assert model.policy.map_size == (config.map_width, config.map_height)
    obs = th.as_tensor(venv.reset())
    with th.no_grad():
        relative = [d.logits for d in model.policy.get_distribution(obs).distribution]
        plain = copy.deepcopy(model.policy)
        plain.relative_scan = plain.relative_move = False
        absolute = [d.logits for d in plain.get_distribution(obs).distribution]
    for slot in range(3):
        position = obs[slot, :2].numpy() * (config.map_width, config.map_height)
        towards = envs.contract.heading_towards(centre[0] - position[0], centre[1] - position[1])
        th.testing.assert_close(relative[0][slot, [towards, 0]], absolute[0][slot, [1, 0]])  # normalized logits
        heading = max(int(scan_heading(obs[slot])), 1)  # an idle sensor counts as heading 1
        th.testing.assert_close(relative[1][slot, [heading, 0]], absolute[1][slot, [1, 0]])


def test_mappo_agent_id_export_matches_predict(tmp_path):
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    model = MAPPO("MlpPolicy", venv, n_steps=20, batch_size=20, agent_id_input=True, seed=0)
    model.learn(120)
    paths = model.export_uav_policies(tmp_path)
    obs = venv.reset()
    expected, _ = model.predict(obs, deterministic=True)
    for slot in range(3):
        np.testing.assert_array_equal(th.jit.load(str(paths[slot]))(th.as_tensor(obs[slot])).numpy(), expected[slot])


def test_value_normalization_tracks_returns():
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    model = MAPPO("MlpPolicy", venv, n_steps=20, batch_size=20, seed=0)
    model.learn(240)
    returns = model.rollout_buffer.returns
    assert model.policy.value_std.item() != 1.0
    assert abs(model.policy.value_mean.item() - model.return_rms.mean) < 1e-6
    assert np.isfinite(returns).all()
