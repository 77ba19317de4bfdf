"""Localization rate of the reference policies on every preset (docs/model.md §5 and 8).

    python -m sb3_murppo.experiments.reference_rates [--episodes 200] [--scenarios paper easy hard]
        [--n-sectors 8 ...] [--policies random sweep bayes oracle] [--bayes-own-readings] [--markdown]

``--bayes-own-readings`` adds ``bayes-own``: bayes with a posterior per UAV from its own readings only,
the information a per-UAV policy has (docs/model.md §8.1).

Episode k is seeded k for every policy and preset, the same episodes ``enjoy.py --seed 0``
scores. Prints mean ± 95 % confidence interval (t distribution over episodes).
"""

from __future__ import annotations

import sys

import numpy as np

import envs
from envs.reference_policies import POLICIES, make_reference_policy
from sb3_murppo.evaluation.episodes import evaluate_team
from sb3_murppo.evaluation.intervals import format_interval, mean_confidence_interval
from sb3_murppo.scripts.help import command_parser, count_error, run_command
from sb3_murppo.zoo_arguments import ListOnce


def error_text(error: float | None) -> str:
    """The mean trilateration error in metres, or a dash where no step was localized."""
    return "–" if error is None else f"{error:.2f}"


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--scenarios", nargs="+", action=ListOnce, default=list(envs.SCENARIOS),
                        choices=list(envs.SCENARIOS))
    parser.add_argument("--n-sectors", nargs="+", action=ListOnce, type=int, default=[8], metavar="N",
                        help="scanner sector counts (the config's n_sectors), one row block each")
    parser.add_argument("--policies", nargs="+", action=ListOnce, default=list(POLICIES), choices=list(POLICIES))
    parser.add_argument("--bayes-own-readings", action="store_true",
                        help="also bayes-own: a posterior per UAV from its own readings only")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args(argv)
    if problem := count_error(args, "--episodes"):
        parser.error(problem)
    rows = []
    for scenario in args.scenarios:
        for n_sectors in args.n_sectors:
            try:
                env = envs.RadiationSearchEnv(scenario=scenario, track_sensing_table=False, n_sectors=n_sectors)
            except ValueError as error:
                parser.error(str(error))
            variants = [(name, name, {"seed": 0} if name == "random" else {}) for name in args.policies]
            if args.bayes_own_readings:
                variants.append(("bayes-own", "bayes", {"own_readings": True}))
            for name, reference, kwargs in variants:
                policy = make_reference_policy(reference, env, **kwargs)
                metrics = evaluate_team(env, policy, args.episodes, seed=0)
                mean, half = mean_confidence_interval(np.array(metrics["localization_rate_per_episode"]))
                rows.append((scenario, n_sectors, name, mean, half, metrics["episodes_localized"],
                             metrics["localization_error"]))
    if args.markdown:
        print("| scenario | sectors | policy | localization rate (mean ± 95 % CI) | episodes localized "
              "| mean error (m) |")
        print("|---|---|---|---|---|---|")
        for scenario, n_sectors, name, mean, half, localized, error in rows:
            print(f"| {scenario} | {n_sectors} | {name} | {format_interval(mean, half)} | "
                  f"{localized}/{args.episodes} | {error_text(error)} |")
    else:
        for scenario, n_sectors, name, mean, half, localized, error in rows:
            print(f"{scenario:<6} {n_sectors:>2} sectors {name:<7} rate {format_interval(mean, half)}  "
                  f"localized {localized}/{args.episodes}  error {error_text(error)} m")


if __name__ == "__main__":
    sys.exit(run_command(main, "reference_rates.py"))
