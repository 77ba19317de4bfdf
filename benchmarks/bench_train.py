"""Training throughput: MURPPO vs the plain SB3 ways of training a UAV team.

    python benchmarks/bench_train.py [--teams 3 6 12 24] [--copies 2] [--iterations 3] [--repeats 3]

For each team size m, on the same per-agent vec env (``envs.make_vec_env``, ``paper``
scenario, sensing table off) and the same sample budget (``iterations × n_steps × copies × m``
agent-samples), with 64-64 networks and the same epochs and minibatch size per UAV:

(a) MURPPO (independent per-UAV networks, batched);
(b) SB3's ``PPO`` with parameter sharing over the same SuperSuit vec env (the PettingZoo tutorial way);
(c) one SB3 ``PPO`` model per UAV, stepped in lockstep on the de-interleaved slots.

Prints agent-samples per second, rollout and update seconds, and the time-per-sample
ratios a/b and a/c; all rows measured in this one run, one torch thread. Shared machines
are noisy, so each method is measured ``--repeats`` times, the methods taking turns
(a, b, c, a, b, c, ...), and every figure printed is the median over the repeats.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv

import envs
from sb3_murppo import MURPPO
from sb3_murppo.scripts.cpu_steal import run_reporting_steal
from sb3_murppo.scripts.help import command_parser, count_error


class RolloutTimer(BaseCallback):
    """Seconds spent collecting rollouts (the rest of ``learn`` is the update)."""

    def __init__(self):
        super().__init__()
        self.rollout_seconds = 0.0
        self._start = 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.rollout_seconds += time.perf_counter() - self._start

    def _on_step(self) -> bool:
        return True


class SpacesOnly(VecEnv):
    """Spaces and a slot count for building an SB3 model that is stepped by hand."""

    def __init__(self, num_envs, observation_space, action_space):
        super().__init__(num_envs, observation_space, action_space)

    def reset(self):
        raise NotImplementedError

    def step_async(self, actions):
        raise NotImplementedError

    def step_wait(self):
        raise NotImplementedError

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [None for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        pass

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return []

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]


def timed_learn(model, samples: int) -> tuple[float, float]:
    timer = RolloutTimer()
    start = time.perf_counter()
    model.learn(samples, callback=timer)
    total = time.perf_counter() - start
    return timer.rollout_seconds, total - timer.rollout_seconds


def bench_murppo(m, copies, n_steps, n_epochs, batch, iterations, seed=0):
    venv = envs.make_vec_env(n_envs=copies, seed=seed, n_uavs=m, track_sensing_table=False)
    model = MURPPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch, n_epochs=n_epochs, seed=seed,
                   policy_kwargs=dict(net_arch=[64, 64]))
    return timed_learn(model, iterations * n_steps * venv.num_envs)


def bench_shared_ppo(m, copies, n_steps, n_epochs, batch, iterations, seed=0):
    venv = envs.make_vec_env(n_envs=copies, seed=seed, n_uavs=m, track_sensing_table=False)
    # the same samples per gradient step as MURPPO: batch per UAV × m UAVs
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch * m, n_epochs=n_epochs, gamma=0.9,
                seed=seed, policy_kwargs=dict(net_arch=[64, 64]))
    return timed_learn(model, iterations * n_steps * venv.num_envs)


def bench_separate_ppo(m, copies, n_steps, n_epochs, batch, iterations, seed=0):
    """m SB3 PPO models, each on its UAV's slots, stepped together by hand."""
    venv = envs.make_vec_env(n_envs=copies, seed=seed, n_uavs=m, track_sensing_table=False)
    stub = SpacesOnly(copies, venv.observation_space, venv.action_space)
    models = [PPO("MlpPolicy", stub, n_steps=n_steps, batch_size=batch, n_epochs=n_epochs, gamma=0.9, seed=seed + i,
                  policy_kwargs=dict(net_arch=[64, 64])) for i in range(m)]
    from stable_baselines3.common.logger import configure

    for model in models:
        model.set_logger(configure(None, []))
    slots = [np.arange(i, venv.num_envs, m) for i in range(m)]
    obs = venv.reset()
    starts = np.ones(venv.num_envs, dtype=bool)
    rollout = update = 0.0
    for _ in range(iterations):
        t0 = time.perf_counter()
        for model in models:
            model.rollout_buffer.reset()
        for _ in range(n_steps):
            actions = np.zeros((venv.num_envs, 2), dtype=np.int64)
            outputs = []
            for model, idx in zip(models, slots):
                with th.no_grad():
                    a, v, lp = model.policy(obs_as_tensor(obs[idx], model.device))
                actions[idx] = a.numpy()
                outputs.append((a.numpy(), v, lp))
            new_obs, rewards, dones, _ = venv.step(actions)
            for model, idx, (a, v, lp) in zip(models, slots, outputs):
                model.rollout_buffer.add(obs[idx], a, rewards[idx], starts[idx], v, lp)
            obs, starts = new_obs, dones
        for model, idx in zip(models, slots):
            with th.no_grad():
                values = model.policy.predict_values(obs_as_tensor(obs[idx], model.device))
            model.rollout_buffer.compute_returns_and_advantage(last_values=values, dones=starts[idx])
        t1 = time.perf_counter()
        for model in models:
            model.train()
        t2 = time.perf_counter()
        rollout += t1 - t0
        update += t2 - t1
    return rollout, update


