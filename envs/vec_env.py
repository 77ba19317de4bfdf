"""Per-agent SB3 vector views of the radiation-search env: the batched world, and SuperSuit as the reference.

``make_vec_env(n_envs, seed, backend=..., **env_kwargs)`` gives one SB3 ``VecEnv`` over ``n_envs``
copies of the city with ``n_envs × m`` slots, one per UAV per copy:

    slot = copy * m + agent index        (``venv.agent_index[slot]``, ``venv.copy_index[slot]``)

Two backends give the same slots, spaces, infos and episodes for the same seed (``tests/test_vec_env.py``
checks observations, rewards, dones and infos equal on every preset):

* ``backend="batched"`` (the default), :class:`BatchedVecEnv`: every copy lives in one
  ``envs.world.World`` and one step of the vector env is one ``World.step`` over all copies (arrays, no
  loop over copies; docs/architecture.md).
* ``backend="supersuit"``, :class:`RadiationSearchVecEnv`: the design's reference adapter, independent
  per-agent Gymnasium views of N ParallelEnvs through SuperSuit, optionally in worker processes.

Both seed copy ``c`` with the ``c``-th child of ``SeedSequence(seed)`` (fresh OS entropy when unseeded),
set ``TimeLimit.truncated`` and ``terminal_observation`` at T and keep the final step's infos (the new
episode's reset infos go to ``reset_infos``).

The SuperSuit backend: each copy is SuperSuit's ``pettingzoo_env_to_vec_env_v1`` (one slot per agent, automatic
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

Episode returns and lengths come from SB3's ``VecMonitor`` (:class:`SlotVecMonitor`, which visits only
the slots that ended), wrapping either backend; the
team's episode metrics are the env's ``episode_localization_rate``, ``episode_mean_error``
and ``first_localized_step`` infos on the step where ``done`` is set.
"""

from __future__ import annotations

import math
import time
from typing import Any

import gymnasium
import numpy as np
import supersuit as ss
from pettingzoo.utils import BaseParallelWrapper
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor
from supersuit.vector.concat_vec_env import ConcatVecEnv
from supersuit.vector.multiproc_vec import ProcConcatVec, decompress_info

from envs import BACKENDS
from envs.arrays import to_numpy, world_namespace
from envs.contract import action_nvec, check_env_kwargs, check_positive_int, check_seed
from envs.infos import SlotInfo, SlotInfos, StepInfos
from envs.radiation_search import NO_RENDER_MODE, RadiationSearchEnv, WorldCopyView
from envs.world import World


def copy_seeds(seed: int | None, n_copies: int) -> list[int]:
    """The distinct seeds of the copies for a run seed: children of ``SeedSequence(seed)`` (both backends)."""
    children = np.random.SeedSequence(seed).spawn(n_copies)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


def check_actions(actions: np.ndarray, num_envs: int, n_copies: int, n_uavs: int) -> np.ndarray:
    """The (num_envs, 2) integer actions of a step, or an error naming what is wrong (both backends)."""
    actions = np.asarray(actions)
    if actions.shape != (num_envs, 2):
        raise ValueError(f"actions must have shape (num_envs, 2) = ({num_envs}, 2) for "
                         f"{n_copies} copies x {n_uavs} UAVs, got {actions.shape}")
    if actions.dtype.kind not in "iu":
        raise TypeError(f"actions must be integers (MultiDiscrete([9, 9])), got dtype {actions.dtype}")
    return actions


