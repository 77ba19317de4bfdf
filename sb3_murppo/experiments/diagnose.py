"""Where a team loses time: per-UAV first detection, UAVs that never detect, and the scan's coverage.

    python -m sb3_murppo.experiments.diagnose POLICY [POLICY ...] [--scenario paper] [--episodes 60] [--seed 10000]
        [--mode greedy|sampled]

A POLICY is what ``sb3-murppo evaluate`` takes (``random``, ``sweep``, ``oracle``, a model ``.zip``, a
run folder, or ``NAME=PATH[,PATH...]``); a model plays in an env with its own observation options
(``scan_memory``). Every policy plays the same episodes (seeds ``--seed``..). Prints one line per policy
(and per model of a multi-model policy): the localization rate, the mean step of each UAV's first
detection (over the UAVs that detect), the fraction of UAVs that never detect in the episode (one such UAV
costs the whole episode, as localization needs three at once), the fraction of hovering moves, and the
distinct headings a UAV scans before its first detection. This is the diagnosis behind docs/learning.md's
"What the from-scratch team got wrong".
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import envs
from sb3_murppo.evaluation.episodes import EVALUATION_SEED
from sb3_murppo.scripts.help import command_parser, count_error, run_command
from sb3_murppo.zoo_arguments import ListOnce


def diagnose(env, policy, episodes: int, seed: int) -> dict[str, float]:
    """The figures of the module docstring for ``policy`` over ``episodes`` episodes of ``env``."""
    from envs.contract import HOVER

    rates, firsts, never, hovering, coverage = [], [], [], [], []
    for k in range(episodes):
        observations, _ = env.reset(seed=seed + k)
        if hasattr(policy, "reset"):
            policy.reset()
        first = dict.fromkeys(env.possible_agents)
        scanned: dict[str, set] = {agent: set() for agent in env.possible_agents}
        while env.agents:
            actions = policy(observations)
            hovering += [int(action[0]) == HOVER for action in actions.values()]
            observations, _, _, _, infos = env.step(actions)
            for agent in env.possible_agents:
                if first[agent] is None:
                    if infos[agent]["scan"]:
                        scanned[agent].add(infos[agent]["scan"])
                    if infos[agent]["detected"]:
                        first[agent] = env.time_step
        rates.append(infos[env.possible_agents[0]]["episode_localization_rate"])
        firsts += [step for step in first.values() if step is not None]
        never += [step is None for step in first.values()]
        coverage += [len(scanned[agent]) for agent in env.possible_agents]
    return {"localization_rate": float(np.mean(rates)),
            "first_detection_step": float(np.mean(firsts)) if firsts else float("nan"),
            "never_detecting_uavs": float(np.mean(never)), "hover_fraction": float(np.mean(hovering)),
            "headings_before_first_detection": float(np.mean(coverage))}


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("policies", nargs="+", action=ListOnce, metavar="POLICY")
    parser.add_argument("--scenario", default="paper", choices=list(envs.SCENARIOS))
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--seed", type=int, default=EVALUATION_SEED, help="seed of the first episode")
    parser.add_argument("--mode", default="greedy", choices=["greedy", "sampled"], help="how a model acts")
    args = parser.parse_args(argv)
    if problem := count_error(args, "--episodes"):
        parser.error(problem)
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: an integer >= 0 (episode k is seeded seed + k)")
    import torch as th

    from envs.reference_policies import make_reference_policy
    from sb3_murppo.evaluation import protocol
    from sb3_murppo.evaluation.episodes import model_policy

    try:
        specs = [protocol.parse_policy(p) for p in args.policies]
    except ValueError as error:
        parser.error(str(error))
    th.set_num_threads(1)
    print(f"{'policy':<40}{'rate':>7}{'first detection':>17}{'never detect':>14}{'hover':>8}{'headings':>10}")
    for spec in specs:
        for path in spec.paths or (None,):
            if path is None:
                env = envs.RadiationSearchEnv(scenario=args.scenario, track_sensing_table=False)
                policy = make_reference_policy(spec.name, env, **({"seed": 0} if spec.name == "random" else {}))
                label = spec.name
            else:
                env_kwargs = {**protocol.model_env_kwargs(path), "scenario": args.scenario,
                              "track_sensing_table": False}
                env = envs.RadiationSearchEnv(**env_kwargs)
                policy = model_policy(protocol.load_model(path), env, deterministic=args.mode == "greedy")
                label = f"{spec.name}:{Path(path).stem} ({args.mode})"
            row = diagnose(env, policy, args.episodes, args.seed)
            print(f"{label:<40}{row['localization_rate']:>7.3f}{row['first_detection_step']:>17.1f}"
                  f"{row['never_detecting_uavs']:>14.3f}{row['hover_fraction']:>8.3f}"
                  f"{row['headings_before_first_detection']:>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "diagnose.py"))
