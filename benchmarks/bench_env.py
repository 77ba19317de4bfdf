"""Agent-steps per second of the radiation-search env (issue 2, point 7).

    python benchmarks/bench_env.py [--scenario paper] [--steps 20000]

Prints the raw ParallelEnv and ``make_vec_env`` with 1 and 8 copies, with the sensing
table on and off, all measured in this one run on this machine. Random actions, fixed
seed; episodes of T = 100 steps with automatic resets (their cost included). Last, the
time per sample of MURPPO training (``hyperparams/murppo.yml``'s settings, 4 copies,
sensing table off) and the share of that time spent in the vec env's ``step``, timed inside
the same training run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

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


class StepTimer(VecEnvWrapper):
    """Seconds spent inside the wrapped vec env's ``step`` (SuperSuit, the adapter and the env)."""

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


def bench_murppo(scenario: str, agent_steps: int) -> tuple[float, float]:
    """Agent-samples per second of MURPPO's ``learn`` (rollouts and updates), and the share of that
    time spent in the vec env's ``step``, both from the same run (so a slow spell of a shared machine
    moves the two together)."""
    import torch as th

    from sb3_murppo import MURPPO

    th.set_num_threads(1)
    venv = StepTimer(envs.make_vec_env(n_envs=4, seed=0, scenario=scenario, track_sensing_table=False))
    model = MURPPO("MlpPolicy", venv, n_steps=100, batch_size=100, n_epochs=10, seed=0)
    start = time.perf_counter()
    model.learn(agent_steps)
    total = time.perf_counter() - start
    return model.num_timesteps / total, venv.seconds / total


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
    train_rate, env_share = bench_murppo(args.scenario, max(args.steps, 2400))
    print(f"{'MURPPO learn (n_envs=4)':<28}{'off':>15}{train_rate:>16,.0f}")
    print(f"share of MURPPO's learn time spent in the vec env's step (same run): {100 * env_share:.1f} %")


if __name__ == "__main__":
    main()