class _SlotLayout:
    """What both backends share: the ``slot = copy * m + agent`` indices and the seeding of the copies."""

    n_copies: int
    n_uavs: int
    num_envs: int

    def _probe(self, n_envs: int, render_mode: str | None, env_kwargs: dict[str, Any]) -> RadiationSearchEnv:
        """One env built from the arguments (which validates them, once) and the team's attributes read off it."""
        n_envs = check_positive_int(n_envs, "n_envs")
        probe = RadiationSearchEnv(render_mode=render_mode, **env_kwargs)
        self.config = probe.config
        self.n_uavs = probe.config.n_uavs
        self.n_copies = n_envs
        self.possible_agents = list(probe.possible_agents)
        self.state_space = probe.state_space
        return probe

    def _init_slots(self) -> None:
        self.agent_index = np.tile(np.arange(self.n_uavs), self.n_copies)
        self.copy_index = np.repeat(np.arange(self.n_copies), self.n_uavs)
        self._copy_seed: int | None = None
        self._pending_seed = False
        self._was_reset = False

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed every copy at the next ``reset()`` (SB3's ``set_random_seed`` calls this)."""
        self._copy_seed = seed
        self._pending_seed = True
        return [seed] * self.num_envs

    def copy_seeds(self, seed: int | None) -> list[int]:
        """The distinct seeds of the copies for a run seed (:func:`copy_seeds`)."""
        return copy_seeds(seed, self.n_copies)

    def _next_copy_seeds(self) -> list[int] | None:
        """The copies' seeds for this reset: at the first reset (fresh entropy when unseeded) and after
        ``seed()``; None otherwise (the copies' generators go on)."""
        if not (self._pending_seed or not self._was_reset):
            return None
        seeds = self.copy_seeds(self._copy_seed if self._pending_seed else None)
        self._pending_seed = False
        self._was_reset = True
        return seeds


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


class RadiationSearchVecEnv(_SlotLayout, VecEnv):
    """SB3 ``VecEnv`` over ``n_envs`` copies × ``m`` UAVs (see the module docstring).

    :param n_envs: number of environment copies.
    :param num_cpus: worker processes (0 or 1: all copies in this process).
    :param env_kwargs: ``scenario=`` and config fields, passed to :class:`RadiationSearchEnv`.
    """

    def __init__(self, n_envs: int = 1, num_cpus: int = 0, render_mode: str | None = None, **env_kwargs: Any):
        if not isinstance(num_cpus, int) or num_cpus < 0:
            raise ValueError(f"num_cpus={num_cpus!r} is invalid: an integer >= 0")
        probe = self._probe(n_envs, render_mode, env_kwargs)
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
        self._init_slots()

    def reset(self):
        options: dict[str, Any] = {}
        seeds = self._next_copy_seeds()  # from the given seed or fresh entropy: never identical copies
        if seeds is not None:
            options["copy_seeds"] = seeds
        observations, infos = self.venv.reset(options=options)
        if not self._local:  # ProcConcatVec returns its workers' compressed info lists on reset
            infos = decompress_info(self.num_envs, self.venv.idx_starts, infos)
        self.reset_infos = [dict(info.get("reset_info", {})) for info in infos]
        return observations

    # ------------------------------------------------------------------- step
    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(check_actions(actions, self.num_envs, self.n_copies, self.n_uavs))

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


class _CopyView(WorldCopyView):
    """Read-only attributes of one copy of a :class:`BatchedVecEnv`'s world, for ``get_attr`` and rendering:
    the ParallelEnv's names (``uav_positions``, ``source_position``, ``sensing_table``, ...)."""

    def __init__(self, venv: BatchedVecEnv, copy: int):
        self._init_view(venv.world, copy)
        self._venv = venv
        self.config = venv.world.config
        self.possible_agents = venv.possible_agents
        self.agents = venv.possible_agents
        self.agent_name_mapping = {name: i for i, name in enumerate(venv.possible_agents)}
        self.metadata = RadiationSearchEnv.metadata
        self.render_mode = venv.render_mode

    @property
    def trajectories(self) -> list[list[tuple[float, float]]]:
        return self._venv.trajectories(self._copy)

    def render(self):
        """This copy's frame, as its ParallelEnv's ``render()`` gives it (``env_method("render")``)."""
        return self._venv.render_copy(self._copy)


class BatchedVecEnv(_SlotLayout, VecEnv):
    """SB3 ``VecEnv`` over ``n_envs`` copies × ``m`` UAVs on one batched :class:`envs.world.World`.

    One ``step`` is one ``World.step`` for every copy. The slots, spaces, seeding, infos and automatic
    reset at T are those of the SuperSuit backend (module docstring); infos are :class:`envs.infos.SlotInfo`
    dicts that read themselves on first use, in a list that makes them on first use
    (:class:`envs.infos.SlotInfos`), and :attr:`world` holds the state as arrays.

    :param n_envs: number of environment copies.
    :param render_mode: ``None`` or ``"rgb_array"``: ``render()`` draws copy 0.
    :param world_device: ``None``: the world's state is numpy arrays; a torch device (``"cuda"``, ``"cpu"``):
        torch tensors there (``envs.arrays``). The vec env hands SB3 numpy arrays either way.
    :param env_kwargs: ``scenario=``, ``config=`` and config fields, as for :class:`RadiationSearchEnv`.
    """

    def __init__(self, n_envs: int = 1, render_mode: str | None = None, world_device: str | None = None,
                 **env_kwargs: Any):
        world_namespace(world_device, field="world_device")
        if world_device is not None and render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is invalid with world_device={world_device!r}: the "
                             "renderer draws the numpy world; allowed is render_mode=None")
        probe = self._probe(n_envs, render_mode, env_kwargs)
        self.render_mode = render_mode
        self.world = World(probe.config, n_envs, device=world_device)
        super().__init__(n_envs * self.n_uavs, probe.observation_space(self.possible_agents[0]),
                         probe.action_space(self.possible_agents[0]))
        self._high = np.array(action_nvec(probe.config.n_sectors))
        self._same_high = int(self._high[0]) if len(set(self._high.tolist())) == 1 else 0
        """The actions' common high where the move and scan branches have as many actions, else 0."""
        self._init_slots()
        self._actions: np.ndarray | None = None
        # per copy, per UAV: the cells it flew through, kept only with a render mode (the renderer draws them)
        self._trajectories: list[list[list[tuple[float, float]]]] | None = [] if render_mode is not None else None
        self._renderers: dict = {}  # copy → its renderer: render() draws copy 0, env_method("render") any copy

    def _slot_infos(self, copies: np.ndarray | None = None) -> SlotInfos:
        """One self-filling info dict per slot of ``copies`` (default: all), copy-major."""
        return StepInfos(self.world, copies).slot_infos()

    def reset(self):
        seeds = self._next_copy_seeds()  # from the given seed or fresh entropy: never identical copies
        if seeds is not None:
            self.world.seed(seeds)
        self.world.reset()
        self._restart_trajectories()
        self.reset_infos = self._slot_infos()
        return to_numpy(self.world.observations()).reshape(self.num_envs, -1)

    # ------------------------------------------------------------------- step
    def step_async(self, actions: np.ndarray) -> None:
        actions = check_actions(actions, self.num_envs, self.n_copies, self.n_uavs)
        # read as unsigned integers of the same size a negative action is larger than any high, so one maximum
        # tests both bounds: over the whole array when the two columns share their high, else one per column
        # (a test over the (slots, 2) array against both highs at once loops over pairs)
        unsigned = actions.view(actions.dtype.str.replace("i", "u"))
        in_range = (unsigned.max() < self._same_high if self._same_high
                    else all(unsigned[:, k].max() < high for k, high in enumerate(self._high.tolist())))
        bad = [] if in_range else np.flatnonzero(((actions < 0) | (actions >= self._high)).any(axis=1))
        if len(bad):
            slot = int(bad[0])
            move, scan = (int(a) for a in actions[slot])
            raise ValueError(f"action of slot {slot} (copy {self.copy_index[slot]}, uav_{self.agent_index[slot]}) = "
                             f"({move}, {scan}) is out of range: move in 0..{self._high[0] - 1}, "
                             f"scan in 0..{self._high[1] - 1}")
        self._actions = actions.reshape(self.n_copies, self.n_uavs, 2)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions)")
        actions, self._actions = self._actions, None
        result = self.world.step(actions[..., 0], actions[..., 1])
        self._extend_trajectories()
        observations = to_numpy(self.world.observations()).reshape(self.num_envs, -1)
        infos = self._slot_infos()
        truncated = to_numpy(result.truncated)
        dones = truncated.repeat(self.n_uavs)
        if truncated.any():  # (one step in T)
            finished = truncated.nonzero()[0]
            # SB3's keys of an ended slot (not env keys: a SlotInfo stores them as a dict does, read or not)
            ended = zip(infos, observations) if len(finished) == self.n_copies else (
                (infos[slot], observations[slot]) for slot in np.flatnonzero(dones).tolist())
            for info, terminal_observation in ended:
                dict.__setitem__(info, "terminal_observation", terminal_observation)
                dict.__setitem__(info, "TimeLimit.truncated", True)
            self.world.reset(finished)
            self._restart_trajectories(finished)
            observations = to_numpy(self.world.observations()).reshape(self.num_envs, -1)
            reset_infos = self._slot_infos(finished)
            if len(finished) == self.n_copies:  # every copy restarted (as copies reset together do, T steps apart)
                self.reset_infos = reset_infos
            else:
                m = self.n_uavs
                for row, copy in enumerate(finished.tolist()):
                    self.reset_infos[copy * m:(copy + 1) * m] = reset_infos[row * m:(row + 1) * m]
        return observations, to_numpy(result.rewards).reshape(-1).astype(np.float32), dones, infos

    # ------------------------------------------------------------ attributes
    def _restart_trajectories(self, copies: np.ndarray | None = None) -> None:
        """The trajectories of ``copies`` (None: all) from their start cells, with a render mode."""
        if self._trajectories is None:
            return
        x, y = to_numpy(self.world.x).tolist(), to_numpy(self.world.y).tolist()
        if copies is None or len(self._trajectories) != self.n_copies:
            copies = range(self.n_copies)
            self._trajectories = [[] for _ in copies]
        for copy in copies:
            self._trajectories[copy] = [[point] for point in zip(x[copy], y[copy])]

    def _extend_trajectories(self) -> None:
        if self._trajectories is not None:
            x, y = to_numpy(self.world.x).tolist(), to_numpy(self.world.y).tolist()
            for copy_trajectories, copy_x, copy_y in zip(self._trajectories, x, y):
                for trajectory, point in zip(copy_trajectories, zip(copy_x, copy_y)):
                    trajectory.append(point)

    def trajectories(self, copy: int) -> list[list[tuple[float, float]]]:
        """Copy ``copy``'s trajectories, per UAV (kept with a render mode, for the renderer)."""
        if self._trajectories is None:
            raise AttributeError(f"trajectories of copy {copy} are not kept: the batched backend keeps them only "
                                 "with a render_mode (make_vec_env(..., render_mode='rgb_array'))")
        return self._trajectories[copy]

    def copy_view(self, copy: int) -> _CopyView:
        """Read-only ParallelEnv-style attributes of copy ``copy`` (``uav_positions``, ``source_position``, ...)."""
        if not 0 <= copy < self.n_copies:
            raise IndexError(f"copy={copy} is invalid: 0 <= copy < {self.n_copies}")
        return _CopyView(self, copy)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":
            return [self.render_mode for _ in self._get_indices(indices)]
        return [getattr(self.copy_view(int(self.copy_index[i])), attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"the batched backend's copies are one world, set_attr({attr_name!r}) cannot change "
                             "one of them: make the env with the value (make_vec_env(..., field=value))")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self.copy_view(int(self.copy_index[i])), method_name)(*method_args, **method_kwargs)
                for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _copy_renderer(self, copy: int):
        """The renderer of copy ``copy``, made on its first frame (there is one only with a render mode)."""
        renderer = self._renderers.get(copy)
        if renderer is None:
            from envs.rendering import Renderer

            renderer = self._renderers[copy] = Renderer(self.copy_view(copy), interactive=self.render_mode == "human")
        return renderer

    def render(self, mode: str | None = None):
        """Copy 0's frame (``render_mode`` is fixed at construction, as in PettingZoo)."""
        if self.render_mode is None:
            return None
        return self._copy_renderer(0).draw()

    def render_copy(self, copy: int):
        """Copy ``copy``'s frame as its ParallelEnv's ``render()`` gives it: an (H, W, 3) array with
        ``render_mode="rgb_array"``, None with ``"human"`` (drawn in a window), and None with gymnasium's
        warning without a render mode, as each env of the SuperSuit backend does."""
        if self.render_mode is None:
            gymnasium.logger.warn(NO_RENDER_MODE)
            return None
        frame = self._copy_renderer(copy).draw()
        return frame if self.render_mode == "rgb_array" else None

    def get_images(self):
        return [self.render()]

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers = {}


