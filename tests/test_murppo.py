"""MURPPO tests in SB3's style: learning, smoke, save/load, independence, hand-computed loss, export."""

import copy
import json
import math

import numpy as np
import pytest
import torch as th
from rl_zoo3.utils import SimpleLinearSchedule
from torch import nn

import envs
from sb3_murppo import MURPPO
from sb3_murppo.common.learning.buffers import AgentMajorSamples
from tests.conftest import TINY_ENV, evaluate_identity
from tests.team_identity_env import make_identity_env


def tiny_model(env=None, **kwargs):
    env = env if env is not None else make_identity_env(n_uavs=3, n_copies=2)
    params = {"n_steps": 20, "batch_size": 20, "n_epochs": 2, "seed": 0}
    params.update(kwargs)
    return MURPPO("MlpPolicy", env, **params)


# ----------------------------------------------------------------- learning
def test_learns_known_answer_team_env():
    env = make_identity_env(n_uavs=3, n_copies=4, seed=1)
    model = MURPPO("MlpPolicy", env, learning_rate=3e-3, critic_learning_rate=3e-3, n_steps=32, batch_size=64,
                   n_epochs=4, exploration_decay=0.5, seed=1, policy_kwargs=dict(net_arch=[32, 32]))
    model.learn(12_000)
    accuracy = evaluate_identity(model, make_identity_env(n_uavs=3, n_copies=4, seed=2))
    assert accuracy > 0.9, accuracy


def test_runs_on_radiation_env_and_logs_team_keys(tmp_path):
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    model = tiny_model(venv, tensorboard_log=str(tmp_path))
    model.learn(3 * 2 * 20 * 3)
    stats = model.team_stats
    assert stats.episodes >= 4 and len(stats.history) == stats.episodes
    assert all(0.0 <= h["localization_rate"] <= 1.0 for h in stats.history)
    assert model.exploration_rate == pytest.approx(0.99 ** stats.episodes)
    assert list(tmp_path.glob("MURPPO_1/events.out.tfevents.*"))
    # the logged window holds every finished episode's rate (the key itself: test_logger_keys)
    assert list(stats.localization_rates) == [h["localization_rate"] for h in stats.history][-stats.window:]


def test_logger_keys(tmp_path):
    from stable_baselines3.common.logger import configure

    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    model = tiny_model(venv)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(3 * 20 * 3)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ["rollout/ep_rew_mean", "rollout/ep_rew_mean/uav_0", "rollout/ep_rew_mean/uav_2",
                "rollout/localization_rate", "rollout/exploration_eps", "rollout/team_rew_mean",
                "train/approx_kl", "train/approx_kl/uav_1", "train/clip_fraction_move", "train/clip_fraction_scan",
                "train/entropy_move", "train/entropy_scan", "train/learning_rate_actor",
                "train/learning_rate_critic", "train/value_loss", "train/policy_gradient_loss", "time/fps"]:
        assert key in header, key


def test_progress_bar(capsys):
    model = tiny_model()
    model.learn(240, progress_bar=True)
    assert model.num_timesteps == 240
    shown = capsys.readouterr()
    assert "240/240" in shown.out + shown.err  # the bar reached the whole budget


# -------------------------------------------------------------------- smoke
@pytest.mark.parametrize("policy_kwargs", [
    {},
    {"net_arch": [16]},
    {"net_arch": {"pi": [32, 16], "vf": [8, 8]}},
    {"activation_fn": nn.ReLU},
    {"ortho_init": False},
    {"detection_hold": False},
])
def test_policy_kwargs(policy_kwargs):
    model = tiny_model(policy_kwargs=policy_kwargs)
    model.learn(240)
    hidden = policy_kwargs.get("net_arch", [64, 64])
    hidden = hidden["pi"] if isinstance(hidden, dict) else hidden
    assert model.policy.actor_trunk.layers[0].weight.shape == (3, 9, hidden[0])


@pytest.mark.parametrize("kwargs", [
    {"separate_clip": False},
    {"epsilon_greedy": False},
    {"critic_learning_rate": None},
    {"learning_rate": SimpleLinearSchedule(1e-3), "critic_learning_rate": SimpleLinearSchedule(5e-3)},
    {"gae_lambda": 0.95},
    {"clip_range_vf": 0.2},
])
def test_ablation_switches_train(kwargs):
    model = tiny_model(**kwargs)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(240)
    assert model._n_updates > 0
    # every switch still trains the actor and the critic (no parameter group stays frozen)
    moved = [not th.equal(b, p) for b, p in zip(before, model.policy.parameters())]
    assert all(moved), [n for (n, _), m in zip(model.policy.named_parameters(), moved) if not m]


