"""Is every stacked seed its lone run, bit for bit, on configurations no test names?

    python benchmarks/stacked_equality.py [--cases 40] [--seed 0] [--threads 2]

Draws ``--cases`` small configurations from a generator seeded with ``--seed``: MURPPO or IPPO, a team of
1, 2, 3, 4, 6 or 8 UAVs, the ``paper``, ``hard``, ``multi`` or ``easy`` scenario on a city of its own,
2 or 3 seeds, 1 to 3 copies per seed, minibatches of 5 to 40 samples (T = 20, 20 steps per rollout, 2
epochs, two updates). Each draw trains its seeds stacked (``sb3_murppo.common.learning.stacked_seeds``)
and each seed alone, with ``--threads`` torch threads, and compares their final parameters and Adam's
state. Prints every seed whose stacked run is not its lone run, with the tensors that differ, and a
summary; exits 1 if any differs. docs/architecture.md ("Seeds stacked") says what earlier sweeps found.
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np
import torch as th

from envs.config import counted
from sb3_murppo.scripts.help import command_parser, count_error

TEAM_SIZES = (1, 2, 3, 4, 6, 8)
SCENARIOS = ("paper", "hard", "multi", "easy")
MINIBATCH_SIZES = (5, 7, 10, 13, 20, 25, 40)


def draw_case(rng: np.random.Generator) -> dict:
    """One configuration: the algorithm, the env's options, the seeds, the copies and the hyperparameters."""
    return {"algo": str(rng.choice(["murppo", "ippo"])),
            "env_kwargs": {"scenario": str(rng.choice(SCENARIOS)), "n_uavs": int(rng.choice(TEAM_SIZES)),
                           "max_steps": 20, "city_seed": int(rng.integers(10**6)), "track_sensing_table": False},
            "seeds": [int(seed) for seed in rng.choice(1000, size=int(rng.integers(2, 4)), replace=False)],
            "n_envs": int(rng.integers(1, 4)),
            "hyperparams": {"n_steps": 20, "batch_size": int(rng.choice(MINIBATCH_SIZES)), "n_epochs": 2}}


def differing_tensors(lone, stacked) -> list[str]:
    """The names of the parameters and Adam state entries in which ``stacked`` is not ``lone``, bit for bit."""
    lone_state, stacked_state = lone.policy.state_dict(), stacked.policy.state_dict()
    names = [name for name in lone_state if not th.equal(lone_state[name], stacked_state[name])]
    lone_optimizer, stacked_optimizer = lone.policy.optimizer.state_dict(), stacked.policy.optimizer.state_dict()
    names += [f"adam[{index}].{key}" for index, state in lone_optimizer["state"].items() for key, value in state.items()
              if not th.equal(value, stacked_optimizer["state"][index][key])]
    return names


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("--cases", type=int, default=40, help="configurations to draw")
    parser.add_argument("--seed", type=int, default=0, help="the generator that draws them")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (the CLI's default is 1)")
    args = parser.parse_args(argv)
    if problem := count_error(args, "--cases", "--threads"):
        parser.error(problem)
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: an integer >= 0")
    import envs
    from sb3_murppo import ALGOS
    from sb3_murppo.common.learning.stacked_seeds import train_stacked_seeds

    warnings.filterwarnings("ignore", "n_uavs=")  # a team under 3 trains with the config's warning
    th.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    compared, apart, start = 0, 0, time.perf_counter()
    for number in range(1, args.cases + 1):
        case = draw_case(rng)
        algorithm = ALGOS[case["algo"]]
        # two rollouts and updates of every seed (a run's timesteps count its UAVs' steps)
        timesteps = 2 * case["hyperparams"]["n_steps"] * case["n_envs"] * case["env_kwargs"]["n_uavs"]
        models = train_stacked_seeds(algorithm, case["seeds"], timesteps, n_envs=case["n_envs"],
                                     env_kwargs=case["env_kwargs"], **case["hyperparams"])
        for seed, stacked in zip(case["seeds"], models):
            lone = algorithm("MlpPolicy", envs.make_vec_env(n_envs=case["n_envs"], seed=seed, **case["env_kwargs"]),
                             seed=seed, **case["hyperparams"]).learn(timesteps)
            names = differing_tensors(lone, stacked)
            compared += 1
            if names:
                apart += 1
                print(f"case {number}: seed {seed} of {case} differs in {names}")
        print(f"case {number}/{args.cases} done ({compared} seeds compared, {apart} apart)", file=sys.stderr)
    print(f"{compared} stacked seeds in {counted(args.cases, 'configuration')} (--seed {args.seed}, "
          f"{counted(args.threads, 'torch thread')}) compared with their lone runs: {apart} not bit-equal "
          f"({time.perf_counter() - start:.0f} s)")
    return 1 if apart else 0


if __name__ == "__main__":
    sys.exit(main())
