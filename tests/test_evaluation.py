"""The two evaluation loops (docs/model.md §4): the batched one equals the per-episode one.

``model_episodes`` plays every episode of a model at once in the batched world; ``run_episode``
plays one episode on a ParallelEnv. For the same episode seeds they give the same episodes, greedy
and sampled, for every policy family and on the noisy preset; the greedy actions are ``predict``'s.
"""

from __future__ import annotations

import numpy as np
import pytest

import envs
from sb3_murppo import MAPPO, MURPPO
from sb3_murppo.evaluation.episodes import evaluate_team, model_episodes, model_policy, run_episode
from tests.conftest import TINY_ENV

SEEDS = [500_000 + k for k in range(6)]


def _model(kind: str, scenario: str = "easy", n_uavs: int = 3):
    env_kwargs = {**TINY_ENV, "scenario": scenario, "n_uavs": n_uavs}
    vec_env = envs.make_vec_env(n_envs=2, seed=0, **env_kwargs)
    if kind == "mappo":
        model = MAPPO("MlpPolicy", vec_env, n_steps=20, batch_size=40, n_epochs=1, seed=0)
    else:
        policy_kwargs = {"memory_size": 8} if kind == "recurrent" else {}
        extra = {"sequence_length": 10} if kind == "recurrent" else {}
        policy = "MlpGruPolicy" if kind == "recurrent" else "MlpPolicy"
        model = MURPPO(policy, vec_env, n_steps=20, batch_size=40, n_epochs=1, seed=0, policy_kwargs=policy_kwargs,
                       **extra)
    model.learn(240)  # a few updates: logits away from the near-uniform initial ones
    return model, envs.RadiationSearchEnv(**env_kwargs)


@pytest.fixture(scope="module", params=["murppo", "recurrent", "mappo"])
def trained(request):
    return _model(request.param)


@pytest.mark.parametrize("deterministic", [True, False], ids=["greedy", "sampled"])
def test_batched_episodes_equal_the_per_episode_loop(trained, deterministic):
    model, env = trained
    loop = [run_episode(env, model_policy(model, env, deterministic), seed=seed) for seed in SEEDS]
    batched = model_episodes(model, env.config, SEEDS, deterministic)
    assert batched == loop
    assert len({e["team_reward"] for e in loop}) > 1  # distinct episodes, not one repeated


@pytest.mark.parametrize("scenario", ["hard"])
def test_batched_episodes_equal_the_loop_on_a_noisy_moving_source(scenario):
    model, env = _model("murppo", scenario=scenario, n_uavs=4)
    for deterministic in (True, False):
        loop = [run_episode(env, model_policy(model, env, deterministic), seed=seed) for seed in SEEDS[:4]]
        assert model_episodes(model, env.config, SEEDS[:4], deterministic) == loop


def test_greedy_actions_are_predicts(trained):
    """The evaluation acts through the policies' team_actions; greedy, that is SB3's predict, step by step."""
    model, env = trained
    observations, _ = env.reset(seed=SEEDS[0])
    policy, state = model_policy(model, env, deterministic=True), None
    policy.reset(SEEDS[0])
    while env.agents:
        batch = np.stack([observations[a] for a in env.possible_agents])
        expected, state = model.predict(batch, state=state, deterministic=True)
        actions = policy(observations)
        np.testing.assert_array_equal(np.stack([actions[a] for a in env.possible_agents]), expected)
        observations, *_ = env.step(actions)


def test_an_episode_does_not_depend_on_the_episodes_beside_it(trained):
    model, env = trained
    alone = model_episodes(model, env.config, SEEDS[3:4], deterministic=False)
    together = model_episodes(model, env.config, SEEDS, deterministic=False, max_batch=4)
    reversed_order = model_episodes(model, env.config, SEEDS[::-1], deterministic=False)
    assert together[3] == alone[0]
    assert reversed_order[::-1] == together
    assert model_episodes(model, env.config, SEEDS[3:4], deterministic=False) == alone  # repeatable


def test_evaluate_team_batched_and_looped_summaries_agree(trained):
    model, env = trained
    policy = model_policy(model, env, deterministic=True)
    assert evaluate_team(env, policy, 4, seed=7) == evaluate_team(env, policy, 4, seed=7, batched=False)


def test_a_model_of_another_team_size_is_refused():
    model, _ = _model("murppo")
    other = envs.RadiationSearchEnv(**{**TINY_ENV, "n_uavs": 4})
    with pytest.raises(ValueError, match="n_uavs=3"):
        model_episodes(model, other.config, SEEDS)
    with pytest.raises(ValueError, match="n_uavs=3"):
        model_policy(model, other)
    with pytest.raises(ValueError, match="seeds is empty"):
        model_episodes(model, envs.RadiationSearchEnv(**TINY_ENV).config, [])


def test_a_caller_that_never_resets_the_policy_gets_the_seeded_episodes(trained):
    """A hand-written loop (no ``policy.reset``) starts each episode's state and sampling stream afresh."""
    model, env = trained
    policy = model_policy(model, env, deterministic=False)
    expected = model_episodes(model, env.config, SEEDS[:3], deterministic=False)
    for seed, episode in zip(SEEDS[:3], expected):
        observations, _ = env.reset(seed=seed)
        team_reward = 0.0
        while env.agents:
            observations, rewards, _, _, infos = env.step(policy(observations))
            team_reward += sum(rewards.values())
        assert infos["uav_0"]["episode_localization_rate"] == episode["localization_rate"]
        assert team_reward == pytest.approx(episode["team_reward"], abs=1e-9)


def test_an_interrupted_enjoy_keeps_the_episodes_that_finished(tmp_path, monkeypatch, capsys):
    """Ctrl-C after 3 of 50 episodes: the JSON holds those 3, marked interrupted, and enjoy exits 130."""
    import json

    from sb3_murppo.evaluation import episodes as episode_loops
    from sb3_murppo.scripts import enjoy

    played = []
    real_run_episode = episode_loops.run_episode

    def run_then_interrupt(*args, **kwargs):
        if len(played) == 3:
            raise KeyboardInterrupt
        played.append(real_run_episode(*args, **kwargs))
        return played[-1]

    monkeypatch.setattr(episode_loops, "run_episode", run_then_interrupt)
    out = tmp_path / "sweep.json"
    assert enjoy.main(["--algo", "sweep", "--n-episodes", "50", "--no-render", "--scenario", "easy",
                       "--json", str(out)]) == 130
    summary = json.loads(out.read_text())
    assert summary["interrupted"] is True and summary["episodes_asked"] == 50 and summary["n_episodes"] == 3
    assert summary["episodes"] == played
    assert "the 3 of 50 episodes that finished" in capsys.readouterr().err


def test_a_model_evaluated_in_chunks_scores_as_in_one_batch(monkeypatch):
    """evaluate_team plays a model's episodes in chunks; an episode's result does not depend on its chunk."""
    from sb3_murppo.evaluation import episodes as episode_loops

    model, env = _model("murppo")
    policy = model_policy(model, env, deterministic=False)
    whole = evaluate_team(env, policy, 6, seed=40)
    monkeypatch.setattr(episode_loops, "EPISODE_CHUNK", 4)
    chunked = evaluate_team(env, policy, 6, seed=40)
    assert chunked["episodes"] == whole["episodes"] and len(whole["episodes"]) == 6
