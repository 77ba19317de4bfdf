"""Team evaluation: the episode loops for trained models and reference policies (docs/model.md §4).

Every score in the package comes from this module: ``enjoy.py``, the training-time evaluation, the
comparison and the evaluation protocol (:mod:`sb3_murppo.evaluation.protocol`) report the same per-episode fields
with the same names:

* ``localization_rate``: fraction of the episode's T steps with I(t) = 1;
* ``localized``: whether the episode had at least one localized step;
* ``first_localization_step``: the first step t (1..T) with I(t) = 1, None if none;
* ``localization_error``: mean trilateration error over the localized steps (m), None if none;
* ``emitter_localization_rate``: the emitters' mean of the fraction of steps each is localized (docs/model.md
  §11; with one emitter, ``localization_rate``);
* ``collisions``: blocked moves summed over the UAVs;
* ``team_reward`` and ``uav_rewards``: episode returns.

Two loops give them. :func:`run_episode` plays one episode of any policy (a reference policy, a
model, a recorded GIF) on a ParallelEnv. :func:`model_episodes` plays all episodes of a trained
model at once in the batched world (:class:`envs.world.World`, one copy per episode): one forward
pass per step for every episode, a GRU state per episode. Both give the same episodes for the same
seeds (``tests/test_evaluation.py``); :func:`evaluate_team` takes the batched loop for a model.

Sampled actions (``deterministic=False``) are drawn from a stream of uniforms per episode, seeded by
the episode's seed (:func:`sampling_uniforms`), not from torch's global generator: an episode's
draws then do not depend on which other episodes run beside it, or in which order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch as th

from envs.config import RadiationSearchConfig
from envs.contract import ACTION_NVEC, check_positive_int, check_seed
from envs.infos import StepInfos
from envs.radiation_search import RadiationSearchEnv
from envs.world import World
from sb3_murppo.common.learning.validation import check_flags

Policy = Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]
EPISODE_FIELDS = ("localization_rate", "localized", "first_localization_step", "localization_error",
                  "emitter_localization_rate", "collisions", "team_reward", "uav_rewards")
SAMPLING_STREAM = 0x5A3D
"""The first word of every sampled episode's ``SeedSequence`` (the episode's seed is the second)."""
EVALUATION_SEED = 10_000
"""Episode k of the training-time evaluation, ``train.py``'s final one and the learning probes is seeded
``EVALUATION_SEED + k``: apart from the training episodes (0..) and the protocol's (500000..)."""
MAX_EPISODE_BATCH = 256
"""Episodes stepped together by :func:`model_episodes` (copies of one batched world)."""


def sampling_uniforms(episode_seed: int, max_steps: int, n_uavs: int) -> np.ndarray:
    """The uniforms U[0, 1) an episode's sampled actions are drawn with, (T, m, 2) float32 (move, scan):
    ``numpy.random.default_rng([SAMPLING_STREAM, episode_seed])``."""
    rng = np.random.default_rng([SAMPLING_STREAM, int(episode_seed)])
    return rng.random((max_steps, n_uavs, len(ACTION_NVEC)), dtype=np.float32)


def _check_model(model, config: RadiationSearchConfig) -> None:
    if not hasattr(model.policy, "team_actions"):
        raise TypeError(f"{type(model).__name__} is not a model of this plugin: its policy has no team_actions")
    if getattr(model, "n_uavs", config.n_uavs) != config.n_uavs:
        raise ValueError(f"the model acts for n_uavs={model.n_uavs}, the env has n_uavs={config.n_uavs}: "
                         "a model has one network per UAV of its training team")


class ModelPolicy:
    """An SB3 model of this plugin as ``observations dict -> actions dict`` for one team.

    It acts as ``model.predict`` does (the policy's ``team_actions``), passes the GRU state of a
    recurrent actor from step to step (docs/model.md §9.7), and draws sampled actions from the
    episode's :func:`sampling_uniforms`. :func:`run_episode` calls :meth:`reset` at every episode's start;
    a caller that does not is reset on the first step of each episode (the env's ``time_step`` 0)."""

    def __init__(self, model, env: RadiationSearchEnv, deterministic: bool = True):
        _check_model(model, env.config)
        self.model, self.env, self.deterministic = model, env, deterministic
        self.agents = list(env.possible_agents)
        self.max_steps = env.config.max_steps
        self.state = None
        self.uniforms: np.ndarray | None = None
        self.t = 0

    def reset(self, seed: int | None = None) -> None:
        """A new episode: h_0 = 0, and the sampling stream of the episode seeded ``seed`` (default: the seed
        the env's episode was started with, ``np_random_seed``, as :func:`model_episodes` does)."""
        self.state, self.t = None, 0
        seed = self.env.np_random_seed if seed is None else seed
        self.uniforms = None if self.deterministic else sampling_uniforms(seed, self.max_steps, len(self.agents))

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        batch = np.stack([observations[agent] for agent in self.agents])  # slot order of one copy
        if (self.t > 0 and self.env.time_step == 0) or (self.uniforms is None and not self.deterministic):
            self.reset()  # an episode the caller did not announce
        uniform = None if self.deterministic else self.uniforms[min(self.t, self.max_steps - 1)]
        actions, self.state = _team_actions(self.model, batch, self.state, self.deterministic, uniform)
        self.t += 1
        return {agent: actions[i] for i, agent in enumerate(self.agents)}