def test_separate_learning_rates_and_clamped_schedule():
    model = tiny_model(learning_rate=SimpleLinearSchedule(1e-3), critic_learning_rate=SimpleLinearSchedule(5e-3))
    model.learn(240)
    rates = {g["name"]: g["lr"] for g in model.policy.optimizer.param_groups}
    assert rates["actor"] < 1e-3 and rates["critic"] == pytest.approx(5 * rates["actor"])
    # overshooting total_timesteps: progress is clamped at 0, never a negative rate
    model._update_current_progress_remaining(10_000, 240)
    model._update_learning_rate(model.policy.optimizer)
    assert all(g["lr"] == 0.0 for g in model.policy.optimizer.param_groups)
    assert model.logger.name_to_value["train/learning_rate_critic"] == 0.0


@pytest.mark.parametrize("kwargs, field", [
    ({"exploration_final_eps": 2.0}, "exploration"),
    ({"exploration_decay": 0.0}, "exploration_decay"),
    ({"batch_size": 0}, "batch_size"),
    ({"gamma": 1.5}, "gamma"),
    ({"target_kl": 0.01}, "target_kl"),
    ({"learning_rate": "fast"}, "learning_rate"),
    ({"n_uavs": 4}, "n_uavs"),
    ({"policy_kwargs": {"net_arch": []}}, "net_arch"),
])
def test_bad_constructor_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        tiny_model(**kwargs)


def test_env_without_team_layout_is_rejected():
    import gymnasium as gym
    from gymnasium import spaces
    from stable_baselines3.common.env_util import make_vec_env

    class Single(gym.Env):
        observation_space = spaces.Box(0, 1, (9,), np.float32)
        action_space = spaces.MultiDiscrete([9, 9])

        def reset(self, seed=None, options=None):
            return np.zeros(9, np.float32), {}

        def step(self, action):
            return np.zeros(9, np.float32), 0.0, False, False, {}

    with pytest.raises(ValueError, match="n_uavs"):
        MURPPO("MlpPolicy", make_vec_env(Single, n_envs=3))


# --------------------------------------------------------- rollout contents
def test_epsilon_one_executes_uniform_actions():
    model = tiny_model(exploration_initial_eps=1.0, exploration_decay=1.0)
    model.learn(120)
    buffer = model.rollout_buffer
    # with ε = 1 every executed (and stored) action is uniform: both branches cover many values
    assert len(np.unique(buffer.actions[..., 0])) > 5 and len(np.unique(buffer.actions[..., 1])) > 5


def test_rollout_log_probs_match_policy_before_update():
    model = tiny_model(exploration_initial_eps=0.5, exploration_decay=1.0)
    _, callback = model._setup_learn(60, None)
    snapshot = copy.deepcopy(model.policy.state_dict())
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    buffer = model.rollout_buffer
    model.policy.load_state_dict(snapshot)
    obs = th.as_tensor(buffer.observations.reshape(-1, 9))
    actions = th.as_tensor(buffer.actions.reshape(-1, 2)).long()
    with th.no_grad():
        move, scan = model.policy.get_distribution(obs).distribution
        am = model.policy.to_agent_major(actions).reshape(-1, 2)
        lp = th.stack([model.policy.to_slot_major(move.log_prob(am[:, 0]).view(3, -1)),
                       model.policy.to_slot_major(scan.log_prob(am[:, 1]).view(3, -1))], dim=-1)
    np.testing.assert_allclose(buffer.log_probs_branches.reshape(-1, 2), lp.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buffer.log_probs.reshape(-1), lp.sum(-1).numpy(), rtol=1e-5, atol=1e-5)


def test_rollout_sampling_follows_the_policy_probabilities():
    """The rollout's inverse-CDF sampler draws each category with its probability, never a zero one."""
    from sb3_murppo.common.networks.action_rules import sample_categorical

    probabilities = th.tensor([[0.5, 0.0, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]])
    th.manual_seed(0)
    draws = sample_categorical(th.log(probabilities).expand(50_000, 2, 4))
    frequencies = th.stack([th.bincount(draws[:, row], minlength=4) for row in range(2)]).float() / 50_000
    assert th.allclose(frequencies, probabilities, atol=0.01), frequencies
    assert (draws[:, 0] != 1).all() and (draws[:, 1] == 3).all()


def test_predict_and_rollout_draw_with_one_sampler():
    """``predict`` and the rollout use the same sampler: the same torch seed gives the same actions and
    log-probabilities (ε off), and greedy ``predict`` is the argmax of each branch."""
    model = tiny_model(epsilon_greedy=False)
    obs = th.as_tensor(np.random.default_rng(0).random((6, 9)).astype(np.float32))
    obs[::2, 2] = 1.0  # half the UAVs do not detect: the policy decides there, the hold elsewhere
    with th.no_grad():
        th.manual_seed(7)
        actions, _, log_prob = model.policy(obs)
        th.manual_seed(7)
        executed, _, log_prob_branches, _ = model._select_actions(obs)
        np.testing.assert_array_equal(actions.numpy(), model.policy.to_slot_major(executed).numpy())
        np.testing.assert_allclose(log_prob.numpy(), model.policy.to_slot_major(log_prob_branches).sum(-1).numpy(),
                                   rtol=1e-6)
        th.manual_seed(7)
        np.testing.assert_array_equal(model.predict(obs.numpy())[0], actions.numpy())
        move_logits, scan_logits = model.policy.agent_logits(model.policy.to_agent_major(obs))
        greedy = th.stack([move_logits.argmax(-1), scan_logits.argmax(-1)], dim=-1)
        greedy = model.policy.to_slot_major(greedy).numpy()
        free = obs.numpy()[:, 2] == 1.0
        assert free.sum() == 3
        np.testing.assert_array_equal(model.predict(obs.numpy(), deterministic=True)[0][free], greedy[free])


