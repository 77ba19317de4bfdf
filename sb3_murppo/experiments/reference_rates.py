"""Localization rate of the reference policies on every preset (docs/model.md §5 and 8).

    python -m sb3_murppo.experiments.reference_rates [--episodes 200] [--markdown]

Episode k is seeded k for every policy and preset, the same episodes ``enjoy.py --seed 0``
scores. Prints mean ± 95 % confidence interval (t distribution over episodes).
"""

from __future__ import annotations

import numpy as np

import envs
from envs.reference_policies import POLICIES, make_reference_policy
from sb3_murppo.evaluation.episodes import evaluate_team
from sb3_murppo.evaluation.intervals import mean_confidence_interval
from sb3_murppo.scripts.help import command_parser


def main() -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args()
    rows = []
    for scenario in envs.SCENARIOS:
        env = envs.RadiationSearchEnv(scenario=scenario, track_sensing_table=False)
        for name in POLICIES:
            policy = make_reference_policy(name, env, **({"seed": 0} if name == "random" else {}))
            metrics = evaluate_team(env, policy, args.episodes, seed=0)
            mean, half = mean_confidence_interval(np.array(metrics["localization_rate_per_episode"]))
            rows.append((scenario, name, mean, half, metrics["episodes_localized"], metrics["localization_error"]))
    if args.markdown:
        print("| scenario | policy | localization rate (mean ± 95 % CI) | episodes localized | mean error (m) |")
        print("|---|---|---|---|---|")
        for scenario, name, mean, half, localized, error in rows:
            err = "–" if error is None else f"{error:.2f}"
            print(f"| {scenario} | {name} | {mean:.3f} ± {half:.3f} | {localized}/{args.episodes} | {err} |")
    else:
        for scenario, name, mean, half, localized, error in rows:
            print(f"{scenario:<6} {name:<7} rate {mean:.3f} ± {half:.3f}  localized {localized}/{args.episodes}  "
                  f"error {error}")


if __name__ == "__main__":
    main()