def main() -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--teams", type=int, nargs="+", default=[3, 6, 12, 24])
    parser.add_argument("--copies", type=int, default=2)
    parser.add_argument("--n-steps", type=int, default=100)
    parser.add_argument("--n-epochs", type=int, default=4)
    parser.add_argument("--batch-size", type=int, default=100, help="minibatch samples per UAV")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3, help="measurements per method; medians are printed")
    args = parser.parse_args()
    if problem := count_error(args, "--copies", "--n-steps", "--n-epochs", "--batch-size", "--iterations", "--repeats",
                              "--teams"):
        parser.error(problem)
    th.set_num_threads(1)
    print(f"copies={args.copies} n_steps={args.n_steps} n_epochs={args.n_epochs} batch/UAV={args.batch_size} "
          f"iterations={args.iterations} repeats={args.repeats} (medians); one torch thread")
    print(f"{'m':>3} {'method':<22}{'samples':>9}{'rollout s':>11}{'update s':>10}{'samples/s':>11}"
          f"{'µs/sample':>11}")
    per_sample = {}
    methods = (("(a) MURPPO", bench_murppo), ("(b) PPO, shared", bench_shared_ppo),
               ("(c) PPO per UAV", bench_separate_ppo))
    for m in args.teams:
        samples = args.iterations * args.n_steps * args.copies * m
        timings: dict[str, list[tuple[float, float]]] = {name: [] for name, _ in methods}
        for _ in range(args.repeats):  # the methods take turns, so a slow spell of the machine hits all of them
            for name, fn in methods:
                timings[name].append(fn(m, args.copies, args.n_steps, args.n_epochs, args.batch_size,
                                        args.iterations))
        for name, _ in methods:
            rollout = float(np.median([r for r, _ in timings[name]]))
            update = float(np.median([u for _, u in timings[name]]))
            total = float(np.median([r + u for r, u in timings[name]]))
            per_sample[(m, name[:3])] = total / samples
            print(f"{m:>3} {name:<22}{samples:>9}{rollout:>11.2f}{update:>10.2f}{samples / total:>11,.0f}"
                  f"{1e6 * total / samples:>11.1f}")
        a, b, c = per_sample[(m, "(a)")], per_sample[(m, "(b)")], per_sample[(m, "(c)")]
        print(f"{m:>3} time/sample ratios: a/b = {a / b:.2f}, a/c = {a / c:.2f} (c is {c / a:.2f}x slower than a)")
    if 3 in args.teams and 24 in args.teams:
        print(f"MURPPO time/sample at m=24 vs m=3: {per_sample[(24, '(a)')] / per_sample[(3, '(a)')]:.2f}")


if __name__ == "__main__":
    sys.exit(run_reporting_steal(main))