class _StackBatchedVecEnv(BatchedVecEnv):
    """The batched world of a seed stack: world copy ``c·S + s`` is copy ``c`` of seed ``seeds[s]``'s run."""

    def __init__(self, seeds: list[int], n_envs: int, **env_kwargs: Any):
        self.run_seeds = seeds
        self.run_copies = n_envs
        super().__init__(n_envs=len(seeds) * n_envs, **env_kwargs)

    def copy_seeds(self, seed: int | None) -> list[int]:
        """The stack's own seeds, whatever ``seed`` says: copy c of every run seeded as in its lone run."""
        per_run = [copy_seeds(run_seed, self.run_copies) for run_seed in self.run_seeds]
        return [per_run[run][copy] for copy in range(self.run_copies) for run in range(len(self.run_seeds))]


class StackedSeedsVecEnv(VecEnvWrapper):
    """S runs of ``n_envs`` copies each, in one batched world, seen as one team of S·m UAVs per stacked copy.

    Stacked copy ``c`` holds copy ``c`` of every run: world copy ``c·S + s`` is seeded as copy ``c`` of
    ``make_vec_env(n_envs, seed=seeds[s])``, so its episodes are that lone run's. Its slots keep the world's
    order, which is the layout ``slot = copy * n_uavs + agent`` with ``n_uavs = S·m`` and agent ``s·m + a``
    for UAV ``a`` of run ``s``: a per-UAV policy of S·m networks trains the S runs side by side
    (:mod:`sb3_murppo.common.learning.stacked_seeds`). Every episode lasts T steps, so the runs stay in
    step. ``seed()`` keeps the stack's seeds.

    :param seeds: the runs' seeds, distinct integers.
    :param n_envs: copies per run.
    :param monitor: SB3's ``VecMonitor`` inside (episode return/length in infos).
    :param env_kwargs: as for :func:`make_vec_env`.
    """

    def __init__(self, seeds: list[int], n_envs: int = 1, monitor: bool = True, **env_kwargs: Any):
        seeds = list(seeds)
        if not seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) for s in seeds):
            raise ValueError(f"seeds={seeds!r} is invalid: one or more integers")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds={seeds!r} is invalid: the seeds must be distinct (each is one run)")
        self.seeds = [int(s) for s in seeds]
        n_envs = check_positive_int(n_envs, "n_envs")  # copies per run, before the stack multiplies them
        world = _StackBatchedVecEnv(self.seeds, n_envs, **env_kwargs)
        super().__init__(SlotVecMonitor(world) if monitor else world)
        self.stack_size = len(seeds)
        self.team_size = world.n_uavs
        self.config = world.config
        self.n_uavs = self.stack_size * self.team_size
        self.n_copies = n_envs
        self.agent_index = np.tile(np.arange(self.n_uavs), n_envs)
        self.copy_index = np.repeat(np.arange(n_envs), self.n_uavs)
        self.run_index = self.agent_index // self.team_size
        """Which run (index into ``seeds``) each slot belongs to."""
        self.run_rows = [slice(run * self.team_size, (run + 1) * self.team_size) for run in range(self.stack_size)]
        """Each run's agents s·m .. s·m + m − 1 of the stacked team (the leading rows of per-UAV tensors)."""

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()


