"""The recurrent actor, its own policy class (``"MlpGruPolicy"`` = ``RecurrentDualBranchPolicy``, docs/model.md §9.7).

A per-UAV GRU cell between the actor's trunk and its branches: the batched cell is torch's
``GRUCell`` per UAV, the rollout stores the state each step started from, the update replays whole
sequences from it (truncated backpropagation through time), ``predict`` carries the state in SB3's
``state`` argument, and the exported TorchScript file takes and returns it.
"""

import json

import numpy as np
import pytest
import torch as th

import envs
from sb3_murppo import MURPPO, RecurrentDualBranchPolicy
from sb3_murppo.common.learning.buffers import DualBranchRolloutBuffer
from sb3_murppo.common.networks.per_uav import BatchedGRUCell
from sb3_murppo.evaluation.episodes import model_policy, run_episode
from tests.conftest import TINY_ENV
from tests.team_identity_env import make_identity_env

RECURRENT = {"memory_size": 8}


def recurrent_model(env=None, **kwargs):
    env = env if env is not None else envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    params = {"n_steps": 40, "batch_size": 40, "n_epochs": 2, "seed": 0, "sequence_length": 8,
              "policy_kwargs": dict(RECURRENT)}
    params.update(kwargs)
    return MURPPO("MlpGruPolicy", env, **params)


def test_batched_gru_cell_is_torch_gru_cell_per_uav():
    th.manual_seed(0)
    batched = BatchedGRUCell(3, 5, 4)
    x, h = th.randn(3, 7, 5), th.randn(3, 7, 4)
    out = batched(x, h)
    for agent in range(3):
        cell = th.nn.GRUCell(5, 4)
        with th.no_grad():
            cell.weight_ih.copy_(batched.weight_ih[agent].T)
            cell.weight_hh.copy_(batched.weight_hh[agent].T)
            cell.bias_ih.copy_(batched.bias_ih[agent, 0])
            cell.bias_hh.copy_(batched.bias_hh[agent, 0])
        th.testing.assert_close(out[agent], cell(x[agent], h[agent]))


def test_recurrent_actor_learns_a_cue_it_must_remember():
    """The context is shown on an episode's first step only (``memory_cue``): a feedforward actor is right
    on at most (1 + 3 · ½) / 4 = 0.625 of the steps of 4-step episodes; the recurrent one must remember it.
    Measured on the 2-core AVX-512 machine with these settings: 1.0 on each of seeds 1-12; with 4 epochs instead
    of 8, 1.0, 1.0, 0.69 and 0.60 on seeds 1-4 (a run that has not found the cue yet)."""
    env = make_identity_env(n_uavs=3, n_copies=4, seed=1, memory_cue=True, episode_length=4)
    model = MURPPO("MlpGruPolicy", env, learning_rate=3e-3, critic_learning_rate=3e-3, n_steps=32, batch_size=64,
                   n_epochs=8, exploration_decay=0.5, gamma=0.0, seed=1, sequence_length=8,
                   policy_kwargs=dict(net_arch=[32, 32], memory_size=16))
    model.learn(12_000)
    test_env = make_identity_env(n_uavs=3, n_copies=4, seed=2, memory_cue=True, episode_length=4)
    obs, state, starts, correct = test_env.reset(), None, np.ones(test_env.num_envs, dtype=bool), []
    for _ in range(40):
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        correct.append(np.mean(actions == test_env.unwrapped.targets(obs)))
        obs, _, starts, _ = test_env.step(actions)
    assert np.mean(correct) > 0.9, np.mean(correct)