def test_epsilon_greedy_replaces_actions_with_uniform_ones():
    model = tiny_model(detection_hold=False)
    obs = th.as_tensor(np.random.default_rng(0).random((6, 9)).astype(np.float32))
    obs[:, 2] = 1.0  # nobody detects
    th.manual_seed(0)
    model.exploration_rate = 1.0
    with th.no_grad():
        explored = th.cat([model._select_actions(obs)[0].reshape(-1, 2) for _ in range(3000)])
    counts = th.stack([th.bincount(explored[:, branch], minlength=9) for branch in range(2)]).float()
    assert th.allclose(counts / len(explored), th.full((2, 9), 1 / 9), atol=0.01)
    model.exploration_rate = 0.0
    with th.no_grad():
        actions, _, log_probs, _ = model._select_actions(obs)
        out = model.policy.evaluate_agent_actions(model.policy.to_agent_major(obs), actions)
    assert th.equal(log_probs[..., 0], out["log_prob_move"]) and th.equal(log_probs[..., 1], out["log_prob_scan"])


def test_detection_hold_in_predict():
    model = tiny_model()
    obs = np.random.default_rng(0).random((6, 9)).astype(np.float32)
    obs[:, 2] = 1.0
    obs[1, 2], obs[1, 3] = 0.4, 3 / 8  # slot 1 detects with scan heading 3
    actions, _ = model.predict(obs, deterministic=False)
    assert tuple(actions[1]) == (0, 3)


def test_epsilon_decays_per_finished_episode():
    model = tiny_model(exploration_decay=0.9, exploration_final_eps=0.5)
    model.learn(20 * 6 * 2)  # identity env: episodes of 10 steps, 2 copies -> 4 team episodes
    assert model.exploration_rate == pytest.approx(max(0.5, 0.9 ** model.team_stats.episodes))


# ------------------------------------------------------------- independence
def fixed_batch(m=3, batch=16, seed=0, policy_chosen=None):
    g = th.Generator().manual_seed(seed)
    obs = th.rand((m, batch, 9), generator=g)
    obs[..., 2] = 1.0
    return AgentMajorSamples(
        observations=obs,
        actions=th.randint(0, 9, (m, batch, 2), generator=g),
        old_values=th.randn((m, batch), generator=g),
        old_log_prob_move=-2.2 + 0.3 * th.randn((m, batch), generator=g),
        old_log_prob_scan=-2.2 + 0.3 * th.randn((m, batch), generator=g),
        advantages=th.randn((m, batch), generator=g),
        returns=th.randn((m, batch), generator=g),
        policy_chosen=th.ones((m, batch), dtype=th.bool) if policy_chosen is None else policy_chosen,
    )


@pytest.mark.parametrize("agent", [0, 2])
def test_gradient_step_on_one_uav_leaves_others_bit_identical(agent):
    model = tiny_model()
    before = {n: p.detach().clone() for n, p in model.policy.named_parameters()}
    terms = model.loss_terms(fixed_batch(), 0.2)
    model.policy.optimizer.zero_grad()
    terms["loss"][agent].backward()
    from sb3_murppo.common.networks.per_uav import clip_grad_norm_per_agent

    clip_grad_norm_per_agent(list(model.policy.parameters()), 0.5)
    model.policy.optimizer.step()
    for name, parameter in model.policy.named_parameters():
        for j in range(3):
            same = th.equal(parameter[j], before[name][j])
            assert same == (j != agent), (name, j)


