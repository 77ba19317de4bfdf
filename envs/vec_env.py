"""Per-agent SB3 vector views of the radiation-search env, built on SuperSuit (issue 2, point 4).

``make_vec_env(n_envs, seed, num_cpus, **env_kwargs)`` turns ``n_envs`` copies of the
ParallelEnv into one SB3 ``VecEnv`` with ``n_envs × m`` slots, one per UAV per copy:

    slot = copy * m + agent index        (``venv.agent_index[slot]``, ``venv.copy_index[slot]``)

Each copy is SuperSuit's ``pettingzoo_env_to_vec_env_v1`` (one slot per agent, automatic
reset at T) and the copies are joined by SuperSuit's ``ConcatVecEnv`` (in-process) or
``ProcConcatVec`` (``num_cpus > 1``), the two classes behind ``concat_vec_envs_v1``.
:class:`RadiationSearchVecEnv` is a thin SB3 adapter in place of SuperSuit's
``SB3VecEnvWrapper``, fixing what SuperSuit 3.11 gets wrong with SB3 2.9:

1. ``seed()`` exists (SB3's ``set_random_seed`` calls it; SuperSuit's wrapper lacks it).
2. Copies get distinct seeds. ``concat_vec_envs_v1`` pickles one env into every copy, so
   unseeded copies start identical, and with ``num_cpus > 1`` process ``i`` gets
   ``seed + i`` and its copy ``j`` ``seed + i + j``, so seeds overlap. Here each copy is
   built by its own constructor and copy ``c`` is reset with seed ``SeedSequence(seed)``'s
   ``c``-th child (fresh OS entropy when unseeded): distinct, and reproducible for a seed.
   This is why we call SuperSuit's two classes rather than ``concat_vec_envs_v1`` itself.
3. Truncation at T sets ``TimeLimit.truncated`` so SB3 bootstraps the value.
4. ``dones`` are ``bool``, not ``uint8``.
5. Every slot gets its own info dict (worker processes return one shared empty dict).
6. ``get_attr("render_mode")`` works.
7. The final step's infos survive the automatic reset. SuperSuit merges the new
   episode's reset infos over them (same keys), so the last step's ``localized`` and
   ``episode_localization_rate`` would be lost; a wrapper nests reset infos under
   ``reset_info`` and the adapter moves them to ``reset_infos``.
8. With worker processes, ``reset()``'s infos come back compressed per worker; they are
   expanded to one dict per slot.

Episode returns and lengths come from SB3's ``VecMonitor``, which wraps the adapter; the
team's episode metrics are the env's ``episode_localization_rate``, ``episode_mean_error``
and ``first_localized_step`` infos on the step where ``done`` is set.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import supersuit as ss
from pettingzoo.utils import BaseParallelWrapper
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from supersuit.vector.concat_vec_env import ConcatVecEnv
from supersuit.vector.multiproc_vec import ProcConcatVec, decompress_info

from envs.radiation_search import RadiationSearchEnv


class _SeededConcatVecEnv(ConcatVecEnv):
    """SuperSuit's ConcatVecEnv, but ``reset`` takes every copy's own seed from ``options``.

    ``options["copy_seeds"]`` is the list of all copies' seeds; this chunk starts at
    ``copy_offset`` (it may be one of several worker processes).
    """

    def __init__(self, vec_env_fns, copy_offset: int = 0):
        super().__init__(vec_env_fns)
        self.copy_offset = copy_offset

    def reset(self, seed=None, options=None):
        options = dict(options or {})
        copy_seeds = options.pop("copy_seeds", None)
        observations, infos = [], []
        for j, venv in enumerate(self.vec_envs):
            copy_seed = None if copy_seeds is None else copy_seeds[self.copy_offset + j]
            obs, info = venv.reset(seed=copy_seed, options=options or None)
            observations.append(obs)
            infos.extend(info)
        return self.concat_obs(observations), infos


class _NestResetInfos(BaseParallelWrapper):
    """Puts reset infos under ``reset_info`` so SuperSuit's auto-reset cannot overwrite a final step's."""

    # Direct attributes: SuperSuit reads these every step, and PettingZoo's __getattr__ forwarding costs ~5 %.
    @property
    def agents(self):
        return self.env.agents

    @property
    def possible_agents(self):
        return self.env.possible_agents

    def reset(self, seed=None, options=None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return observations, {agent: {"reset_info": info} for agent, info in infos.items()}


class _CopyFactory:
    """Builds one SuperSuit per-agent vector env around a fresh ParallelEnv (picklable)."""

    def __init__(self, env_kwargs: dict[str, Any]):
        self.env_kwargs = env_kwargs

    def __call__(self):
        return ss.pettingzoo_env_to_vec_env_v1(_NestResetInfos(RadiationSearchEnv(**self.env_kwargs)))


class _ChunkFactory:
    """Builds the chunk of copies one worker process steps."""

    def __init__(self, env_kwargs: dict[str, Any], n_copies: int, copy_offset: int):
        self.env_kwargs, self.n_copies, self.copy_offset = env_kwargs, n_copies, copy_offset

    def __call__(self):
        return _SeededConcatVecEnv([_CopyFactory(self.env_kwargs)] * self.n_copies, self.copy_offset)


class RadiationSearchVecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``n_envs`` copies × ``m`` UAVs (see the module docstring).

    :param n_envs: number of environment copies.
    :param num_cpus: worker processes (0 or 1: all copies in this process).
    :param env_kwargs: ``scenario=`` and config fields, passed to :class:`RadiationSearchEnv`.
    """

    def __init__(self, n_envs: int = 1, num_cpus: int = 0, render_mode: str | None = None, **env_kwargs: Any):
        if not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs={n_envs!r} is invalid: an integer >= 1")
        if not isinstance(num_cpus, int) or num_cpus < 0:
            raise ValueError(f"num_cpus={num_cpus!r} is invalid: an integer >= 0")
        probe = RadiationSearchEnv(render_mode=render_mode, **env_kwargs)  # validates kwargs here, once
        self.config = probe.config
        self.n_uavs = probe.config.n_uavs
        self.n_copies = n_envs
        self.possible_agents = list(probe.possible_agents)
        self.state_space = probe.state_space
        kwargs = {"render_mode": render_mode, "config": probe.config}
        num_cpus = min(num_cpus, n_envs)
        if num_cpus <= 1:
            self.venv = _SeededConcatVecEnv([_CopyFactory(kwargs)] * n_envs)
            self._local = True
        else:
            per_cpu = math.ceil(n_envs / num_cpus)
            chunks = [_ChunkFactory(kwargs, min(per_cpu, n_envs - start), start)
                      for start in range(0, n_envs, per_cpu)]
            self.venv = ProcConcatVec(chunks, probe.observation_space(probe.possible_agents[0]),
                                      probe.action_space(probe.possible_agents[0]), n_envs * self.n_uavs,
                                      probe.metadata)
            self._local = False
        self.render_mode = render_mode
        super().__init__(n_envs * self.n_uavs, probe.observation_space(self.possible_agents[0]),
                         probe.action_space(self.possible_agents[0]))
        self.agent_index = np.tile(np.arange(self.n_uavs), n_envs)
        self.copy_index = np.repeat(np.arange(n_envs), self.n_uavs)
        self._copy_seed: int | None = None
        self._pending_seed = False
        self._was_reset = False

    # ---------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed every copy at the next ``reset()`` (SB3's ``set_random_seed`` calls this)."""
        self._copy_seed = seed
        self._pending_seed = True
        return [seed] * self.num_envs

    def copy_seeds(self, seed: int | None) -> list[int]:
        """The distinct seeds of the copies for a run seed: children of ``SeedSequence(seed)``."""
        children = np.random.SeedSequence(seed).spawn(self.n_copies)
        return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]

    def reset(self):
        options: dict[str, Any] = {}
        if self._pending_seed or not self._was_reset:
            # Seed every copy, from the given seed or from fresh entropy (never identical copies).
            options["copy_seeds"] = self.copy_seeds(self._copy_seed if self._pending_seed else None)
            self._pending_seed = False
            self._was_reset = True
        observations, infos = self.venv.reset(options=options)
        if not self._local:  # ProcConcatVec returns its workers' compressed info lists on reset
            infos = decompress_info(self.num_envs, self.venv.idx_starts, infos)
        self.reset_infos = [dict(info.get("reset_info", {})) for info in infos]
        return observations

    # ------------------------------------------------------------------- step
    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape (num_envs, 2) = ({self.num_envs}, 2) for "
                             f"{self.n_copies} copies x {self.n_uavs} UAVs, got {actions.shape}")
        if actions.dtype.kind not in "iu":
            raise TypeError(f"actions must be integers (MultiDiscrete([9, 9])), got dtype {actions.dtype}")
        self.venv.step_async(actions)

    def step_wait(self):
        observations, rewards, terminations, truncations, infos = self.venv.step_wait()
        terminations = np.asarray(terminations, dtype=bool)
        truncations = np.asarray(truncations, dtype=bool)
        dones = terminations | truncations
        infos = [dict(info) for info in infos]  # one dict per slot, never shared
        for i in np.flatnonzero(dones):
            self.reset_infos[i] = infos[i].pop("reset_info", {})
            infos[i]["TimeLimit.truncated"] = bool(truncations[i] and not terminations[i])
        return observations, np.asarray(rewards, dtype=np.float32), dones, infos

    # ------------------------------------------------------------ attributes
    def _copies(self):
        if not self._local:
            raise AttributeError("attributes of the copies are only reachable with num_cpus <= 1")
        return [markov.par_env.unwrapped for markov in self.venv.vec_envs]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":
            return [self.render_mode for _ in self._get_indices(indices)]
        copies = self._copies()
        return [getattr(copies[self.copy_index[i]], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        copies = self._copies()
        for c in sorted({int(self.copy_index[i]) for i in self._get_indices(indices)}):
            setattr(copies[c], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        copies = self._copies()
        return [getattr(copies[self.copy_index[i]], method_name)(*method_args, **method_kwargs)
                for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def render(self, mode: str | None = None):
        """Copy 0's frame (``render_mode`` is fixed at construction, as in PettingZoo)."""
        return self.venv.render()

    def get_images(self):
        return [self.venv.render()]

    def close(self) -> None:
        self.venv.close()


def make_vec_env(n_envs: int = 1, seed: int | None = None, num_cpus: int = 0, monitor: bool = True,
                 **env_kwargs: Any) -> VecEnv:
    """SB3 ``VecEnv`` with ``n_envs × m`` per-UAV slots, ``slot = copy * m + agent``.

    :param n_envs: copies of the environment.
    :param seed: run seed; copy ``c`` gets the ``c``-th child of ``SeedSequence(seed)``.
    :param num_cpus: worker processes for the copies (0 or 1: in-process).
    :param monitor: wrap in SB3's ``VecMonitor`` (episode return/length in infos).
    :param env_kwargs: ``scenario=``, ``render_mode=`` and any :class:`RadiationSearchConfig` field.
    :returns: the vector env; ``venv.agent_index``, ``venv.copy_index``, ``venv.n_uavs`` describe the slots.
    """
    venv = RadiationSearchVecEnv(n_envs=n_envs, num_cpus=num_cpus, **env_kwargs)
    if seed is not None:
        venv.seed(seed)
    return VecMonitor(venv) if monitor else venv