def test_update_replays_the_rollout_exactly():
    """Unchanged weights: replaying the stored sequences (from the stored first states, zeroed where an episode
    starts inside a sequence) gives back the rollout's log-probabilities, so the first epoch's ratio is 1."""
    model = recurrent_model(learning_rate=0.0, critic_learning_rate=0.0, exploration_initial_eps=0.3,
                            exploration_decay=1.0)
    model.learn(model.n_steps * model.n_envs)  # one rollout of 40 steps: episodes of 20 start at t = 0 and 20
    buffer = model.rollout_buffer
    assert buffer.episode_starts[20].all() and not buffer.episode_starts[16:20].any()  # inside sequence 16-23
    rngs = [np.random.default_rng(agent) for agent in range(3)]
    replayed = 0
    for batch in buffer.get_per_agent(model.batch_size, rngs, model.sequence_length):
        with th.no_grad():
            out = model.policy.evaluate_agent_actions(batch.observations, batch.actions, batch.actor_memory,
                                                      batch.episode_starts)
        th.testing.assert_close(out["log_prob_move"], batch.old_log_prob_move, atol=1e-5, rtol=1e-5)
        th.testing.assert_close(out["log_prob_scan"], batch.old_log_prob_scan, atol=1e-5, rtol=1e-5)
        replayed += batch.observations.shape[1]
    assert replayed == model.n_steps * 2  # every sample of each UAV once


def test_sequence_minibatches_are_consecutive_steps_of_one_copy():
    from gymnasium import spaces

    steps, copies, m, length = 12, 2, 3, 4
    buffer = DualBranchRolloutBuffer(steps, spaces.Box(0, 1e3, (2,)), spaces.MultiDiscrete([9, 9]), device="cpu",
                                     n_envs=copies * m, n_uavs=m, memory_size=1)
    for t in range(steps):
        obs = np.array([[t, slot] for slot in range(copies * m)], dtype=np.float32)
        buffer.add(obs, np.zeros((copies * m, 2)), np.zeros(copies * m), np.zeros(copies * m),
                   th.zeros(copies * m), th.zeros(copies * m), log_prob_branches=np.zeros((copies * m, 2)),
                   actor_memory=obs[:, :1] * 100 + obs[:, 1:])  # state = 100 t + slot
    buffer.compute_returns_and_advantage(th.zeros(copies * m), np.zeros(copies * m))
    rngs = [np.random.default_rng(agent) for agent in range(m)]
    seen = {agent: set() for agent in range(m)}
    for batch in buffer.get_per_agent(8, rngs, sequence_length=length):
        obs = batch.observations.numpy().reshape(m, -1, length, 2)
        for agent in range(m):
            for sequence, first in zip(obs[agent], batch.actor_memory[agent, :, 0].numpy()):
                t0, slot = sequence[0]
                assert slot % m == agent and (sequence[:, 1] == slot).all()
                assert (sequence[:, 0] == t0 + np.arange(length)).all() and t0 % length == 0
                assert first == 100 * t0 + slot  # the state stored at the sequence's first step
                seen[agent].add((t0, slot))
    assert all(len(s) == copies * steps // length for s in seen.values())


def test_update_backpropagates_through_the_sequence():
    model = recurrent_model()
    policy = model.policy
    obs = th.rand(3, 2 * 8, 9, requires_grad=True)
    latent = policy.sequence_latent(obs, th.zeros(3, 2, 8), th.zeros(3, 16, dtype=th.bool))
    latent.reshape(3, 2, 8, -1)[:, :, -1].sum().backward()  # only each sequence's last step
    gradient = obs.grad.reshape(3, 2, 8, 9).abs().sum(dim=(0, 1, 3))
    assert (gradient[:-1] > 0).all(), gradient  # every earlier step of the sequence gets a gradient


def test_predict_carries_the_state_and_episode_start_resets_it():
    model = recurrent_model()
    model.learn(240)
    obs = model.env.reset()
    first, state = model.predict(obs, deterministic=True)
    assert state.shape == (6, 8) and np.abs(state).sum() > 0
    again, _ = model.predict(obs, state=np.zeros_like(state), deterministic=True)
    np.testing.assert_array_equal(first, again)
    _, restarted = model.predict(obs, state=state, episode_start=np.ones(6, dtype=bool), deterministic=True)
    np.testing.assert_allclose(restarted, state, atol=1e-6)  # zeroed first, then the same step as from None
    _, moved_on = model.predict(obs, state=state, deterministic=True)
    assert not np.allclose(moved_on, state)
    with pytest.raises(ValueError, match="state"):
        model.predict(obs, state=np.zeros((6, 3)))
    with pytest.raises(ValueError, match="recurrent policy acts with predict"):
        model.policy(th.as_tensor(obs))


def test_evaluation_starts_every_episode_afresh():
    model = recurrent_model()
    model.learn(240)
    env = envs.RadiationSearchEnv(**TINY_ENV)
    policy = model_policy(model, env)
    first = run_episode(env, policy, seed=3)
    run_episode(env, policy, seed=4)
    assert run_episode(env, policy, seed=3) == first


def test_save_load_and_export_carry_the_memory(tmp_path):
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV, scan_memory=0.9)
    model = recurrent_model(venv, policy_kwargs={**RECURRENT, "relative_scan": True, "relative_move": True})
    model.learn(240)
    model.save(tmp_path / "model.zip")
    loaded = MURPPO.load(tmp_path / "model.zip", env=venv)
    assert type(loaded.policy) is RecurrentDualBranchPolicy
    assert loaded.policy.memory_size == 8 and loaded.sequence_length == 8
    paths = loaded.export_uav_policies(tmp_path / "export")
    modules = [th.jit.load(str(p)) for p in paths]
    manifest = json.loads((tmp_path / "export" / "manifest.json").read_text())
    assert manifest["recurrent_actor"] is True and manifest["memory_size"] == 8
    obs, state, memories = venv.reset(), None, [modules[slot % 3].initial_memory() for slot in range(6)]
    rng = np.random.default_rng(0)
    for _ in range(25):  # past the 20-step episode end: the state restarts with it
        expected, state = model.predict(obs, state=state, deterministic=True)
        for slot in range(venv.num_envs):
            module = modules[slot % 3]
            actions, memories[slot] = module(th.as_tensor(obs[slot]), memories[slot])
            np.testing.assert_array_equal(actions.numpy(), expected[slot])
            np.testing.assert_allclose(memories[slot].numpy(), state[slot], atol=1e-5)
        obs, _, dones, _ = venv.step(rng.integers(0, 9, size=(6, 2)))
        for slot in np.flatnonzero(dones):
            memories[slot] = modules[slot % 3].initial_memory()
        state[dones] = 0.0
    with pytest.raises(th.jit.Error, match=r"bounds, \[0, 1\]"):  # what predict refuses, the file refuses
        modules[0](th.full((obs.shape[1],), 2.0), modules[0].initial_memory())