class SlotVecMonitor(VecMonitor):
    """SB3's ``VecMonitor`` whose step visits only the slots whose episode ended.

    SB3's loop reads ``dones[i]`` for every slot in Python at every step: about 50 µs a step at 768 slots,
    a tenth of the batched world's step there. Here the ended slots come from one ``np.flatnonzero``, and
    each gets the record SB3's loop gives it (the same ``episode`` dict, counters and monitor file rows; the
    wall time ``t`` is read once per step, where SB3 reads the clock again for every ended slot).
    SB3 copies each ended slot's info into a new list. The batched backend's list of infos
    (:class:`envs.infos.SlotInfos`) is already that step's own new list, which nothing else holds: its
    ended slots take their records in place, and a step where no episode ended leaves it unfilled. Other
    backends' infos are copied as SB3 copies them (a batched slot's info not read yet is copied unread,
    :meth:`envs.infos.SlotInfo.unread_copy`), so an episode end of many copies builds no dict nobody reads.
    """

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.episode_returns += rewards
        self.episode_lengths += 1
        ended = dones.nonzero()[0]  # (np.flatnonzero of the 1-D dones, without its two Python calls)
        if not len(ended):  # SB3 returns a new list; a batched step's own new list is kept unfilled (SlotInfos)
            return obs, rewards, dones, infos if isinstance(infos, SlotInfos) else list(infos)
        # SB3 copies each ended slot's info into a new list, so that the env's own list stays as it was. The
        # batched backend's list is this step's own new list, held by no one else (its infos are not kept):
        # its dicts take the records in place, as the copies would
        in_place = isinstance(infos, SlotInfos)
        new_infos = list(infos)
        # SB3's records: the return and length as the numpy scalars it reads, the wall time once per step
        returns, lengths = list(self.episode_returns[ended]), list(self.episode_lengths[ended])
        self.episode_returns[ended] = 0
        self.episode_lengths[ended] = 0
        elapsed = round(time.time() - self.t_start, 6)
        for i, episode_return, episode_length in zip(ended.tolist(), returns, lengths):
            info = new_infos[i]
            if not in_place:
                info = info.unread_copy() if type(info) is SlotInfo else info.copy()
            episode_info = {"r": episode_return, "l": episode_length, "t": elapsed}
            for key in self.info_keywords:
                episode_info[key] = info[key]
            dict.__setitem__(info, "episode", episode_info)  # not an env key: stored as a dict does, read or not
            if self.results_writer:
                self.results_writer.write_row(episode_info)
            if not in_place:
                new_infos[i] = info
        self.episode_count += len(returns)
        return obs, rewards, dones, new_infos