def test_per_uav_gradient_clipping_matches_torch_clip_on_each_uav():
    """Each UAV's gradients are clipped as ``clip_grad_norm_`` clips that UAV's own network, bit for bit."""
    from sb3_murppo.common.networks.per_uav import clip_grad_norm_per_agent

    model = tiny_model()
    terms = model.loss_terms(fixed_batch(), 0.2)
    model.policy.optimizer.zero_grad()
    (terms["loss"] * th.tensor([1.0, 1e-6, 50.0])).sum().backward()  # UAV 1's norm stays under the limit
    parameters = list(model.policy.parameters())
    own = [[th.nn.Parameter(p[agent].detach().clone()) for p in parameters] for agent in range(3)]
    for agent, copies in enumerate(own):
        for own_parameter, p in zip(copies, parameters):
            own_parameter.grad = p.grad[agent].clone()
    unclipped_uav_1 = [p.grad[1].clone() for p in parameters]
    norms = clip_grad_norm_per_agent(parameters, 0.5)
    for agent, copies in enumerate(own):
        expected_norm = th.nn.utils.clip_grad_norm_(copies, 0.5)
        assert th.equal(norms[agent], expected_norm)
        for own_parameter, p in zip(copies, parameters):
            assert th.equal(p.grad[agent], own_parameter.grad)
    assert norms[0] > 0.5 and norms[2] > 0.5 and norms[1] < 0.5
    clipped = th.linalg.vector_norm(th.stack([th.linalg.vector_norm(p.grad[2]) for p in parameters]))
    assert clipped == pytest.approx(0.5, rel=1e-5)
    assert all(th.equal(p.grad[1], before) for p, before in zip(parameters, unclipped_uav_1))


def test_per_uav_clipping_takes_each_slice_norm_on_its_own_where_a_row_wise_norm_rounds_otherwise(monkeypatch):
    """A row-wise norm that rounds otherwise than a slice's own norm (here: by a factor) is found by the
    shape's probe, and the clip falls back to the slices' own norms: still torch's clip on each UAV."""
    from sb3_murppo.common.networks import per_uav

    real_row_norms = per_uav._row_norms
    monkeypatch.setattr(per_uav, "_ROW_NORMS_ARE_EXACT", {})
    gradient = th.randn(3, 4, 5)
    assert per_uav.row_norms_are_exact(gradient)  # torch's own row-wise norm, on this machine
    monkeypatch.setattr(per_uav, "_ROW_NORMS_ARE_EXACT", {})
    monkeypatch.setattr(per_uav, "_row_norms", lambda g: real_row_norms(g) * 1.001)
    assert not per_uav.row_norms_are_exact(gradient)
    model = tiny_model()
    terms = model.loss_terms(fixed_batch(), 0.2)
    model.policy.optimizer.zero_grad()
    (terms["loss"] * 50.0).sum().backward()
    parameters = list(model.policy.parameters())
    own = [[th.nn.Parameter(p[agent].detach().clone()) for p in parameters] for agent in range(3)]
    for agent, copies in enumerate(own):
        for own_parameter, p in zip(copies, parameters):
            own_parameter.grad = p.grad[agent].clone()
    norms = per_uav.clip_grad_norm_per_agent(parameters, 0.5)
    for agent, copies in enumerate(own):
        assert th.equal(norms[agent], th.nn.utils.clip_grad_norm_(copies, 0.5))
        for own_parameter, p in zip(copies, parameters):
            assert th.equal(p.grad[agent], own_parameter.grad)


def test_uav0_update_independent_of_other_uavs_samples():
    big = tiny_model(make_identity_env(n_uavs=3, n_copies=2), seed=5)
    small = tiny_model(make_identity_env(n_uavs=1, n_copies=2), seed=5)
    big.learn(20 * 6)  # fills the buffer with a real rollout (and trains once)
    # copy UAV 0's networks and optimizer-free state into the one-UAV model
    with th.no_grad():
        for p_small, p_big in zip(small.policy.parameters(), big.policy.parameters()):
            p_small.copy_(p_big[:1])
    small.policy.optimizer = small.policy.optimizer_class(
        [{"params": small.policy.actor_parameters(), "name": "actor"},
         {"params": small.policy.critic_parameters(), "name": "critic"}], lr=1e-4, eps=1e-5)
    big.policy.optimizer = big.policy.optimizer_class(
        [{"params": big.policy.actor_parameters(), "name": "actor"},
         {"params": big.policy.critic_parameters(), "name": "critic"}], lr=1e-4, eps=1e-5)
    slots_uav0 = np.arange(6) % 3 == 0
    for name in ("observations", "actions", "rewards", "returns", "episode_starts", "values", "log_probs",
                 "advantages", "log_probs_branches", "policy_chosen"):
        setattr(small.rollout_buffer, name, getattr(big.rollout_buffer, name)[:, slots_uav0].copy())
    small.rollout_buffer.full = True
    from stable_baselines3.common.logger import configure

    small.set_logger(configure(None, []))
    big._setup_minibatch_generators()
    small._setup_minibatch_generators()
    big.train()
    small.train()
    for (name, p_small), (_, p_big) in zip(small.policy.named_parameters(), big.policy.named_parameters()):
        assert th.equal(p_small[0], p_big[0]), name


