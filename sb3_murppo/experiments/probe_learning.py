"""One training run with overrides, scored at ε = 0: the probe behind docs/learning.md's "What we tried" table.

    python -m sb3_murppo.experiments.probe_learning --tag NAME [--algo murppo] [--scenario paper] [--episodes 1000]
        [--seed 0] [--config PATH] [--params "{'key': value}"] [--env "{'field': value}"] [--eval 200]
        [--save PATH]

Trains from ``hyperparams/<algo>.yml`` (or ``--config``, e.g. a learned YAML) with ``--params``
(constructor overrides, a Python dict literal) and ``--env`` (env config overrides), then scores the
final model greedy and sampled on ``--eval`` fixed episodes (seeds 10000..). With a warm start the
start (after cloning, before reinforcement learning) is scored on the same episodes. Prints one JSON
line: the training rate over the last 300 episodes (at the run's own ε), the two evaluation rates,
and the training curve in blocks of 100 episodes.
"""

from __future__ import annotations

import ast
import json
import sys
import time
from pathlib import Path

import numpy as np

import envs
from envs.config import message_line
from sb3_murppo.evaluation.episodes import EVALUATION_SEED as EVAL_SEED
from sb3_murppo.scripts.help import command_parser, count_error, run_command


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("--tag", default="run")
    parser.add_argument("--algo", default="murppo")
    parser.add_argument("--scenario", default="paper", choices=list(envs.SCENARIOS))
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", default=None, help="a hyperparameter YAML (default hyperparams/<algo>.yml)")
    parser.add_argument("--params", default="{}", help="constructor overrides, a Python dict literal")
    parser.add_argument("--env", default="{}", help="env config overrides, a Python dict literal")
    parser.add_argument("--eval", type=int, default=200, help="evaluation episodes")
    parser.add_argument("--save", default=None, help="save the final model here")
    args = parser.parse_args(argv)
    import torch as th

    from sb3_murppo import ALGOS
    from sb3_murppo.common.files import ensure_writable
    from sb3_murppo.evaluation.episodes import evaluate_team, model_policy
    from sb3_murppo.zoo import algorithm_hyperparams, override_names

    th.set_num_threads(1)
    if args.algo not in ALGOS:
        parser.error(f"--algo {args.algo}: allowed are {sorted(ALGOS)}")
    if problem := count_error(args, "--episodes", "--eval"):
        parser.error(problem)
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: an integer >= 0")
    if args.config is not None and not Path(args.config).is_file():
        parser.error(f"--config {args.config}: no such YAML file")
    try:
        params_override, env_override = ast.literal_eval(args.params), ast.literal_eval(args.env)
    except (ValueError, SyntaxError) as error:
        parser.error(f"--params/--env must be Python dict literals: {error}")
    if not isinstance(params_override, dict) or not isinstance(env_override, dict):
        parser.error("--params/--env must be Python dict literals, e.g. \"{'n_epochs': 4}\"")
    try:  # every check before the training: the file, the fields, the constructor's arguments, --save
        params = algorithm_hyperparams(args.config or args.algo)
        params.update(params_override)
        env_kwargs = {**params.pop("env_kwargs", {}), "scenario": args.scenario, **env_override}
        n_envs = params.pop("n_envs", 1)
        params.pop("n_timesteps", None)
        allowed = override_names(ALGOS[args.algo])
        unknown = sorted(set(params) - allowed)
        if unknown:
            raise ValueError(f"--params: unknown hyperparameter(s) {unknown} for --algo {args.algo}: allowed are "
                             f"{sorted(allowed)}")
        config = envs.make_config(**env_kwargs)
        venv = envs.make_vec_env(n_envs=n_envs, seed=args.seed, **env_kwargs)
        model = ALGOS[args.algo](env=venv, seed=args.seed, verbose=0, **params)
        if args.save:
            ensure_writable(Path(args.save).resolve().parent)
    except (ValueError, TypeError, FileNotFoundError) as error:
        parser.error(message_line(error))
    except OSError as error:
        parser.error(f"--save {args.save}: its folder cannot be written ({error.strerror})")
    eval_env = envs.RadiationSearchEnv(**{**env_kwargs, "track_sensing_table": False})

    def score(deterministic: bool) -> float:
        policy = model_policy(model, eval_env, deterministic)
        return round(evaluate_team(eval_env, policy, args.eval, EVAL_SEED)["localization_rate"], 3)

    start = {}
    if params.get("warm_start") is not None:
        model.run_warm_start()
        start = {"start_greedy": score(True), "start_sampled": score(False)}
    began = time.time()
    model.learn(args.episodes * config.max_steps * config.n_uavs)
    history = model.team_stats.history
    rates = [h["localization_rate"] for h in history]
    result = {"tag": args.tag, "scenario": args.scenario, "seed": args.seed, "episodes": args.episodes,
              "train_s": round(time.time() - began), "last300": round(float(np.mean(rates[-300:])), 3),
              "greedy": score(True), "sampled": score(False), **start,
              "curve": [round(float(np.mean(rates[i:i + 100])), 3) for i in range(0, len(rates), 100)]}
    print(json.dumps(result), flush=True)
    if args.save:
        model.save(args.save)
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "probe_learning.py"))
