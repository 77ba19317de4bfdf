"""Agent-steps per second of the radiation-search env, and the env's share of a learned MURPPO run.

    python benchmarks/bench_env.py [--scenario paper] [--steps 30000] [--episodes 20] [--copies 256]
                                   [--learn-episodes 200] [--learn-backends batched supersuit] [--skip-rates]
                                   [--world-device cuda] [--step-parts] [--freeze-gc] [--sensing-table]

All rows are measured in this one run on this machine, so their ratios compare like with like (random
actions, fixed seed, episodes of T = 100 steps with automatic resets, sensing table off as in training):

* the PettingZoo ParallelEnv, one copy, stepped with action dicts, for ``--steps`` agent-steps (every other row
  takes at least as many, and whole episodes of every copy: ``--episodes`` of them in a batched row, one in a
  SuperSuit row; few steps of many copies would time only the episodes' first steps);
* ``make_vec_env(backend="supersuit")`` (the reference adapter) and ``backend="batched"`` (the array world)
  with 8 and ``--copies`` copies, each with its ratio to the ParallelEnv;
* with ``--world-device``, the batched world with its state on that torch device beside the numpy world, with
  8, ``--copies`` and 16 × ``--copies`` copies: through the vec env, and ``World.step`` alone (no infos);
* with ``--sensing-table``, the ParallelEnv and the 8-copy batched vec env again with the sensing table on
  (``track_sensing_table=True``, the ParallelEnv's default, for pictures), each against the same ParallelEnv
  with it off;
* with ``--step-parts``, the microseconds per step of each part of a ``--copies``-copy batched step (the move and
  the safety rule, the beam test, the readings, the rewards, the estimates and the trilateration, the
  observations, the resets, the vec env around them), timers put around the world's functions for the run;
* ``hyperparams/learned/murppo.yml`` trained for ``--learn-episodes`` episodes on each backend: wall time of
  ``learn`` and the share of it spent inside the vec env's ``step`` (timed inside the same run), and the
  batched/supersuit ratio of the wall times.

Objects made per slot (the SuperSuit backend's info dicts every step, the batched backend's where episodes
end) make Python's garbage collector run, and now and then a full pass walks every object of the process
(torch's and SB3's too), each as long as a hundred steps of 256 copies. A row of many episodes has them at
their long-run rate. ``--freeze-gc`` moves the objects that exist before the rows out of those passes
(``gc.freeze()``, as ``learn`` does), to show what they cost; the last column counts the full passes in each
row.
"""

from __future__ import annotations

import gc
import sys
import time

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

import envs
from sb3_murppo.scripts.cpu_steal import run_reporting_steal
from sb3_murppo.scripts.help import command_parser, count_error


def bench_parallel(scenario: str, agent_steps: int, track_sensing_table: bool = False) -> float:
    env = envs.parallel_env(scenario=scenario, track_sensing_table=track_sensing_table)
    rng = np.random.default_rng(0)
    m = env.config.n_uavs
    actions = [{a: rng.integers(0, 9, size=2) for a in env.possible_agents} for _ in range(100)]
    env.reset(seed=0)
    done, t, start = 0, 0, time.perf_counter()
    while done < agent_steps:
        if not env.agents:
            env.reset()
            t = 0
        env.step(actions[t])
        t += 1
        done += m
    return done / (time.perf_counter() - start)


def bench_vec(scenario: str, backend: str, n_envs: int, agent_steps: int, world_device: str | None = None,
              track_sensing_table: bool = False) -> float:
    venv = envs.make_vec_env(n_envs=n_envs, seed=0, scenario=scenario, track_sensing_table=track_sensing_table,
                             backend=backend, world_device=world_device)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 9, size=(100, venv.num_envs, 2))
    venv.reset()
    done, t, start = 0, 0, time.perf_counter()
    while done < agent_steps:
        venv.step(actions[t % 100])
        t += 1
        done += venv.num_envs
    rate = done / (time.perf_counter() - start)
    venv.close()
    return rate


def bench_world(scenario: str, n_copies: int, agent_steps: int, device: str | None) -> float:
    """Agent-steps/s of ``World.step`` and ``World.observations`` alone (no vec env, no infos), with resets."""
    from envs.arrays import to_numpy
    from envs.world import World

    world = World(envs.make_config(scenario=scenario, track_sensing_table=False), n_copies, device=device)
    world.seed(list(range(n_copies)))
    world.reset()
    rng = np.random.default_rng(0)
    m = world.n_uavs
    actions = rng.integers(0, 9, size=(100, 2, n_copies, m))
    done, t, start = 0, 0, time.perf_counter()
    while done < agent_steps:
        result = world.step(actions[t % 100, 0], actions[t % 100, 1])
        world.observations()
        finished = np.flatnonzero(to_numpy(result.truncated))
        if len(finished):
            world.reset(finished)
        t += 1
        done += n_copies * m
    return done / (time.perf_counter() - start)