def _team_actions(model, observations: np.ndarray, state, deterministic: bool, uniform: np.ndarray | None):
    """Actions (rows, 2) int64 for slot-ordered observations (rows, n), and the policy's new state."""
    policy = model.policy
    policy.set_training_mode(False)
    with th.no_grad():
        actions, state = policy.team_actions(th.as_tensor(observations, device=policy.device), state, deterministic,
                                             None if uniform is None else
                                             th.as_tensor(uniform.reshape(-1, len(ACTION_NVEC)), device=policy.device))
    return actions.cpu().numpy().astype(np.int64), state


def model_policy(model, env: RadiationSearchEnv, deterministic: bool = True) -> ModelPolicy:
    """Wrap an SB3 model of this plugin as ``observations dict -> actions dict`` for one team (:class:`ModelPolicy`)."""
    return ModelPolicy(model, env, deterministic)


def run_episode(env: RadiationSearchEnv, policy: Policy, seed: int | None = None, frames: list | None = None
                ) -> dict[str, Any]:
    """One episode of ``policy``; returns the per-episode fields of the module docstring."""
    observations, infos = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()  # a policy with memory starts every episode afresh (a model: from the env's seed)
    per_uav = dict.fromkeys(env.possible_agents, 0.0)
    collisions = 0
    if frames is not None:
        frames.append(env.render())
    while env.agents:
        observations, rewards, _, _, infos = env.step(policy(observations))
        for agent, reward in rewards.items():
            per_uav[agent] += reward
        collisions += sum(bool(infos[agent]["collided"]) for agent in env.possible_agents)
        if frames is not None:
            frames.append(env.render())
    return _episode_fields(infos[env.possible_agents[0]], collisions, per_uav)


def _episode_fields(last_info: dict[str, Any], collisions: int, per_uav: dict[str, float]) -> dict[str, Any]:
    """The per-episode fields of the module docstring from a UAV's info at the episode's last step (the
    env's ``episode_*`` infos, docs/model.md §4), its blocked moves and the UAVs' returns."""
    first = last_info["first_localized_step"]
    rates = last_info["episode_source_localization_rates"]
    return {"localization_rate": last_info["episode_localization_rate"], "localized": first is not None,
            "first_localization_step": first, "localization_error": last_info["episode_mean_error"],
            "emitter_localization_rate": rates[0] if len(rates) == 1 else float(np.mean(rates)),
            "collisions": collisions, "team_reward": float(sum(per_uav.values())), "uav_rewards": per_uav}


def model_episodes(model, config: RadiationSearchConfig, seeds: Sequence[int | None], deterministic: bool = True,
                   progress: bool = False, max_batch: int = MAX_EPISODE_BATCH) -> list[dict[str, Any]]:
    """Episodes of a trained model, all at once: episode k in copy k of a batched world seeded ``seeds[k]``.

    At each step one ``team_actions`` call acts for every UAV of every episode (rows ``copy * m + agent``,
    a GRU state per row), and one ``World.step`` moves them. Every episode lasts T steps (truncation only,
    docs/model.md §5), so the copies stay in step. Returns :func:`run_episode`'s fields per episode, equal
    to its episodes for the same seeds. ``max_batch`` bounds the copies stepped together.
    """
    _check_model(model, config)
    if isinstance(seeds, (str, bytes, dict)) or not isinstance(seeds, (Sequence, np.ndarray, range)):
        raise ValueError(f"seeds={seeds!r} is invalid: a list of episode seeds (integers >= 0, or None)")
    seeds = [check_seed(seed, f"seeds[{k}]") for k, seed in enumerate(seeds)]
    if not seeds:
        raise ValueError("seeds is empty: evaluate at least one episode")
    check_positive_int(max_batch, "max_batch")
    check_flags(deterministic=deterministic)
    m, steps = config.n_uavs, config.max_steps
    agents = [f"uav_{i}" for i in range(m)]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(seeds), desc="episodes", unit="ep")
    episodes: list[dict[str, Any]] = []
    for begin in range(0, len(seeds), max_batch):
        chunk = seeds[begin:begin + max_batch]
        n = len(chunk)
        world = World(config.replace(track_sensing_table=False), n_copies=n)  # the table is a picture aid only
        world.seed(chunk)
        world.reset()
        # each episode's sampling stream from the seed its copy was started with (a None seed: the random one
        # seeding.np_random drew, as ModelPolicy reads from the env)
        uniforms = None if deterministic else np.stack([sampling_uniforms(s, steps, m) for s in world.rng_seeds],
                                                       axis=1)
        returns = np.zeros((n, m))
        collisions = np.zeros(n, dtype=np.int64)
        state = None
        for t in range(steps):
            observations = world.observations().reshape(n * m, -1)
            actions, state = _team_actions(model, observations, state, deterministic,
                                           None if uniforms is None else uniforms[t])
            actions = actions.reshape(n, m, len(ACTION_NVEC))
            result = world.step(actions[..., 0], actions[..., 1])
            returns += result.rewards
            collisions += world.collided.sum(axis=1)
        if not result.truncated.all():  # the contract run_episode relies on too: T steps, then truncation
            raise RuntimeError(f"an episode did not end after max_steps={steps} steps")
        infos = StepInfos(world)
        episodes += [_episode_fields(infos.uav_info(copy, 0), int(collisions[copy]),
                                     dict(zip(agents, returns[copy].tolist()))) for copy in range(n)]
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()
    return episodes


