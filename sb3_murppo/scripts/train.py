"""Train a UAV team the rl-zoo3 way: ``python train.py --algo murppo --env RadiationSearch-v0``.

The flags are rl-zoo3's (``rl_zoo3/train.py``), plus ``--scenario NAME`` as a shortcut for
``--env-kwargs scenario:NAME``. rl-zoo3's own ``train`` fixes its ``--algo`` choices
before plugins can register, so this script builds its own parser and hands the run to
:class:`sb3_murppo.zoo.TeamExperimentManager` (rl-zoo3's ExperimentManager, made team-aware).
Runs land in ``logs/<algo>/RadiationSearch-v0_<n>/``.
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import torch as th
from rl_zoo3.utils import StoreDict
from stable_baselines3.common.utils import set_random_seed

import envs
from sb3_murppo import ALGOS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", help="RL algorithm", default="murppo", type=str, choices=list(ALGOS))
    parser.add_argument("--env", type=str, default=envs.ENV_ID, help="environment id", choices=[envs.ENV_ID])
    parser.add_argument("--scenario", type=str, default=None, choices=list(envs.SCENARIOS),
                        help="shortcut for --env-kwargs scenario:NAME")
    parser.add_argument("-n", "--n-timesteps", help="overwrite the number of timesteps (per UAV slot)",
                        default=-1, type=int)
    parser.add_argument("-f", "--log-folder", help="log folder", type=str, default="logs")
    parser.add_argument("--seed", help="random generator seed (-1: random)", type=int, default=-1)
    parser.add_argument("--eval-freq", help="evaluate the team every n timesteps (-1: never)", default=25_000,
                        type=int)
    parser.add_argument("--eval-episodes", help="episodes per evaluation", default=10, type=int)
    parser.add_argument("--save-freq", help="save a checkpoint every n timesteps (-1: never)", default=-1, type=int)
    parser.add_argument("-conf", "--conf-file", type=str, default=None,
                        help="hyperparameter YAML file (default: hyperparams/<algo>.yml, the paper's setting; "
                             "hyperparams/learned/<algo>.yml holds the learned configurations)")
    parser.add_argument("-params", "--hyperparams", type=str, nargs="+", action=StoreDict,
                        help="overwrite hyperparameters (e.g. learning_rate:0.001 n_epochs:4)")
    parser.add_argument("--env-kwargs", type=str, nargs="+", action=StoreDict,
                        help="environment config fields (e.g. scenario:hard n_uavs:5)")
    parser.add_argument("--eval-env-kwargs", type=str, nargs="+", action=StoreDict,
                        help="config fields of the evaluation env (default: --env-kwargs)")
    parser.add_argument("-tb", "--tensorboard-log", help="TensorBoard log dir", default="", type=str)
    parser.add_argument("-i", "--trained-agent", help="path to a .zip model to continue training", default="",
                        type=str)
    parser.add_argument("-optimize", "--optimize-hyperparameters", action="store_true", default=False,
                        help="run Optuna hyperparameter tuning (objective: evaluation localization rate)")
    parser.add_argument("--n-trials", help="Optuna trials", type=int, default=500)
    parser.add_argument("--max-total-trials", type=int, default=None)
    parser.add_argument("--n-jobs", help="parallel Optuna jobs", type=int, default=1)
    parser.add_argument("--sampler", type=str, default="tpe", choices=["random", "tpe", "skopt"])
    parser.add_argument("--pruner", type=str, default="median", choices=["halving", "median", "none"])
    parser.add_argument("--n-startup-trials", type=int, default=10)
    parser.add_argument("--n-evaluations", type=int, default=None, help="evaluations per trial for pruning")
    parser.add_argument("--storage", type=str, default=None)
    parser.add_argument("--study-name", type=str, default=None)
    parser.add_argument("--optimization-log-path", type=str, default=None)
    parser.add_argument("--optim-plots", action="store_true", default=False,
                        help="write Optuna's plots (needs plotly)")
    parser.add_argument("--num-threads", type=int, default=1,
                        help="torch threads (default 1: 2 threads were 2-3x slower here for these small nets)")
    parser.add_argument("--log-interval", type=int, default=-1, help="override log interval (-1: default)")
    parser.add_argument("--progress", action="store_true", default=False, help="show a progress bar")
    parser.add_argument("--device", type=str, default="auto", help="PyTorch device (cpu, cuda, auto)")
    parser.add_argument("-uuid", "--uuid", action="store_true", default=False, help="unique run folder name")
    parser.add_argument("--verbose", type=int, default=1, help="0 none, 1 training information, 2 debug")
    parser.add_argument("--trial-id", type=int, default=None)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from sb3_murppo.zoo import TeamExperimentManager

    env_kwargs = dict(args.env_kwargs or {})
    if args.scenario is not None:
        env_kwargs["scenario"] = args.scenario
    try:
        envs.make_config(**env_kwargs)  # fail fast, naming the field, before any folder is made
    except ValueError as error:
        print(f"train.py: error: --env-kwargs/--scenario: {error}", file=sys.stderr)
        return 2
    if args.trained_agent and not (args.trained_agent.endswith(".zip")):
        print(f"train.py: error: -i/--trained-agent must be a .zip model file, got {args.trained_agent}",
              file=sys.stderr)
        return 2
    if args.seed < 0:
        args.seed = int(np.random.randint(2**32 - 1, dtype="int64"))
    set_random_seed(args.seed)
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    if args.conf_file is not None and not Path(args.conf_file).is_file():
        print(f"train.py: error: -conf/--conf-file {args.conf_file}: no such YAML file", file=sys.stderr)
        return 2
    print("=" * 10, args.env, "=" * 10)
    print(f"Seed: {args.seed}")
    manager = TeamExperimentManager(
        args, args.algo, args.env, args.log_folder, args.tensorboard_log, args.n_timesteps, args.eval_freq,
        args.eval_episodes, args.save_freq, args.hyperparams, env_kwargs or None, args.eval_env_kwargs,
        args.trained_agent, args.optimize_hyperparameters, args.storage, args.study_name, args.n_trials,
        args.max_total_trials, args.n_jobs, args.sampler, args.pruner, args.optimization_log_path,
        n_startup_trials=args.n_startup_trials, n_evaluations=args.n_evaluations,
        uuid_str=f"_{uuid.uuid4()}" if args.uuid else "", seed=args.seed, log_interval=args.log_interval,
        verbose=args.verbose, no_optim_plots=not args.optim_plots, device=args.device,
        show_progress=args.progress, trial_id=args.trial_id, config=args.conf_file,
    )
    try:
        results = manager.setup_experiment()
    except (ValueError, FileNotFoundError) as error:
        print(f"train.py: error: {error}", file=sys.stderr)
        return 2
    if results is None:
        manager.hyperparameters_optimization()
        return 0
    model, _ = results
    start = time.perf_counter()
    manager.learn(model)
    manager.save_trained_model(model)
    print_summary(manager, model, time.perf_counter() - start)
    return 0


def print_summary(manager, model, seconds: float) -> None:
    """Where the model went, its training rate (with the ε in force) and its evaluation rate (ε = 0)."""
    from sb3_murppo.common.callbacks import TeamEvalCallback
    from sb3_murppo.common.evaluation import evaluate_team, model_policy

    stats = model.team_stats
    epsilon = getattr(model, "exploration_rate", 0.0) if getattr(model, "epsilon_greedy", False) else 0.0
    training = (f"{np.mean(stats.localization_rates):.3f} (fraction of steps, mean of the last "
                f"{len(stats.localization_rates)} training episodes, ε = {epsilon:.3g} at the end, sampled actions)"
                if stats.localization_rates else "no training episode finished")
    evaluations = [c for c in manager.callbacks if isinstance(c, TeamEvalCallback) and c.last_metrics is not None]
    if evaluations:
        metrics, episodes = evaluations[-1].last_metrics, evaluations[-1].n_eval_episodes
    else:
        env = manager._eval_env()
        episodes = max(manager.n_eval_episodes, 1)
        metrics = evaluate_team(env, model_policy(model, env, deterministic=True), episodes, seed=10_000)
    print(f"Saved the model to {manager.save_path}/{manager.env_name}.zip")
    print(f"Training localization rate: {training}")
    print(f"Evaluation localization rate: {metrics['localization_rate']:.3f} (fraction of steps, {episodes} episodes, "
          f"ε = 0, greedy actions, as enjoy.py replays it)")
    print(f"Wall time: {seconds / 60:.1f} min")


if __name__ == "__main__":
    sys.exit(main())
