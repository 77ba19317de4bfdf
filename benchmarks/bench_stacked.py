"""What stacking seeds costs: S seeds of a learned configuration in one process against one seed alone.

    python benchmarks/bench_stacked.py [--algo murppo] [--seeds 5] [--episodes 200] [--repeats 1]
        [--processes 1] [--cost-model] [--phases] [--warm-lone] [--profile-update]

Trains ``hyperparams/learned/<algo>.yml`` (its env, its copies) for ``--episodes`` training episodes: once
for seed 0 alone, then seeds 0..S-1 stacked (``sb3_murppo.common.learning.stacked_seeds``), one torch
thread, in one run, repeated ``--repeats`` times (the minimum of each is kept). With ``--processes P`` the
seeds are split into P stacks of consecutive seeds trained at once in P worker processes, as
``sb3-murppo compare --stack-seeds --workers P`` does; the stacked time is then the slowest worker's.
Prints both wall times, their ratio (the target: 5 seeds in at most 2 × one seed's time), whether the
stacked seed 0 ended with the lone run's parameters bit for bit, each repeat's ratio against the lone run
just before it (and their median: on a shared machine whose speed drifts for minutes, the two minima may
come from different spells), and the minor page faults of the lone run and of the slowest stack.

Every run is timed in a new process of its own, as ``train.py`` and ``compare``'s workers run it: the lone
run, each stack and the cost model's stack. A process pays its imports and the first optimizer's one-time
cost before its clock starts (:func:`warm_up`); the clock then covers building the models and training,
first calls and fresh memory included, on both sides. (A second run in a process that has trained once
can be faster: ``--warm-lone`` also times one for the lone run, which is how the lone run was timed before.)

The stacks raise glibc's heap thresholds in their processes (``StackedSeeds(keep_freed_memory=True)``, the
default: ``sb3_murppo.common.learning.heap``), and the lone run's process gets the same settings.
``--system-heap`` leaves the allocator alone on both sides (``keep_freed_memory=False``).

``--phases`` also prints how the lone run, the one-process stack and the cost model's stack split their time
between the rollout (``collect_rollouts``) and the update (``train``, with the logging after it), timed by an
SB3 callback at each rollout's start and end (the minimum over repeats).

``--profile-update`` also profiles updates (``model.train()``, three on one rollout, after one unprofiled)
of seed 0 alone and of the S seeds stacked in one process, each in a new process of its own, one after the
other, with ``torch.profiler``, and prints the kernels' self time side by side (the largest first), and what
an elementwise kernel of the actor's first layer costs per float at the stack's size (``tanh``, which the
learned configurations' layers apply, against ``exp`` and ``sigmoid``).

``--cost-model`` also trains, after each lone run, one stack as large as the largest of the split (k seeds)
with the machine otherwise idle, and splits a run's time into what a seed added to a stack costs, c =
(stack − lone) / (k − 1), and the rest, r = lone − c. From them it prints the ratio the split can reach at
best, with its workers not slowing each other, (r + k·c) / (r + c), and the ratio of the seeds spread evenly
over the processes, (r + S/P·c) / (r + c).
"""

from __future__ import annotations

import concurrent.futures
import math
import multiprocessing
import resource
import statistics
import sys
import time
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from envs.config import counted
from sb3_murppo.scripts.cpu_steal import run_reporting_steal
from sb3_murppo.scripts.help import command_parser, count_error


def warm_up() -> None:
    """A process's one-time costs, paid before its clock starts (the workers' and the lone run's process's):
    the imports, and the first optimizer's (``torch.optim`` imports ``torch._dynamo`` then, about a
    second)."""
    import envs  # noqa: F401
    import sb3_murppo  # noqa: F401

    th.optim.Adam([th.zeros(1, requires_grad=True)])