# -------------------------------------------------------- hand-computed loss
def test_loss_matches_hand_computation():
    model = tiny_model(ent_coef=0.01, vf_coef=1.0)
    batch = fixed_batch(m=3, batch=8, seed=3)
    clip = 0.2
    terms = model.loss_terms(batch, clip)
    policy = model.policy
    with th.no_grad():
        move_logits, scan_logits = policy.agent_logits(batch.observations)
        values = policy.agent_values(batch.observations).double().numpy()
    move_logits, scan_logits = move_logits.detach().double().numpy(), scan_logits.detach().double().numpy()
    actions = batch.actions.numpy()

    def log_softmax(x):
        x = x - x.max(axis=-1, keepdims=True)
        return x - np.log(np.exp(x).sum(axis=-1, keepdims=True))

    lp_move_all, lp_scan_all = log_softmax(move_logits), log_softmax(scan_logits)
    for i in range(3):
        adv = batch.advantages[i].double().numpy()
        adv = (adv - adv.mean()) / (np.sqrt(np.mean((adv - adv.mean()) ** 2)) + 1e-8)  # eq. 22
        lp_move = lp_move_all[i, np.arange(8), actions[i, :, 0]]
        lp_scan = lp_scan_all[i, np.arange(8), actions[i, :, 1]]
        r_move = np.exp(lp_move - batch.old_log_prob_move[i].double().numpy())
        r_scan = np.exp(lp_scan - batch.old_log_prob_scan[i].double().numpy())
        l_move = -np.mean(np.minimum(r_move * adv, np.clip(r_move, 1 - clip, 1 + clip) * adv))  # eq. 23
        l_scan = -np.mean(np.minimum(r_scan * adv, np.clip(r_scan, 1 - clip, 1 + clip) * adv))  # eq. 24
        h_move = -np.sum(np.exp(lp_move_all[i]) * lp_move_all[i], axis=-1).mean()  # eq. 27
        h_scan = -np.sum(np.exp(lp_scan_all[i]) * lp_scan_all[i], axis=-1).mean()  # eq. 28
        value_loss = np.mean(0.5 * (batch.returns[i].double().numpy() - values[i]) ** 2)  # eq. 17
        total = (l_move + l_scan) - 0.01 * (h_move + h_scan) + 1.0 * value_loss  # eq. 30, minimized
        assert terms["policy_loss_move"][i].item() == pytest.approx(l_move, abs=1e-6)
        assert terms["policy_loss_scan"][i].item() == pytest.approx(l_scan, abs=1e-6)
        assert terms["entropy_loss"][i].item() == pytest.approx(-(h_move + h_scan), abs=1e-6)
        assert terms["value_loss"][i].item() == pytest.approx(value_loss, abs=1e-6)
        assert terms["loss"][i].item() == pytest.approx(total, abs=1e-6)


def test_masked_actor_loss_matches_hand_computation():
    """actor_samples="chosen" (docs/model.md §9.4): the policy and entropy terms and the advantage
    normalization average over the policy-chosen samples only; the value loss over all of them."""
    model = tiny_model(ent_coef=0.01, vf_coef=1.0)
    chosen = th.tensor([[1, 1, 0, 1, 0, 1],      # UAV 0: held / ε steps at 2 and 4
                        [0, 0, 0, 0, 0, 0],      # UAV 1: nothing chosen (ε = 1): no actor term at all
                        [1, 1, 1, 1, 1, 0]], dtype=th.bool)
    batch = fixed_batch(m=3, batch=6, seed=5, policy_chosen=chosen)
    clip = 0.2
    terms = model.loss_terms(batch, clip)
    with th.no_grad():
        move_logits, scan_logits = model.policy.agent_logits(batch.observations)
        values = model.policy.agent_values(batch.observations).double().numpy()
    actions = batch.actions.numpy()

    def log_softmax(x):
        x = x.double().numpy()
        x = x - x.max(axis=-1, keepdims=True)
        return x - np.log(np.exp(x).sum(axis=-1, keepdims=True))

    lp_move_all, lp_scan_all = log_softmax(move_logits), log_softmax(scan_logits)
    for i in range(3):
        keep = chosen[i].numpy()
        value_loss = np.mean(0.5 * (batch.returns[i].double().numpy() - values[i]) ** 2)  # every sample
        assert terms["value_loss"][i].item() == pytest.approx(value_loss, abs=1e-6)
        if not keep.any():
            assert terms["policy_loss"][i].item() == 0.0 and terms["entropy_loss"][i].item() == 0.0
            assert terms["loss"][i].item() == pytest.approx(value_loss, abs=1e-6)
            continue
        rows = np.flatnonzero(keep)
        adv = batch.advantages[i].double().numpy()[rows]
        adv = (adv - adv.mean()) / (np.sqrt(np.mean((adv - adv.mean()) ** 2)) + 1e-8)  # eq. 22 over chosen
        lp_move = lp_move_all[i, rows, actions[i, rows, 0]]
        lp_scan = lp_scan_all[i, rows, actions[i, rows, 1]]
        r_move = np.exp(lp_move - batch.old_log_prob_move[i].double().numpy()[rows])
        r_scan = np.exp(lp_scan - batch.old_log_prob_scan[i].double().numpy()[rows])
        l_move = -np.mean(np.minimum(r_move * adv, np.clip(r_move, 1 - clip, 1 + clip) * adv))
        l_scan = -np.mean(np.minimum(r_scan * adv, np.clip(r_scan, 1 - clip, 1 + clip) * adv))
        h_move = -np.sum(np.exp(lp_move_all[i, rows]) * lp_move_all[i, rows], axis=-1).mean()
        h_scan = -np.sum(np.exp(lp_scan_all[i, rows]) * lp_scan_all[i, rows], axis=-1).mean()
        total = (l_move + l_scan) - 0.01 * (h_move + h_scan) + value_loss
        assert terms["policy_loss_move"][i].item() == pytest.approx(l_move, abs=1e-6)
        assert terms["policy_loss_scan"][i].item() == pytest.approx(l_scan, abs=1e-6)
        assert terms["entropy_loss"][i].item() == pytest.approx(-(h_move + h_scan), abs=1e-6)
        assert terms["loss"][i].item() == pytest.approx(total, abs=1e-6)
    # The held samples give the actor no gradient: changing their actions changes nothing but the value term.
    altered = batch._replace(actions=th.where(chosen.unsqueeze(-1), batch.actions, (batch.actions + 1) % 9))
    assert th.equal(model.loss_terms(altered, clip)["policy_loss"], terms["policy_loss"])
    # The legacy switch averages over every executed sample, as the unmasked hand computation.
    legacy = tiny_model(ent_coef=0.01, vf_coef=1.0, actor_samples="executed")
    assert th.equal(legacy.loss_terms(batch, clip)["loss"], legacy.loss_terms(batch._replace(
        policy_chosen=th.ones_like(chosen)), clip)["loss"])


