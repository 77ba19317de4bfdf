"""Evaluation speed: the batched evaluation against a loop that calls ``model.predict`` at every step.

    python benchmarks/bench_eval.py [--model PATH] [--episodes 100] [--scenario paper]

Both loops play the same model on the same episodes (seeds 500000.., the protocol's), greedy and sampled,
in this one run on this machine, so the ratio compares like with like:

* **predict loop**: a ParallelEnv episode after episode, one ``model.predict`` per step for the team (the
  GRU state passed along), the way an SB3 user writes it;
* **batched**: ``sb3_murppo.evaluation.episodes.model_episodes``, every episode a copy of one batched world,
  one forward pass per step for all of them.

It prints milliseconds per episode, the ratio, and both loops' mean localization rates (greedy, they are
the same episodes; sampled, the predict loop draws from torch's generator and the batched one from each
episode's own stream, so the rates agree in law only).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch as th

import envs
from sb3_murppo.evaluation import protocol
from sb3_murppo.evaluation.episodes import model_episodes
from sb3_murppo.scripts.cpu_steal import run_reporting_steal
from sb3_murppo.scripts.help import command_parser, count_error

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MODEL = ROOT / "docs/results/paper-memory/models/murppo-learned_seed0.zip"


def predict_loop(model, env, seeds: list[int], deterministic: bool) -> list[float]:
    """Localization rate per episode, one ``model.predict`` per step."""
    th.manual_seed(0)
    rates = []
    for seed in seeds:
        observations, infos = env.reset(seed=seed)
        state = None
        while env.agents:
            batch = np.stack([observations[a] for a in env.possible_agents])
            actions, state = model.predict(batch, state=state, deterministic=deterministic)
            observations, _, _, _, infos = env.step({a: actions[i] for i, a in enumerate(env.possible_agents)})
        rates.append(infos[env.possible_agents[0]]["episode_localization_rate"])
    return rates


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--model", default=str(DEFAULT_MODEL), help="a saved model (.zip) of any algorithm")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per loop and mode")
    parser.add_argument("--scenario", default=None, choices=list(envs.SCENARIOS),
                        help="scenario preset (default: the model's own)")
    args = parser.parse_args(argv)
    if problem := count_error(args, "--episodes"):
        parser.error(problem)
    th.set_num_threads(1)
    th.distributions.Distribution.set_default_validate_args(False)  # as the protocol's workers
    model = protocol.load_model(args.model)
    kwargs = {**protocol.model_env_kwargs(args.model), "track_sensing_table": False}
    if args.scenario:
        kwargs["scenario"] = args.scenario
    env = envs.RadiationSearchEnv(**kwargs)
    seeds = [protocol.EPISODE_SEED + k for k in range(args.episodes)]
    print(f"model {args.model}, scenario {env.config.scenario}, m = {env.config.n_uavs}, {args.episodes} episodes, "
          f"T = {env.config.max_steps}, one torch thread")
    print(f"{'mode':8s} {'predict loop ms/ep':>19s} {'batched ms/ep':>14s} {'ratio':>7s} {'rate loop':>10s} "
          f"{'rate batched':>13s}")
    for mode in ("greedy", "sampled"):
        deterministic = mode == "greedy"
        start = time.perf_counter()
        loop_rates = predict_loop(model, env, seeds, deterministic)
        loop_time = time.perf_counter() - start
        start = time.perf_counter()
        batched = model_episodes(model, env.config, seeds, deterministic)
        batched_time = time.perf_counter() - start
        batched_rate = float(np.mean([e["localization_rate"] for e in batched]))
        print(f"{mode:8s} {loop_time / args.episodes * 1e3:19.1f} {batched_time / args.episodes * 1e3:14.2f} "
              f"{loop_time / batched_time:6.1f}x {np.mean(loop_rates):10.4f} {batched_rate:13.4f}")


if __name__ == "__main__":
    sys.exit(run_reporting_steal(main))