def minor_page_faults() -> int:
    """The process's minor page faults so far (pages the kernel handed it, zeroed, on first touch)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


class PhaseTimer(BaseCallback):
    """Seconds of a ``learn`` in the rollout (each ``collect_rollouts``) and in the update (from a rollout's end
    to the next one's start or the end of training: ``train`` and the logging after it)."""

    def __init__(self):
        super().__init__()
        self.rollout = self.update = 0.0
        self._rollout_start: float | None = None
        self._rollout_end: float | None = None

    def _on_rollout_start(self) -> None:
        self._rollout_start = time.perf_counter()
        if self._rollout_end is not None:
            self.update += self._rollout_start - self._rollout_end

    def _on_rollout_end(self) -> None:
        self._rollout_end = time.perf_counter()
        self.rollout += self._rollout_end - self._rollout_start

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self._rollout_end is not None and self._rollout_start is not None \
                and self._rollout_end >= self._rollout_start:
            self.update += time.perf_counter() - self._rollout_end

    def phases(self) -> tuple[float, float]:
        return self.rollout, self.update


def _learned_setup(algo: str) -> tuple[dict, dict, int, str, int]:
    """The learned configuration's algorithm arguments, env options, copies, policy and a run's timesteps per
    training episode."""
    import envs
    from sb3_murppo.zoo import algorithm_hyperparams

    params = algorithm_hyperparams(algo, learned=True)
    env_kwargs, n_envs, policy = params.pop("env_kwargs", {}), params.pop("n_envs", 1), params.pop("policy")
    params.pop("n_timesteps", None)
    config = envs.make_config(**env_kwargs)
    return params, env_kwargs, n_envs, policy, config.max_steps * config.n_uavs


def new_learner(algo: str, seeds: list[int], setup: tuple, stacked: bool, keep_freed_memory: bool = True
                ) -> tuple[Any, Any]:
    """The learned configuration built untrained from ``setup`` (:func:`_learned_setup`): seed ``seeds[0]`` alone,
    or ``seeds`` stacked (``StackedSeeds``, a stack of one seed too). Returns what to call ``learn`` on and the
    model whose ``train`` is one update. The stacks raise glibc's heap thresholds in their processes when they
    start training (``keep_freed_memory``); the lone run's process gets the same settings, so that only the
    stacking differs."""
    import envs
    from sb3_murppo import ALGOS
    from sb3_murppo.common.learning import heap
    from sb3_murppo.common.learning.stacked_seeds import StackedSeeds

    params, env_kwargs, n_envs, policy, _ = setup
    if stacked:
        stack = StackedSeeds(ALGOS[algo], seeds, n_envs=n_envs, env_kwargs=env_kwargs, policy=policy,
                             keep_freed_memory=keep_freed_memory, **params)
        return stack, stack.model
    if keep_freed_memory:
        heap.keep_freed_memory()
    lone = ALGOS[algo](policy, envs.make_vec_env(n_envs=n_envs, seed=seeds[0], **env_kwargs), seed=seeds[0], **params)
    return lone, lone


def train_lone(algo: str, episodes: int, keep_freed_memory: bool = True, phases: bool = False, warm: bool = False
               ) -> tuple[float, dict, int, tuple[float, float] | None, float | None]:
    """Seed 0 alone in this process: its wall time (model built and trained), its final parameters, the minor
    page faults while it trained, with ``phases`` its seconds in the rollout and in the update
    (:class:`PhaseTimer`), and with ``warm`` the wall time of the same run again in this process."""
    th.set_num_threads(1)
    setup = _learned_setup(algo)
    timesteps_per_episode = setup[-1]

    def run(timer: PhaseTimer | None):
        start, faults = time.perf_counter(), minor_page_faults()
        lone, _ = new_learner(algo, [0], setup, stacked=False, keep_freed_memory=keep_freed_memory)
        lone.learn(episodes * timesteps_per_episode, callback=timer)
        return time.perf_counter() - start, lone, minor_page_faults() - faults

    timer = PhaseTimer() if phases else None
    elapsed, lone, faults = run(timer)
    warm_elapsed = run(None)[0] if warm else None
    return elapsed, lone.policy.state_dict(), faults, (timer.phases() if timer else None), warm_elapsed


def train_stack(algo: str, seeds: list[int], episodes: int, keep_freed_memory: bool = True, phases: bool = False
                ) -> tuple[float, dict | None, int, tuple[float, float] | None]:
    """One stack of the learned configuration in this process: its wall time (models built and trained), that
    seed 0's final parameters if it holds seed 0, the minor page faults while it trained, and with ``phases``
    its seconds in the rollout and in the update (:class:`PhaseTimer`)."""
    th.set_num_threads(1)
    setup = _learned_setup(algo)
    timesteps_per_episode = setup[-1]
    start, faults = time.perf_counter(), minor_page_faults()
    stack, _ = new_learner(algo, seeds, setup, stacked=True, keep_freed_memory=keep_freed_memory)
    timer = PhaseTimer() if phases else None
    models = stack.learn(episodes * timesteps_per_episode, callback=timer).split()
    elapsed, faults = time.perf_counter() - start, minor_page_faults() - faults
    return (elapsed, (models[seeds.index(0)].policy.state_dict() if 0 in seeds else None), faults,
            timer.phases() if timer else None)


PROFILED_UPDATES = 3
"""``--profile-update``: the updates profiled in a row (the figures are their mean), after one unprofiled."""


def profile_update(algo: str, seeds: list[int], stacked: bool) -> tuple[dict[str, float], float]:
    """Self CPU milliseconds per kernel of an update (``model.train()``, torch.profiler; the mean of
    :data:`PROFILED_UPDATES` on the same rollout) of seed ``seeds[0]`` alone or of ``seeds`` stacked
    (:func:`new_learner`), after one rollout and one update unprofiled, and an update's whole self CPU
    milliseconds."""
    from torch.profiler import ProfilerActivity, profile

    th.set_num_threads(1)
    setup = _learned_setup(algo)
    learner, model = new_learner(algo, seeds, setup, stacked)
    learner.learn(setup[2] * setup[-1])  # one rollout of every copy and its update
    with profile(activities=[ProfilerActivity.CPU]) as profiler:
        for _ in range(PROFILED_UPDATES):
            model.train()
    kernels: dict[str, float] = {}
    for event in profiler.key_averages():  # "Optimizer.step#Adam.step" and "...#RunSlicedAdam.step" as one row
        name = event.key.split("#")[0]
        kernels[name] = kernels.get(name, 0.0) + event.self_cpu_time_total / 1000 / PROFILED_UPDATES
    return kernels, sum(kernels.values())


def elementwise_costs(shape: tuple[int, ...], calls: int = 200) -> dict[str, float]:
    """Microseconds of one call of torch's ``tanh``, ``exp`` and ``sigmoid`` on a tensor of ``shape`` (one
    thread; the fastest of three rounds of ``calls``)."""
    th.set_num_threads(1)
    x = th.randn(*shape, generator=th.Generator().manual_seed(0))
    costs = {}
    for name, function in (("tanh", th.tanh), ("exp", th.exp), ("sigmoid", th.sigmoid)):
        function(x)
        rounds = []
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(calls):
                function(x)
            rounds.append((time.perf_counter() - start) / calls * 1e6)
        costs[name] = min(rounds)
    return costs


def print_update_profile(algo: str, seeds: int) -> None:
    """``--profile-update``: the kernels of an update of seed 0 alone and of ``seeds`` stacked, side by side, and
    the elementwise kernels' cost per float at the stack's activation size. The two runs are profiled one after
    the other, each with the machine to itself, as the benchmark times them."""
    lone, lone_total = in_new_processes(profile_update, [algo], [[0]], [False])[0]
    stacked, stacked_total = in_new_processes(profile_update, [algo], [list(range(seeds))], [True])[0]
    print(f"an update (model.train(), torch.profiler self CPU, the mean of {PROFILED_UPDATES}): seed 0 alone "
          f"{lone_total:.0f} ms, {counted(seeds, 'seed')} stacked {stacked_total:.0f} ms "
          f"({stacked_total / lone_total:.2f} x)")
    print(f"  {'kernel':<40} {'alone ms':>9} {'stacked ms':>11} {'x':>6}")
    for name in sorted(stacked, key=stacked.get, reverse=True)[:10]:
        alone = lone.get(name, 0.0)
        ratio = f"{stacked[name] / alone:6.2f}" if alone else "     -"
        print(f"  {name:<40} {alone:9.1f} {stacked[name]:11.1f} {ratio}")
    params, env_kwargs, _, _, _ = _learned_setup(algo)
    import envs

    width = params.get("policy_kwargs", {}).get("net_arch", {}).get("pi", [64])[0]
    shape = (seeds * envs.make_config(**env_kwargs).n_uavs, params.get("batch_size", 64), width)
    costs = in_new_processes(elementwise_costs, [shape])[0]
    floats = math.prod(shape)
    print(f"  elementwise, one {tuple(shape)} tensor (the stack's first actor layer): " + ", ".join(
        f"{name} {micros:.0f} us ({micros * 1000 / floats:.2f} ns a float)" for name, micros in costs.items()))


def in_new_processes(function, *argument_lists: list) -> list:
    """``function`` over the argument lists, each call in a new worker process of its own, all at once (spawned,
    so that nothing of this process's state is inherited; each pays its one-time costs in :func:`warm_up`)."""
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(len(argument_lists[0]), mp_context=context,
                                                initializer=warm_up) as pool:
        return list(pool.map(function, *argument_lists))


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--algo", default="murppo", choices=["murppo", "ippo"])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=200, help="training episodes per seed")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--processes", type=int, default=1,
                        help="worker processes sharing the seeds, one stack each")
    parser.add_argument("--cost-model", action="store_true",
                        help="also split a run's time into a stacked seed's cost and the rest (the docstring)")
    parser.add_argument("--phases", action="store_true",
                        help="also print the rollout's and the update's seconds of the lone run and the "
                             "one-process stacks")
    parser.add_argument("--warm-lone", action="store_true",
                        help="also time a second lone run in the lone run's process, after its first")
    parser.add_argument("--profile-update", action="store_true",
                        help="also profile updates of the lone run and of the stack in one process, kernel by "
                             "kernel (torch.profiler)")
    parser.add_argument("--system-heap", action="store_true",
                        help="leave glibc's heap thresholds as they are, for the lone run and the stacks")
    args = parser.parse_args(argv)
    if problem := count_error(args, "--seeds", "--episodes", "--repeats", "--processes"):
        parser.error(problem)
    from sb3_murppo.scripts.compare import seed_stacks

    stacks = seed_stacks(list(range(args.seeds)), args.processes)
    largest = max(len(stack) for stack in stacks)
    if args.cost_model and largest < 2:
        parser.error(f"--cost-model needs a stack of at least 2 seeds: --seeds {args.seeds} over --processes "
                     f"{args.processes} gives stacks of 1")
    keep_freed_memory = not args.system_heap
    lone_times, warm_times, stacked_times, model_times, lone_faults, stacked_faults = [], [], [], [], [], []
    split: dict[str, list[tuple[float, float]]] = {}  # --phases: (rollout, update) seconds per run
    for _ in range(args.repeats):
        elapsed, lone_state, faults, phases, warm_elapsed = in_new_processes(
            train_lone, [args.algo], [args.episodes], [keep_freed_memory], [args.phases], [args.warm_lone])[0]
        lone_times.append(elapsed)
        lone_faults.append(faults)
        if warm_elapsed is not None:
            warm_times.append(warm_elapsed)
        if phases:
            split.setdefault("one seed alone", []).append(phases)
        outcomes = in_new_processes(train_stack, [args.algo] * len(stacks), stacks, [args.episodes] * len(stacks),
                                    [keep_freed_memory] * len(stacks), [args.phases and len(stacks) == 1] * len(stacks))
        if args.phases and len(stacks) == 1:
            split.setdefault(f"a stack of {len(stacks[0])}", []).append(outcomes[0][3])
        slowest_elapsed, _, slowest_faults, _ = max(outcomes, key=lambda outcome: outcome[0])
        stacked_times.append(slowest_elapsed)
        stacked_faults.append(slowest_faults)
        if args.cost_model:
            elapsed, _, _, phases = in_new_processes(train_stack, [args.algo], [list(range(largest))],
                                                     [args.episodes], [keep_freed_memory], [args.phases])[0]
            model_times.append(elapsed)
            if args.phases:
                split.setdefault(f"a stack of {largest} (the cost model's)", []).append(phases)
    stacked_state = next(state for _, state, _, _ in outcomes if state is not None)
    same = all(th.equal(lone_state[name], stacked_state[name]) for name in lone_state)
    lone_time, stacked_time = min(lone_times), min(stacked_times)
    _, _, n_envs, _, timesteps_per_episode = _learned_setup(args.algo)
    timesteps = args.episodes * timesteps_per_episode
    print(f"{args.algo}, hyperparams/learned/{args.algo}.yml, {n_envs} copies per seed, {args.episodes} episodes "
          f"per seed ({timesteps} timesteps), every run timed in a new process of its own")
    print(f"one seed alone:      {lone_time:7.1f} s")
    if warm_times:
        print(f"one seed alone again in the same process: {min(warm_times):.1f} s ({min(warm_times) / lone_time:.2f} "
              f"x its first run; against it the stacks take {stacked_time / min(warm_times):.2f} x)")
    layout = f"{' + '.join(str(len(stack)) for stack in stacks)} in {args.processes} process"
    print(f"{counted(args.seeds, 'seed')} stacked ({layout}{'es' if args.processes > 1 else ''}): {stacked_time:7.1f} s"
          f"   ({stacked_time / lone_time:.2f} x one seed, {stacked_time / (args.seeds * lone_time):.2f} x "
          f"{counted(args.seeds, 'lone run')})")
    print(f"stacked seed 0 equals its lone run bit for bit: {same}")
    if args.repeats > 1:  # each stack against the lone run just before it, for a machine whose speed drifts
        ratios = [stacked / lone for lone, stacked in zip(lone_times, stacked_times)]
        print(f"each repeat's ratio: {', '.join(f'{ratio:.2f}' for ratio in ratios)} (median "
              f"{statistics.median(ratios):.2f})")
    print(f"minor page faults while training (fewest over repeats): lone run {min(lone_faults)}, the stack of "
          f"the slowest worker {min(stacked_faults)}")
    print(f"glibc's heap thresholds: {'as the system set them' if args.system_heap else 'raised'} "
          "(sb3_murppo.common.learning.heap)")
    if split:
        alone_update = min(update for _, update in split["one seed alone"])
        for name, runs in split.items():
            rollout, update = min(rollout for rollout, _ in runs), min(update for _, update in runs)
            print(f"{name}: rollout {rollout:.1f} s, update {update:.1f} s "
                  f"({update / alone_update:.2f} x the lone run's update)")
    if args.profile_update:
        print_update_profile(args.algo, args.seeds)
    if args.cost_model:
        per_seed = (min(model_times) - lone_time) / (largest - 1)
        rest = lone_time - per_seed
        print(f"a stack of {largest} alone: {min(model_times):.1f} s; a seed added to a stack costs "
              f"{per_seed:.2f} s, the rest of a run {rest:.2f} s")
        even = (rest + args.seeds / args.processes * per_seed) / lone_time
        print(f"at best, stacks of {largest}: {(rest + largest * per_seed) / lone_time:.2f} x one seed; the "
              f"{args.seeds} seeds spread evenly over {args.processes} process"
              f"{'es' if args.processes > 1 else ''}: {even:.2f} x")


if __name__ == "__main__":
    sys.exit(run_reporting_steal(main))