def summarize_episodes(episodes: list[dict[str, Any]], agents: list[str]) -> dict[str, Any]:
    """Means over episodes; the first-localization step and the error over the episodes that localized."""
    rates = [e["localization_rate"] for e in episodes]
    errors = [e["localization_error"] for e in episodes if e["localization_error"] is not None]
    firsts = [e["first_localization_step"] for e in episodes if e["first_localization_step"] is not None]
    return {
        "n_episodes": len(episodes),
        "localization_rate": float(np.mean(rates)),
        "localization_rate_per_episode": rates,
        "episodes_localized": len(firsts),
        "localized_episode_fraction": len(firsts) / len(episodes),
        "first_localization_step": float(np.mean(firsts)) if firsts else None,
        "first_localization_step_median": float(np.median(firsts)) if firsts else None,
        "localization_error": float(np.mean(errors)) if errors else None,
        "emitter_localization_rate": float(np.mean([e["emitter_localization_rate"] for e in episodes])),
        "collisions": float(np.mean([e["collisions"] for e in episodes])),
        "team_reward": float(np.mean([e["team_reward"] for e in episodes])),
        "uav_rewards": {a: float(np.mean([e["uav_rewards"][a] for e in episodes])) for a in agents},
        "episodes": episodes,
    }


def per_emitter_note(summary: dict[str, Any], n_sources: int) -> str:
    """With several emitters, the phrase that gives a summary's rate per emitter beside its localization rate
    (docs/model.md §11: a step counts only when every emitter is localized at once, so a team that finds them
    one at a time reads 0 without it); "" with one emitter."""
    if n_sources <= 1:
        return ""
    return f"; per emitter {summary['emitter_localization_rate']:.3f} (the {n_sources} emitters' mean)"


EPISODE_CHUNK = 128
"""Episodes a model plays at once in :func:`evaluate_team` (an interrupt loses at most one chunk's)."""


def evaluate_team(env: RadiationSearchEnv, policy: Policy, n_episodes: int, seed: int | None = 0,
                  frames: list | None = None, progress: bool = False, batched: bool = True,
                  finished: list | None = None) -> dict[str, Any]:
    """Run ``n_episodes`` episodes (episode k seeded ``seed + k``) and summarize them (:func:`summarize_episodes`).

    A :class:`ModelPolicy` plays them at once (:func:`model_episodes`, in chunks of :data:`EPISODE_CHUNK`:
    an episode's result does not depend on its batch) unless ``frames`` are recorded or ``batched`` is
    False; any other policy, one after the other (:func:`run_episode`). ``finished``, a list, receives each
    episode's fields as soon as it is done, so a caller interrupted midway still has those."""
    check_positive_int(n_episodes, "n_episodes")
    seed = check_seed(seed)
    seeds = [None if seed is None else seed + k for k in range(n_episodes)]
    episodes = finished if finished is not None else []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_episodes, desc="episodes", unit="ep")
    if batched and frames is None and isinstance(policy, ModelPolicy):
        for start in range(0, n_episodes, EPISODE_CHUNK):
            chunk = seeds[start:start + EPISODE_CHUNK]
            episodes.extend(model_episodes(policy.model, env.config, chunk, policy.deterministic))
            if bar is not None:
                bar.update(len(chunk))
    else:
        for episode_seed in seeds:
            episodes.append(run_episode(env, policy, seed=episode_seed, frames=frames))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return summarize_episodes(episodes, list(env.possible_agents))
