"""Agent-steps per second of the radiation-search env (issue 2, point 7).

    python benchmarks/bench_env.py [--scenario paper] [--steps 20000]

Prints the raw ParallelEnv and ``make_vec_env`` with 1 and 8 copies, with the sensing
table on and off, all measured in this one run on this machine. Random actions, fixed
seed; episodes of T = 100 steps with automatic resets (their cost included).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import envs


def bench_parallel(scenario: str, track: bool, agent_steps: int) -> float:
    env = envs.parallel_env(scenario=scenario, track_sensing_table=track)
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


def bench_vec(scenario: str, track: bool, n_envs: int, agent_steps: int) -> float:
    venv = envs.make_vec_env(n_envs=n_envs, seed=0, scenario=scenario, track_sensing_table=track)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper", choices=envs.SCENARIOS)
    parser.add_argument("--steps", type=int, default=30_000, help="agent-steps per measurement")
    args = parser.parse_args()
    print(f"scenario={args.scenario}, {args.steps} agent-steps per row, random actions")
    print(f"{'what':<28}{'sensing table':>15}{'agent-steps/s':>16}")
    for track in (False, True):
        label = "on" if track else "off"
        print(f"{'raw ParallelEnv':<28}{label:>15}{bench_parallel(args.scenario, track, args.steps):>16,.0f}")
        for n_envs in (1, 8):
            rate = bench_vec(args.scenario, track, n_envs, args.steps)
            print(f"{f'make_vec_env(n_envs={n_envs})':<28}{label:>15}{rate:>16,.0f}")


if __name__ == "__main__":
    main()