@pytest.mark.parametrize("kwargs, field", [
    ({"sequence_length": 7}, "sequence_length"),  # does not divide n_steps = 40
    ({"sequence_length": 0}, "sequence_length"),
    ({"policy_kwargs": {"memory_size": 0}}, "memory_size"),
    ({"warm_start": {"teacher": "sweep", "episodes": 2}}, "warm_start"),
])
def test_bad_recurrent_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        recurrent_model(**kwargs)


def test_the_feedforward_policy_points_to_the_recurrent_one():
    with pytest.raises(ValueError, match="policy='MlpGruPolicy'") as error:
        MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV),
               policy_kwargs={"recurrent_actor": True})
    assert "\n" not in str(error.value)


def test_a_file_of_the_former_recurrent_option_loads_as_the_recurrent_policy(tmp_path):
    """sb3-murppo <= 0.1.0 saved a recurrent actor as DualBranchPolicy with policy_kwargs recurrent_actor=True:
    such a file (rewritten here from a current one) loads as RecurrentDualBranchPolicy, with the same actions."""
    import zipfile

    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    model = recurrent_model(venv)
    model.learn(240)
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as source:
        entries = {name: source.read(name) for name in source.namelist()}
    data = json.loads(entries["data"])
    data["policy_class"] = {key: value.replace("RecurrentDualBranchPolicy.", "DualBranchPolicy.")
                            if isinstance(value, str) else value for key, value in data["policy_class"].items()}
    data["policy_kwargs"] = {"recurrent_actor": True, **data["policy_kwargs"]}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "former.zip", "w") as target:
        for name, content in entries.items():
            target.writestr(name, content)
    loaded = MURPPO.load(tmp_path / "former.zip", env=venv)
    assert type(loaded.policy) is RecurrentDualBranchPolicy and loaded.policy.memory_size == 8
    obs = venv.reset()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