def test_rollout_marks_held_and_epsilon_steps_as_not_chosen():
    model = tiny_model(exploration_initial_eps=0.5, exploration_final_eps=0.5)
    obs = th.rand((12, 9))
    obs[:, 2] = th.tensor([0.5, 1.0] * 6)  # even slots detect: the hold decides their action
    th.manual_seed(0)
    actions, _, log_probs, chosen = model._select_actions(obs)
    held = model.policy.to_agent_major(obs)[..., 2] < 1.0
    assert not chosen[held].any()
    # ε: the draws that replaced an unheld action are not chosen either; the rest are the policy's
    assert 0 < chosen.sum() < (~held).sum()
    keep_hold = tiny_model(exploration_initial_eps=1.0, epsilon_breaks_hold=False)
    actions, _, _, chosen = keep_hold._select_actions(obs)
    scans = th.round(model.policy.to_agent_major(obs)[..., 3] * 8).long()
    assert th.equal(actions[held], th.stack([th.zeros_like(scans[held]), scans[held]], dim=-1))
    assert not chosen.any()  # ε = 1 replaces every unheld action


def test_td0_advantage_with_gae_lambda_zero():
    model = tiny_model()
    model.learn(120)
    buffer = model.rollout_buffer
    # A_t = r_t + γ V(s_{t+1}) (1 − done_{t+1}) − V(s_t) for all but the last step (eq. 20)
    r, v, starts = buffer.rewards, buffer.values, buffer.episode_starts
    expected = r[:-1] + 0.9 * v[1:] * (1 - starts[1:]) - v[:-1]
    np.testing.assert_allclose(buffer.advantages[:-1], expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buffer.returns, buffer.advantages + buffer.values, rtol=1e-5, atol=1e-6)


# ----------------------------------------------------------- save and load
def test_save_load_round_trip(tmp_path):
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    model = tiny_model(venv, policy_kwargs={"net_arch": [16, 16], "activation_fn": nn.ReLU})
    model.learn(120)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = MURPPO.load(path, env=envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV))
    assert loaded.n_uavs == 3 and loaded.exploration_rate == model.exploration_rate
    assert loaded.policy_kwargs["net_arch"] == [16, 16] and loaded.policy.activation_fn is nn.ReLU
    assert loaded.critic_learning_rate == model.critic_learning_rate
    for p1, p2 in zip(model.policy.parameters(), loaded.policy.parameters()):
        assert th.allclose(p1, p2)
    obs = venv.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    loaded.learn(120)  # and it keeps training