STEP_PARTS = (
    ("move and safety rule (eqs. 4, 8-10)", "envs.world:World._resolve_moves"),
    ("beam test", "envs.world:beam_covers"),
    ("readings (eqs. 1, 11-13)", "envs.world:scan_readings"),
    ("reward terms (Table 3)", "envs.world:reward_components"),
    ("reward sum", "envs.world:reward_total"),
    ("estimates, with the trilateration", "envs.world:World._update_estimates"),
    ("  of which the trilateration (§4)", "envs.geometry:TrilaterationMemo.solve"),
    ("observations (§6)", "envs.world:World.observations"),
    ("resets", "envs.world:World.reset"),
    ("World.step, all of it", "envs.world:World.step"),
)
"""The parts of a batched step that ``--step-parts`` times: a label, and ``module:name`` of the function or method
the world calls for it."""


def bench_step_parts(scenario: str, n_copies: int, episodes: int) -> None:
    """Microseconds per step of each part of a ``n_copies``-copy batched step (``STEP_PARTS``), random actions,
    over ``episodes`` whole episodes of every copy: a timer is put around each part's function for the run and
    taken off after it. The timers cost a little each, so the parts add up to somewhat more than an untimed step."""
    import importlib

    seconds = dict.fromkeys([label for label, _ in STEP_PARTS], 0.0)
    originals = []
    for label, where in STEP_PARTS:
        module_name, _, path = where.partition(":")
        owner = importlib.import_module(module_name)
        *owners, name = path.split(".")
        for attribute in owners:
            owner = getattr(owner, attribute)
        function = getattr(owner, name)

        def timed(*args, _function=function, _label=label, **kwargs):
            start = time.perf_counter()
            try:
                return _function(*args, **kwargs)
            finally:
                seconds[_label] += time.perf_counter() - start

        originals.append((owner, name, function))
        setattr(owner, name, timed)
    try:
        venv = envs.make_vec_env(n_envs=n_copies, seed=0, scenario=scenario, track_sensing_table=False)
        actions = np.random.default_rng(0).integers(0, 9, size=(100, venv.num_envs, 2))
        venv.reset()
        for label in seconds:
            seconds[label] = 0.0
        steps = episodes * envs.make_config(scenario=scenario).max_steps
        start = time.perf_counter()
        for t in range(steps):
            venv.step(actions[t % 100])
        total = time.perf_counter() - start
    finally:
        for owner, name, function in originals:
            setattr(owner, name, function)
    per_step = {label: 1e6 * value / steps for label, value in seconds.items()}
    print(f"one step of {n_copies} batched copies on {scenario}, {episodes} episodes of random actions, "
          "timers around each part:")
    for label, value in per_step.items():
        print(f"  {label:<40}{value:>8.1f} µs")
    rest = 1e6 * total / steps - per_step["World.step, all of it"] - per_step["observations (§6)"] - per_step["resets"]
    print(f"  {'vec env, infos and monitor (the rest)':<40}{rest:>8.1f} µs")
    print(f"  {'the whole vec env step':<40}{1e6 * total / steps:>8.1f} µs", flush=True)


class StepTimer(VecEnvWrapper):
    """Seconds spent inside the wrapped vec env's ``step`` (for SuperSuit: SuperSuit, the adapter and the envs)."""

    def __init__(self, venv):
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions):
        start = time.perf_counter()
        self.venv.step_async(actions)
        self.seconds += time.perf_counter() - start

    def step_wait(self):
        start = time.perf_counter()
        result = self.venv.step_wait()
        self.seconds += time.perf_counter() - start
        return result


