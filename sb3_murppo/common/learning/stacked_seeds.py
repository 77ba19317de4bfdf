"""Seeds stacked: S runs of a per-UAV algorithm trained in one process, as S·m independent networks.

MURPPO and IPPO give every UAV its own networks, evaluated for the team at once (docs/model.md §9). S runs
of a team of m are then one team of S·m networks on S groups of copies: :class:`envs.StackedSeedsVecEnv`
puts copy c of every run into stacked copy c of one batched world, and the algorithm trains the S·m
networks in one rollout and one update per iteration. What makes each run its lone run:

* its copies are seeded as in ``make_vec_env(n_envs, seed=s)``, and every episode lasts T steps;
* its networks start from the lone run's initialization (a lone model is built per seed, which also gives
  the state of torch's generator after it);
* its policy draws and ε draws come from its own torch generator, in the lone run's order;
* its per-UAV minibatch order comes from ``default_rng([s, agent])``, as in the lone run;
* the loss is a sum of per-UAV losses, gradients are clipped per UAV and Adam is elementwise, so no
  quantity of one run enters another's update.

:meth:`StackedSeeds.split` then gives S ordinary models, each with its run's parameters, optimizer state,
counters and episode history: ``save`` writes files that ``enjoy.py`` and the evaluation load.
``tests/test_stacked_seeds.py`` checks that a stacked seed equals its lone run bit for bit.

The algorithms whose actor is shared by the team (MAPPO, MAA2C) cannot be stacked this way: their S
runs are not S·m independent networks. Their seeds train one by one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th

from envs.contract import check_env_kwargs
from sb3_murppo.common.learning import heap
from sb3_murppo.common.learning.episode_stats import TeamEpisodeStats
from sb3_murppo.common.learning.validation import check_flags, check_positive_int
from sb3_murppo.common.networks.per_uav import PROBE_ROUNDS, BatchedLinear, layout, probe_agrees


class StackedEpisodeStats:
    """One :class:`TeamEpisodeStats` per run of the stack, fed with that run's slots and timesteps."""

    def __init__(self, run_index: np.ndarray, stack_size: int, team_size: int, window: int = 100):
        self.runs = [TeamEpisodeStats(team_size, window=window) for _ in range(stack_size)]
        self.slots = [np.flatnonzero(run_index == run) for run in range(stack_size)]

    def update(self, infos: list[dict], dones: np.ndarray, num_timesteps: int) -> int:
        """Each run's episodes that ended this step; returns how many teams of one run ended (the runs move
        in step, so every run ends as many)."""
        if not dones.any():  # most steps: the step's infos are left unread (envs.infos.SlotInfos makes none)
            return 0
        finished = [stats.update([infos[i] for i in slots], dones[slots], num_timesteps // len(self.runs))
                    for stats, slots in zip(self.runs, self.slots)]
        return finished[0]

    @property
    def episodes(self) -> int:
        return self.runs[0].episodes

    def record(self, logger) -> None:
        """The stack's mean over runs of each run's logged figures, under SB3's keys."""
        values: dict[str, list[float]] = {}

        class Collect:
            @staticmethod
            def record(key: str, value: float) -> None:
                values.setdefault(key, []).append(float(value))

        for stats in self.runs:
            stats.record(Collect)
        for key, run_values in values.items():
            logger.record(key, float(np.mean(run_values)))


_WHOLE_STEP_IS_EXACT: dict[tuple, bool] = {}


def _adam_kernel_settings(group: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of torch's ``adam`` function for a parameter group of ``torch.optim.Adam``."""
    return {"foreach": group["foreach"], "fused": group["fused"], "amsgrad": False, "beta1": group["betas"][0],
            "beta2": group["betas"][1], "lr": group["lr"], "weight_decay": group["weight_decay"],
            "eps": group["eps"], "maximize": group["maximize"]}


def whole_step_is_exact(parameter: th.Tensor, rows: list[slice], group: dict[str, Any]) -> bool:
    """Whether one Adam step of a whole stacked tensor gives every run's rows the floats of that run's rows
    stepped as their own tensor, for this shape, layout and kernel on this machine (tried once, then kept).

    Adam's kernels take vector lanes over a tensor's elements and finish the tail one by one, which round
    differently: a run's rows are stepped as the lone run's tensor only where every element falls in the
    same kind of lane both ways (a run's rows a whole number of lane blocks, mostly; a (S·m, 1, 1) bias not).
    The lanes are set by positions, never by the numbers, so random numbers of the same shape and strides
    answer for every step of that shape; but the two paths part only for some numbers (about one set in four
    at such an element), so the probe tries :data:`~sb3_murppo.common.networks.per_uav.PROBE_ROUNDS` sets,
    each at its own step count (:func:`~sb3_murppo.common.networks.per_uav.probe_agrees`).
    """
    key = (layout(parameter), tuple((part.start, part.stop) for part in rows), group["fused"], group["foreach"],
           group["maximize"], group["weight_decay"] != 0)
    exact = _WHOLE_STEP_IS_EXACT.get(key)
    if exact is None:
        from torch.optim.adam import adam

        step_device = parameter.device if group["fused"] else "cpu"
        settings = _adam_kernel_settings(group)
        rounds = iter(range(1, PROBE_ROUNDS + 1))  # each set at its own step count (Adam's bias correction)

        def agrees(draw) -> bool:
            # parameter, gradient, first and second moments
            start = [draw(parameter), draw(parameter), draw(parameter), draw(parameter).abs()]
            step = float(next(rounds))
            whole = [tensor.clone() for tensor in start]
            lone = [[tensor[part].clone() for part in rows] for tensor in start]  # each run's own tensors
            adam([whole[0]], [whole[1]], [whole[2]], [whole[3]], [], [th.full((), step, device=step_device)],
                 **settings)
            adam(lone[0], lone[1], lone[2], lone[3], [], [th.full((), step, device=step_device) for _ in rows],
                 **settings)
            return all(th.equal(whole[kind][part], run_tensor) for kind in (0, 2, 3)
                       for part, run_tensor in zip(rows, lone[kind]))

        exact = _WHOLE_STEP_IS_EXACT[key] = probe_agrees(parameter.device, agrees)
    return exact


class RunSlicedAdam(th.optim.Adam):
    """Adam whose step updates each run's rows of a stacked parameter as their own tensors.

    Adam is elementwise, but its fused and foreach kernels take vector lanes over a tensor's elements
    and finish the tail one by one, and the two paths round differently in the last bit: a (S·m, 1, 1)
    bias would not be updated as its lone (m, 1, 1) is. So each run's rows (contiguous, the leading
    dimension) go through torch's own ``adam`` function as the lone run's tensors do, with the lone
    run's step count, except where stepping the whole stacked tensor gives every run's rows the same
    floats (:func:`whole_step_is_exact`: most of a policy's tensors), which is one tensor for the kernel
    instead of S. State and ``state_dict`` are ``torch.optim.Adam``'s (:meth:`StackedSeeds.split` slices
    them back).
    """

    def __init__(self, params, rows: list[slice], **kwargs: Any):
        super().__init__(params, **kwargs)
        self.rows = rows
        self._sliced: dict[int, tuple[list[tuple[th.Tensor, int]], list[list[th.Tensor]], list[th.Tensor],
                                      list[th.Tensor]]] = {}

    def _run_slices(self, index: int, group: dict[str, Any], params: list[th.Tensor]
                    ) -> tuple[list[list[th.Tensor]], list[th.Tensor], list[th.Tensor]]:
        """A group's parameters, their two moment tensors and their step counts in ``adam``'s lists: first the
        tensors stepped whole, then every run's rows of the others (run-major), and those two lists of
        parameters (``step`` lists their gradients in the same order). The rows are views; a parameter's own
        step count stands for the whole tensor or for the first run's rows, and the other runs' rows have
        copies of it, which ``adam`` advances with it (every run takes every step). They are made again only
        when a tensor they stand for is another one or holds other memory (another parameter list, state
        that ``load_state_dict`` replaced, a parameter moved): taking them every step cost about a third of
        the step."""
        bases = [(tensor, tensor.data_ptr()) for p in params
                 for tensor in (p, self.state[p]["exp_avg"], self.state[p]["exp_avg_sq"], self.state[p]["step"])]
        cached = self._sliced.get(index)
        if cached is None or len(cached[0]) != len(bases) or any(
                a is not b or a_memory != b_memory for (a, a_memory), (b, b_memory) in zip(cached[0], bases)):
            whole, sliced = [], []
            for p in params:
                (whole if whole_step_is_exact(p, self.rows, group) else sliced).append(p)

            def tensors(p: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
                return p, self.state[p]["exp_avg"], self.state[p]["exp_avg_sq"]

            lists = [[tensors(p)[kind] for p in whole]
                     + [tensors(p)[kind][rows] for rows in self.rows for p in sliced] for kind in range(3)]
            lists.append([self.state[p]["step"] for p in whole + sliced]
                         + [self.state[p]["step"].clone() for _ in self.rows[1:] for p in sliced])
            cached = self._sliced[index] = (bases, lists, whole, sliced)
        _, lists, whole, sliced = cached
        return lists, whole, sliced

    @th.no_grad()
    def step(self, closure=None):
        if closure is not None:
            raise ValueError("RunSlicedAdam.step takes no closure (the algorithms of this plugin pass none)")
        from torch.optim.adam import adam

        for index, group in enumerate(self.param_groups):
            if group["amsgrad"] or group["capturable"] or group["differentiable"]:
                raise ValueError("stacked seeds use Adam without amsgrad, capturable or differentiable")
            params = [p for p in group["params"] if p.grad is not None]
            for p in params:
                state = self.state[p]
                if not state:  # Adam's own initial state (fused: the step count on the parameter's device)
                    state["step"] = th.zeros((), dtype=th.float32, device=p.device if group["fused"] else "cpu")
                    state["exp_avg"] = th.zeros_like(p, memory_format=th.preserve_format)
                    state["exp_avg_sq"] = th.zeros_like(p, memory_format=th.preserve_format)
            # One call for every tensor and run's slices: the fused and foreach kernels take each tensor of the
            # list on its own, so a slice is stepped as the lone run's tensor is, whatever else is in the list.
            (run_params, run_exp_avgs, run_exp_avg_sqs, run_steps), whole, sliced = self._run_slices(
                index, group, params)
            gradients = [p.grad for p in whole] + [p.grad[rows] for rows in self.rows for p in sliced]
            adam(run_params, gradients, run_exp_avgs, run_exp_avg_sqs, [], run_steps, **_adam_kernel_settings(group))
        return None


class StackedSeedsMixin:
    """What a per-UAV algorithm changes when it trains a seed stack (put first in the bases); the env is a
    :class:`envs.StackedSeedsVecEnv` and :class:`StackedSeeds` sets ``run_generators``."""

    run_generators: list[th.Generator]

    def _setup_model(self) -> None:
        super()._setup_model()
        run_sizes = tuple(rows.stop - rows.start for rows in self.env.run_rows)
        for module in self.policy.modules():  # each run's products at its lone run's batch count
            if isinstance(module, BatchedLinear):
                module.run_sizes = run_sizes
        optimizer = self.policy.optimizer
        if type(optimizer) is not th.optim.Adam:
            raise ValueError(f"optimizer_class={type(optimizer).__name__} cannot stack seeds: allowed is Adam "
                             "(the default), whose runs' rows are stepped as their own tensors")
        defaults = {key: value for key, value in optimizer.defaults.items() if key != "params"}
        self.policy.optimizer = RunSlicedAdam([dict(group) for group in optimizer.param_groups], self.env.run_rows,
                                              **defaults)

    def _per_uav_means(self, logs: dict[str, list[th.Tensor]]) -> dict[str, np.ndarray]:
        """Each run's UAVs averaged as a table of their own, as in the lone run: a mean over the rows of a
        (minibatches, S·m) table takes its columns in vector lanes and the last few one by one, which round
        differently, so a UAV's mean would depend on where its column falls."""
        return {name: np.concatenate([th.stack([value[rows] for value in values]).mean(dim=0).cpu().numpy()
                                      for rows in self.env.run_rows]) for name, values in logs.items()}

    def _setup_minibatch_generators(self) -> None:
        """UAV a of run s draws its minibatch order from ``default_rng([s, a])``, as in its lone run."""
        team = self.env.team_size
        self._minibatch_rngs = [np.random.default_rng([seed, agent]) for seed in self.env.seeds
                                for agent in range(team)]

    def _setup_team_stats(self) -> None:
        self._team_stats = StackedEpisodeStats(self.env.run_index, self.env.stack_size, self.env.team_size,
                                               window=self._stats_window_size)

    def _uniforms(self, shape: tuple[int, ...]) -> th.Tensor:
        """Run s's rows (agents s·m..s·m+m−1) from run s's generator, drawn in its lone run's order."""
        team = self.env.team_size
        return th.cat([th.rand((team, *shape[1:]), generator=generator) for generator in self.run_generators]
                      ).to(self.device)

    def _random_integers(self, high: int, shape: tuple[int, ...]) -> th.Tensor:
        team = self.env.team_size
        return th.cat([th.randint(0, high, (team, *shape[1:]), generator=generator)
                       for generator in self.run_generators]).to(self.device)


def check_stackable(algorithm: type, policy: Any, hyperparams: dict[str, Any]) -> None:
    """A one-line ``ValueError`` unless ``algorithm`` with ``policy`` trains one independent network per UAV."""
    if not getattr(algorithm, "stackable_seeds", False):
        raise ValueError(f"algorithm {algorithm.__name__} cannot stack seeds: its actor is shared by the team's "
                         "UAVs, so S runs are not S·m independent networks; allowed are MURPPO and IPPO (train "
                         "the other algorithms' seeds one by one)")
    policy_class = algorithm.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
    if getattr(policy_class, "recurrent_actor", False):
        raise ValueError(f"policy={policy!r} cannot stack seeds: a recurrent actor's sequences are not built for "
                         "a stack; allowed is the feedforward policy MlpPolicy")
    if hyperparams.get("warm_start") is not None:
        raise ValueError("warm_start cannot stack seeds: the warm start clones a team of m; allowed is "
                         "warm_start=None")


class StackedSeeds:
    """S seeds of ``algorithm`` trained in one process (the module docstring).

    :param algorithm: MURPPO or IPPO (an algorithm with ``stackable_seeds``).
    :param seeds: the runs' seeds, distinct integers.
    :param n_envs: env copies per run, as ``make_vec_env``'s.
    :param env_kwargs: the env's options, as ``make_vec_env``'s.
    :param policy: the policy, as the algorithm takes it.
    :param keep_freed_memory: raise glibc's heap thresholds for the process when training starts
        (:mod:`sb3_murppo.common.learning.heap`): a stack's activations then reuse the heap instead of
        fresh pages on every minibatch. The floats are the same; False leaves the allocator alone.
    :param hyperparams: the algorithm's constructor arguments (no ``env``, ``seed`` or ``n_uavs``).

    ``learn(total_timesteps)`` trains every run for ``total_timesteps`` of its own (what its lone
    ``learn(total_timesteps)`` does), then :meth:`split` returns the S models.
    """

    def __init__(self, algorithm: type, seeds: list[int], n_envs: int = 1, env_kwargs: dict[str, Any] | None = None,
                 policy: Any = "MlpPolicy", keep_freed_memory: bool = True, **hyperparams: Any):
        from envs.vec_env import StackedSeedsVecEnv, make_vec_env

        for name in ("env", "seed", "n_uavs"):
            if name in hyperparams:
                raise ValueError(f"{name} is set by the stack: each run's comes from its seed and env_kwargs")
        check_stackable(algorithm, policy, hyperparams)
        check_flags(keep_freed_memory=keep_freed_memory)  # the one switch check (numpy's bool too)
        self.keep_freed_memory = bool(keep_freed_memory)
        # each run's model seeds numpy's global generator (SB3's set_random_seed), which takes [0, 2**32)
        seeds_allowed = "distinct integers in [0, 2**32), one per run, in a list"
        if not isinstance(seeds, (list, tuple, range, np.ndarray)):
            raise ValueError(f"seeds={seeds!r} is invalid: {seeds_allowed}")
        if any(isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and not 0 <= seed < 2**32
               for seed in seeds):
            raise ValueError(f"seeds={list(seeds)!r} is invalid: {seeds_allowed}")
        env_kwargs = check_env_kwargs(env_kwargs)
        self.env = StackedSeedsVecEnv(seeds, n_envs=n_envs, **env_kwargs)
        self.seeds = self.env.seeds
        self.models, generators = [], []
        for seed in self.seeds:  # each run's lone model: its initial weights and generator state
            model = algorithm(policy, make_vec_env(n_envs=n_envs, seed=seed, **env_kwargs), seed=seed, **hyperparams)
            generator = th.Generator()
            generator.set_state(th.get_rng_state())
            self.models.append(model)
            generators.append(generator)
        stacked_class = type(f"Stacked{algorithm.__name__}", (StackedSeedsMixin, algorithm), {})
        self.model = stacked_class(policy, self.env, seed=self.seeds[0], **hyperparams)
        self.model.run_generators = generators
        self._copy_into_stack()

    # ------------------------------------------------------------- weights
    def _per_uav(self, stacked: th.Tensor, lone: th.Tensor) -> bool:
        """Whether a tensor has one row per UAV (S·m stacked, m lone); the others (the key-area buffers of
        relative_move, Adam's step counts) are the same in every run."""
        return stacked.shape[:1] == (self.env.n_uavs,) and lone.shape[:1] == (self.env.team_size,)

    def _copy_into_stack(self) -> None:
        lone_states = [model.policy.state_dict() for model in self.models]
        for name, tensor in self.model.policy.state_dict().items():
            parts = [state[name] for state in lone_states]
            tensor.copy_(th.cat(parts) if self._per_uav(tensor, parts[0]) else parts[0])

    def _split_tensor(self, stacked: th.Tensor, lone: th.Tensor, run: int) -> th.Tensor:
        return (stacked[self.env.run_rows[run]] if self._per_uav(stacked, lone) else stacked).clone()

    # ------------------------------------------------------------ training
    def learn(self, total_timesteps: int, callback=None, log_interval: int = 1, progress_bar: bool = False
              ) -> StackedSeeds:
        """Train every run for ``total_timesteps`` (its own timesteps, as its lone ``learn`` counts them)."""
        check_positive_int(total_timesteps, "total_timesteps")
        if self.keep_freed_memory:
            heap.keep_freed_memory()
        self.model.learn(int(total_timesteps) * len(self.seeds), callback=callback, log_interval=log_interval,
                         progress_bar=progress_bar)
        return self

    def split(self) -> list:
        """The S runs as ordinary models (the lone models, given the stack's parameters, optimizer state,
        counters and episode history)."""
        stacked_state = self.model.policy.state_dict()
        stacked_optimizer = self.model.policy.optimizer.state_dict()
        n_runs = len(self.seeds)
        for run, model in enumerate(self.models):
            lone_state = model.policy.state_dict()
            model.policy.load_state_dict({name: self._split_tensor(stacked_state[name], lone_state[name], run)
                                          for name in lone_state})
            lone_parameters = [p for group in model.policy.optimizer.param_groups for p in group["params"]]
            optimizer = model.policy.optimizer.state_dict()
            optimizer["state"] = {
                index: {key: self._split_tensor(value, lone_parameters[index], run) for key, value in state.items()}
                for index, state in stacked_optimizer["state"].items()}
            model.policy.optimizer.load_state_dict(optimizer)
            model.num_timesteps = self.model.num_timesteps // n_runs
            model._total_timesteps = self.model._total_timesteps // n_runs
            model._num_timesteps_at_start = self.model._num_timesteps_at_start // n_runs
            model._n_updates = self.model._n_updates
            model._current_progress_remaining = self.model._current_progress_remaining
            model.exploration_rate = self.model.exploration_rate
            model._team_stats = self.model._team_stats.runs[run]
        return list(self.models)


def train_stacked_seeds(algorithm: type, seeds: list[int], total_timesteps: int, n_envs: int = 1,
                        env_kwargs: dict[str, Any] | None = None, policy: Any = "MlpPolicy",
                        progress_bar: bool = False, **hyperparams: Any) -> list:
    """S seeds of MURPPO or IPPO in one process: the S trained models, each equal to its lone run
    (:class:`StackedSeeds`)."""
    stack = StackedSeeds(algorithm, seeds, n_envs=n_envs, env_kwargs=env_kwargs, policy=policy, **hyperparams)
    return stack.learn(total_timesteps, progress_bar=progress_bar).split()