def test_model_saved_with_the_old_team_size_name_loads(tmp_path):
    """Files of sb3-murppo 0.1.0 stored the team size as ``n_agents`` (also in ``policy_kwargs``)."""
    import json
    import zipfile

    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    model = tiny_model(venv)
    model.save(tmp_path / "new.zip")
    with zipfile.ZipFile(tmp_path / "new.zip") as new, zipfile.ZipFile(tmp_path / "old.zip", "w") as old:
        for item in new.infolist():
            content = new.read(item)
            if item.filename == "data":
                data = json.loads(content)
                data["n_agents"] = data.pop("n_uavs")
                plain = model.policy_kwargs.copy()
                plain["n_agents"] = plain.pop("n_uavs")
                from stable_baselines3.common.save_util import data_to_json

                data["policy_kwargs"] = json.loads(data_to_json({"policy_kwargs": plain}))["policy_kwargs"]
                content = json.dumps(data).encode()
            old.writestr(item, content)
    loaded = MURPPO.load(tmp_path / "old.zip", env=venv)
    assert loaded.n_uavs == 3 and loaded.policy.n_uavs == 3
    obs = venv.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    from sb3_murppo.evaluation import protocol

    assert protocol.saved_team_size(str(tmp_path / "old.zip")) == 3


def test_load_for_another_team_size_or_obs_size_raises(tmp_path):
    model = tiny_model(envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV))
    path = tmp_path / "m.zip"
    model.save(path)
    with pytest.raises(ValueError, match="n_uavs=3.*n_uavs=5"):
        MURPPO.load(path, env=envs.make_vec_env(n_envs=1, n_uavs=5, **TINY_ENV))
    with pytest.raises(ValueError, match="observations of shape"):
        MURPPO.load(path, env=make_identity_env(n_uavs=3, n_copies=1, obs_size=12))
    remembering = tmp_path / "memory.zip"
    tiny_model(envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV, scan_memory=0.9)).save(remembering)
    with pytest.raises(ValueError, match="scan_memory"):  # the same 17 floats, other traces
        MURPPO.load(remembering, env=envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV, scan_memory=0.5))
    with pytest.raises(ValueError, match="scan_memory"):  # 9 floats
        MURPPO.load(remembering, env=envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV))
    with pytest.raises(ValueError, match="n_uavs=3"):
        model.set_env(envs.make_vec_env(n_envs=1, n_uavs=4, **TINY_ENV))


def test_load_missing_or_corrupt_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        MURPPO.load(tmp_path / "nope.zip")
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"this is not a zip file")
    with pytest.raises(ValueError, match="not a readable"):
        MURPPO.load(bad)
    model = tiny_model()
    good = tmp_path / "good.zip"
    model.save(good)
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match="not a readable"):
        MURPPO.load(truncated)
    assert good.exists()  # nothing saved is lost


# ------------------------------------------------------------ relative move
def test_relative_move_frame_comes_from_the_env_and_is_saved(tmp_path):
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    config = venv.config
    model = tiny_model(venv, policy_kwargs={"relative_move": True})
    x0, y0, x1, y1 = config.key_areas[0]
    assert model.policy.key_area_centres == [((x0 + x1) / 2, (y0 + y1) / 2)]
    assert model.policy.map_size == (config.map_width, config.map_height)
    obs = venv.reset()
    observations = model.policy.to_agent_major(th.as_tensor(obs))
    plain = copy.deepcopy(model.policy)
    plain.relative_move = False
    relative, _ = model.policy.agent_logits(observations)
    absolute, _ = plain.agent_logits(observations)
    # The relative law is the network's law relabelled: relative logit 1 (offset 0) scores the heading
    # towards the key-area centre, hover stays hover.
    for agent in range(3):
        position = obs[agent, :2] * (config.map_width, config.map_height)
        towards = envs.contract.heading_towards((x0 + x1) / 2 - position[0], (y0 + y1) / 2 - position[1])
        assert relative[agent, 0, towards] == absolute[agent, 0, 1]
        assert relative[agent, 0, 0] == absolute[agent, 0, 0]
    model.save(tmp_path / "model.zip")
    loaded = MURPPO.load(tmp_path / "model.zip")  # no env: the frame comes from the file
    assert loaded.policy.key_area_centres == model.policy.key_area_centres
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("policy_kwargs, field", [
    ({"relative_move": True}, "key_area_centres"),  # the identity env has no config to read them from
    ({"relative_move": True, "key_area_centres": [], "map_size": (10, 10)}, "key_area_centres"),
    ({"relative_move": True, "key_area_centres": [(1, 2)], "map_size": "big"}, "map_size"),
])
def test_relative_move_without_a_frame_is_refused(policy_kwargs, field):
    with pytest.raises(ValueError, match=field):
        tiny_model(policy_kwargs=policy_kwargs)