def bench_learned(scenario: str, backend: str, episodes: int) -> tuple[float, float, str]:
    """Wall seconds of ``learn`` with the learned MURPPO configuration, the vec env's share of them, and a
    hash of the trained parameters (equal hashes: both backends trained the same bits). On the batched
    backend it also prints how many trilateration problems the world was asked and how many it solved (the
    others were a copy's last problem again, ``geometry.TrilaterationMemo``)."""
    import hashlib

    import torch as th

    from sb3_murppo import MURPPO
    from sb3_murppo.zoo import algorithm_hyperparams

    th.set_num_threads(1)
    params = algorithm_hyperparams("murppo", learned=True)
    params.pop("n_timesteps", None)
    env_kwargs = {**params.pop("env_kwargs", {}), "scenario": scenario}
    n_envs = params.pop("n_envs", 1)
    venv = StepTimer(envs.make_vec_env(n_envs=n_envs, seed=0, backend=backend, **env_kwargs))
    model = MURPPO(env=venv, seed=0, verbose=0, **params)
    config = envs.make_config(**env_kwargs)
    start = time.perf_counter()
    model.learn(episodes * config.max_steps * config.n_uavs)
    total = time.perf_counter() - start
    world = getattr(venv.unwrapped, "world", None)
    if world is not None:
        asked = sum(memo.asked for memo in world.trilaterations)
        solved = sum(memo.solved for memo in world.trilaterations)
        print(f"trilateration problems in the {backend} run: {asked:,} asked, {solved:,} solved", flush=True)
    digest = hashlib.sha256()
    for tensor in model.policy.state_dict().values():
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return total, venv.seconds / total, digest.hexdigest()[:16]


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--scenario", default="paper", choices=envs.SCENARIOS, help="preset (default: paper)")
    parser.add_argument("--steps", type=int, default=30_000, help="agent-steps per row (default: 30000)")
    parser.add_argument("--episodes", type=int, default=20,
                        help="whole episodes of every copy in a batched row, at least (default: 20)")
    parser.add_argument("--copies", type=int, default=256, help="copies of the large vec env rows (default: 256)")
    parser.add_argument("--learn-episodes", type=int, default=200,
                        help="episodes of the learned-configuration runs, 0 to skip them (default: 200)")
    parser.add_argument("--learn-backends", nargs="+", default=list(envs.BACKENDS), choices=envs.BACKENDS,
                        help="backends of the learned-configuration runs (default: both)")
    parser.add_argument("--skip-rates", action="store_true", help="skip the agent-steps/s rows")
    parser.add_argument("--world-device", default=None,
                        help="also step the batched world on this torch device (cpu, cuda) with 8, --copies and 16 x "
                             "--copies copies, beside the numpy world with as many")
    parser.add_argument("--step-parts", action="store_true",
                        help="also time the parts of a --copies-copy batched step (the move, the readings, the "
                             "rewards, the trilateration, ...) over --episodes episodes")
    parser.add_argument("--sensing-table", action="store_true",
                        help="also the ParallelEnv and make_vec_env(8) with the sensing table on (the ParallelEnv's "
                             "default)")
    parser.add_argument("--freeze-gc", action="store_true",
                        help="gc.freeze() before the rows: the objects of the imports (torch, SB3) leave the garbage "
                             "collector's full passes")
    args = parser.parse_args(argv)
    if problem := count_error(args, "--steps", "--episodes", "--copies"):
        parser.error(problem)
    if args.freeze_gc:
        gc.freeze()
    if not args.skip_rates:
        config = envs.make_config(scenario=args.scenario)

        def row_steps(n_envs: int, episodes: int) -> int:  # whole episodes of every copy, their resets too
            return max(args.steps, episodes * config.max_steps * n_envs * config.n_uavs)

        episodes = f"{args.episodes} whole episode{'s' if args.episodes > 1 else ''}"
        print(f"scenario={args.scenario}, {args.steps} agent-steps per row (a batched row at least {episodes} of "
              f"T = {config.max_steps} steps, a SuperSuit row one), random actions, sensing table off")
        plain = 0.0

        def row(label: str, measure, *arguments, **keywords) -> None:  # its rate, ratio and full gc passes
            nonlocal plain
            passes = gc.get_stats()[2]["collections"]
            rate = measure(*arguments, **keywords)
            passes = gc.get_stats()[2]["collections"] - passes
            plain = plain or rate
            print(f"{label:<42}{rate:>14,.0f}{rate / plain:>15.1f}{passes:>17}", flush=True)

        print(f"{'what':<42}{'agent-steps/s':>14}{'x ParallelEnv':>15}{'full gc passes':>17}")
        row("ParallelEnv (1 copy)", bench_parallel, args.scenario, args.steps)
        if args.sensing_table:
            row("ParallelEnv (1 copy), sensing table on", bench_parallel, args.scenario, args.steps, True)
            row("make_vec_env(8), sensing table on", bench_vec, args.scenario, "batched", 8,
                row_steps(8, args.episodes), track_sensing_table=True)
        for backend in envs.BACKENDS:
            for n_envs in (8, args.copies):
                steps = row_steps(n_envs, args.episodes if backend == "batched" else 1)
                row(f"make_vec_env({n_envs}, backend={backend})", bench_vec, args.scenario, backend, n_envs, steps)
        if args.world_device is not None:
            for n_envs in (8, args.copies, 16 * args.copies):
                steps = row_steps(n_envs, args.episodes)
                for device in (None, args.world_device):
                    row(f"make_vec_env({n_envs}, world_device={device})", bench_vec, args.scenario, "batched",
                        n_envs, steps, world_device=device)
                for device in (None, args.world_device):
                    row(f"World({n_envs}, device={device}).step alone", bench_world, args.scenario, n_envs, steps,
                        device)
    if args.step_parts:
        bench_step_parts(args.scenario, args.copies, args.episodes)
    if args.learn_episodes > 0:
        walls = {}
        for backend in dict.fromkeys(args.learn_backends):
            wall, share, params = bench_learned(args.scenario, backend, args.learn_episodes)
            walls[backend] = wall
            print(f"learned MURPPO, {args.learn_episodes} episodes, {backend:<9}: learn {wall:7.1f} s, "
                  f"vec env step {100 * share:4.1f} % of it, parameters {params}", flush=True)
        if len(walls) == 2:
            print(f"wall time batched / supersuit: {walls['batched'] / walls['supersuit']:.2f}")


if __name__ == "__main__":
    sys.exit(run_reporting_steal(main))