def check_world_device(world_device: str | None, backend: str) -> None:
    """``world_device`` is None, or a torch device this machine has with ``backend="batched"`` (the SuperSuit
    backend steps one numpy env per copy); else a one-line error naming the field."""
    if world_device is None:
        return
    if backend != "batched":
        raise ValueError(f"world_device={world_device!r} is invalid with backend={backend!r} (one numpy env per "
                         "copy): allowed is None, or backend='batched'")
    world_namespace(world_device, field="world_device")


def make_vec_env(n_envs: int = 1, seed: int | None = None, num_cpus: int = 0, monitor: bool = True,
                 backend: str = "batched", world_device: str | None = None, env_kwargs: dict[str, Any] | None = None,
                 **config_fields: Any) -> VecEnv:
    """SB3 ``VecEnv`` with ``n_envs × m`` per-UAV slots, ``slot = copy * m + agent``.

    :param n_envs: copies of the environment.
    :param seed: run seed; copy ``c`` gets the ``c``-th child of ``SeedSequence(seed)``.
    :param num_cpus: worker processes for the copies of the ``supersuit`` backend (0 or 1: in-process);
        the batched backend steps every copy in this process.
    :param monitor: wrap in SB3's ``VecMonitor`` (episode return/length in infos; :class:`SlotVecMonitor`).
    :param backend: ``"batched"`` (one array world, the default) or ``"supersuit"`` (the reference adapter).
    :param world_device: with ``backend="batched"``, a torch device for the world's state (``"cuda"``, ``"cpu"``;
        the same episodes as the numpy world to float rounding); ``None``, the default, keeps it in numpy.
    :param env_kwargs: the env's keyword arguments as a dict, as SB3's ``make_vec_env`` takes them.
    :param config_fields: the same as keyword arguments: ``scenario=``, ``render_mode=`` and any
        :class:`RadiationSearchConfig` field (a field given both ways is refused).
    :returns: the vector env; ``venv.agent_index``, ``venv.copy_index``, ``venv.n_uavs`` describe the slots.
    """
    env_kwargs = check_env_kwargs(env_kwargs)
    given_twice = sorted(set(env_kwargs) & set(config_fields))
    if given_twice:
        raise ValueError(f"make_vec_env: {given_twice} given both in env_kwargs and as keyword arguments: "
                         "give each once")
    env_kwargs.update(config_fields)
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is invalid: allowed are {list(BACKENDS)}")
    check_world_device(world_device, backend)
    seed = check_seed(seed)
    if backend == "batched":
        if not isinstance(num_cpus, int) or isinstance(num_cpus, bool) or not 0 <= num_cpus <= 1:
            raise ValueError(f"num_cpus={num_cpus!r} is invalid with backend='batched' (one process steps every "
                             "copy): allowed are 0 and 1, or backend='supersuit' for worker processes")
        venv = BatchedVecEnv(n_envs=n_envs, world_device=world_device, **env_kwargs)
    else:
        venv = RadiationSearchVecEnv(n_envs=n_envs, num_cpus=num_cpus, **env_kwargs)
    if seed is not None:
        venv.seed(seed)
    return SlotVecMonitor(venv) if monitor else venv