# ------------------------------------------------------------------ export
@pytest.mark.parametrize("policy_kwargs, env_kwargs", [
    ({}, {}),
    ({"relative_scan": True, "relative_move": True}, {"scan_memory": 0.9}),  # 17 floats, the frame in the file
])
def test_export_uav_policies_match_predict(tmp_path, policy_kwargs, env_kwargs):
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV, **env_kwargs)
    model = tiny_model(venv, policy_kwargs=policy_kwargs)
    model.learn(240)
    paths = model.export_uav_policies(tmp_path / "export")
    assert [p.name for p in paths] == ["uav_0.pt", "uav_1.pt", "uav_2.pt"]
    modules = [th.jit.load(str(p)) for p in paths]
    obs = venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(15):
        expected, _ = model.predict(obs, deterministic=True)
        for slot in range(venv.num_envs):
            exported = modules[slot % 3](th.as_tensor(obs[slot])).numpy()
            np.testing.assert_array_equal(exported, expected[slot])
        obs, _, _, _ = venv.step(rng.integers(0, 9, size=(6, 2)))
    batch = th.as_tensor(obs[::3])  # uav_0's observations of both copies at once
    np.testing.assert_array_equal(modules[0](batch).numpy(), model.predict(obs, deterministic=True)[0][::3])
    manifest = json.loads((tmp_path / "export" / "manifest.json").read_text())
    assert manifest["observation_size"] == len(manifest["observation"]) == obs.shape[1]
    assert manifest["observation_kwargs"] == {"scan_memory": env_kwargs.get("scan_memory", 0.0), "n_sectors": 8,
                                              "n_sources": 1, "team_coverage": 0.0, "team_bearing": False}


@pytest.mark.parametrize("algo, policy, policy_kwargs, env_kwargs", [
    ("murppo", "MlpPolicy", {"relative_scan": True, "relative_move": True}, {"scan_memory": 0.9}),
    ("murppo", "MlpGruPolicy", {"memory_size": 8}, {}),  # the GRU state carried by the team from step to step
    ("mappo", "MlpPolicy", {}, {}),  # one shared actor: each file carries its UAV's id
])
def test_the_exported_files_alone_play_the_models_episodes(tmp_path, algo, policy, policy_kwargs, env_kwargs):
    """A team of exported files (``ExportedTeam``: ``torch.jit.load`` of each ``uav_<i>.pt``, no model) scores
    the same episodes as the model's greedy ``predict``, step for step."""
    from sb3_murppo import ALGOS
    from sb3_murppo.common.model_files.export import ExportedTeam
    from sb3_murppo.evaluation.episodes import evaluate_team, model_policy

    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV, **env_kwargs)
    extra = {"sequence_length": 8} if policy == "MlpGruPolicy" else {}
    model = ALGOS[algo](policy, venv, n_steps=40, batch_size=40, n_epochs=2, seed=0, policy_kwargs=policy_kwargs,
                        **extra)
    model.learn(480)
    model.export_uav_policies(tmp_path / "deploy")
    env = envs.RadiationSearchEnv(**TINY_ENV, **env_kwargs)
    team = ExportedTeam(tmp_path / "deploy", env.possible_agents)
    assert team.recurrent is (policy == "MlpGruPolicy")
    exported = evaluate_team(env, team, 4, seed=7)
    expected = evaluate_team(env, model_policy(model, env), 4, seed=7, batched=False)
    assert exported == expected
    with pytest.raises(ValueError, match=r"files for a team of n_uavs=3 UAVs; the env has n_uavs=4$"):
        ExportedTeam(tmp_path / "deploy", [f"uav_{i}" for i in range(4)])
    with pytest.raises(ValueError, match=r"not a folder of exported UAV files \(its manifest.json cannot be read"):
        ExportedTeam(tmp_path, env.possible_agents)
    (tmp_path / "deploy" / "uav_1.pt").write_bytes(b"cut short")
    with pytest.raises(ValueError, match=r"uav_1.pt: not a TorchScript file of export_uav_policies \("):
        ExportedTeam(tmp_path / "deploy", env.possible_agents)


def test_exported_file_runs_without_sb3(tmp_path):
    import subprocess
    import sys

    model = tiny_model()
    model.export_uav_policies(tmp_path)
    code = ("import sys, torch; sys.modules['stable_baselines3'] = None; "
            f"m = torch.jit.load(r'{tmp_path / 'uav_1.pt'}'); "
            "a = m(torch.full((9,), 0.5)); assert a.shape == (2,) and a.dtype == torch.int64; print(a.tolist())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert math.isfinite(sum(eval(out.stdout)))


def test_learn_leaves_the_objects_before_it_out_of_full_collections():
    """While ``learn`` runs, the objects made before it are frozen (``gc.freeze``); after it, or where the
    caller froze objects already, the collector is as the caller left it."""
    import gc

    from stable_baselines3.common.callbacks import BaseCallback

    class FreezeCount(BaseCallback):
        def _on_step(self) -> bool:
            self.count = gc.get_freeze_count()
            return True

    model = MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV), n_steps=8, batch_size=8, seed=0)
    during = FreezeCount()
    model.learn(8, callback=during)
    assert during.count > 0 and gc.get_freeze_count() == 0
    gc.freeze()
    try:
        model.learn(8, callback=during)
        assert during.count > 0 and gc.get_freeze_count() > 0  # the caller's freeze stands after learn
    finally:
        gc.unfreeze()
