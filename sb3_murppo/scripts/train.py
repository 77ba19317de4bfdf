"""Train a UAV team the rl-zoo3 way: ``python train.py --algo murppo --env RadiationSearch-v0``.

The flags are rl-zoo3's (``rl_zoo3/train.py``), plus ``--scenario NAME`` as a shortcut for
``--env-kwargs scenario:NAME``. rl-zoo3's own ``train`` fixes its ``--algo`` choices
before plugins can register, so this script builds its own parser and hands the run to
:class:`sb3_murppo.zoo.TeamExperimentManager` (rl-zoo3's ExperimentManager, made team-aware).
Runs land in ``logs/<algo>/RadiationSearch-v0_<n>/``.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import signal
import sys
import time
import uuid
from pathlib import Path

import numpy as np

import envs
from envs.arrays import world_namespace
from envs.config import counted
from sb3_murppo import ALGO_NAMES
from sb3_murppo.common.files import check_writable, missing_folders, remove_empty
from sb3_murppo.scripts.help import command_parser, count_error, flags_set
from sb3_murppo.zoo_arguments import OBJECTIVE_BATCHES, CheckedStoreDict

# torch, SB3, rl-zoo3 and Optuna are imported where a run needs them: the parser alone (--help, a usage error)
# answers without their few seconds of imports


SEARCH_FLAGS = ("--n-trials", "--max-total-trials", "--n-jobs", "--sampler", "--pruner", "--n-startup-trials",
                "--n-evaluations", "--sampler-seed", "--objective-batches", "--optimization-log-path", "--optim-plots")
"""The flags of the Optuna search (``-optimize``) alone: given without it, they are refused."""


def build_parser() -> argparse.ArgumentParser:
    parser = command_parser(__doc__)
    parser.add_argument("--algo", help="RL algorithm", default="murppo", type=str, choices=list(ALGO_NAMES))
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
    parser.add_argument("-params", "--hyperparams", type=str, nargs="+", action=CheckedStoreDict,
                        help="overwrite hyperparameters (e.g. learning_rate:0.001 n_epochs:4)")
    parser.add_argument("--env-kwargs", type=str, nargs="+", action=CheckedStoreDict,
                        help="environment config fields, Python literals "
                             "(e.g. n_uavs:5 city_seed:7 scenario:\"'hard'\")")
    parser.add_argument("--eval-env-kwargs", type=str, nargs="+", action=CheckedStoreDict,
                        help="config fields of the evaluation env (default: --env-kwargs)")
    parser.add_argument("-tb", "--tensorboard-log", help="TensorBoard log dir", default="", type=str)
    parser.add_argument("-i", "--trained-agent", help="path to a .zip model to continue training", default="",
                        type=str)
    parser.add_argument("--trust-model", action="store_true", default=False,
                        help="-i: let the load unpickle values it cannot rebuild safely (runs the code a file "
                             "names: only for files you trust)")
    parser.add_argument("-optimize", "--optimize-hyperparameters", action="store_true", default=False,
                        help="run Optuna hyperparameter tuning (objective: evaluation localization rate)")
    parser.add_argument("--n-trials", help="Optuna trials", type=int, default=500)
    parser.add_argument("--max-total-trials", type=int, default=None)
    parser.add_argument("--n-jobs", help="parallel Optuna jobs", type=int, default=1)
    parser.add_argument("--sampler", type=str, default="tpe", choices=["random", "tpe", "auto"],
                        help="Optuna sampler (auto: OptunaHub's AutoSampler, needs optunahub and network access)")
    parser.add_argument("--pruner", type=str, default="median", choices=["halving", "median", "none"])
    parser.add_argument("--n-startup-trials", type=int, default=10)
    parser.add_argument("--n-evaluations", type=int, default=None, help="evaluations per trial for pruning")
    parser.add_argument("--storage", type=str, default=None,
                        help="shared Optuna storage: a journal file (*.log) or an RDB URL (sqlite:///..., "
                             "postgresql://...); several -optimize workers on one --study-name share its trials")
    parser.add_argument("--study-name", type=str, default=None)
    parser.add_argument("--sampler-seed", type=int, default=None,
                        help="seed of this worker's Optuna sampler (default: from --seed, the host and the "
                             "process id, so that workers of one study draw different trials)")
    parser.add_argument("--objective-batches", type=int, default=OBJECTIVE_BATCHES,
                        help="evaluation batches of --eval-episodes episodes averaged into a trial's value")
    parser.add_argument("--optimization-log-path", type=str, default=None)
    parser.add_argument("--optim-plots", action="store_true", default=False,
                        help="write Optuna's plots (needs plotly)")
    parser.add_argument("--num-threads", type=int, default=1,
                        help="torch threads (default 1: 2 threads were 2-3x slower here for these small nets)")
    parser.add_argument("--log-interval", type=int, default=-1, help="override log interval (-1: default)")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="a progress bar over the timesteps (default: on when the output is a terminal)")
    parser.add_argument("--device", type=str, default="auto", help="PyTorch device (cpu, cuda, auto)")
    parser.add_argument("--vec-env", type=str, default="batched", choices=list(envs.BACKENDS),
                        help="vector env backend: batched (every copy in one array world, the default) or supersuit "
                             "(the reference adapter: per-agent SuperSuit views of separate envs)")
    parser.add_argument("--world-device", type=str, default=None,
                        help="with --vec-env batched: a torch device for the world's state (cuda, cpu); default: "
                             "numpy arrays on the CPU")
    parser.add_argument("-uuid", "--uuid", action="store_true", default=False, help="unique run folder name")
    parser.add_argument("--verbose", type=int, default=1, choices=[0, 1, 2],
                        help="0 nothing, 1 one line per log interval (rate, ε, steps/s), 2 SB3's full tables and debug")
    parser.add_argument("--trial-id", type=int, default=None)
    return parser


def check_arguments(args: argparse.Namespace) -> str | None:
    """The first bad flag as a one-line message naming it and what is allowed, or None (before any work)."""
    from sb3_murppo.common.learning.validation import thread_count_error, torch_device_error
    from sb3_murppo.zoo import storage_error

    if args.n_timesteps == 0 or args.n_timesteps < -1:
        return f"-n/--n-timesteps {args.n_timesteps}: a number of timesteps >= 1 (-1: the YAML's n_timesteps)"
    if args.eval_freq == 0 or args.eval_freq < -1:
        return f"--eval-freq {args.eval_freq}: a number of timesteps >= 1, or -1 for no evaluation"
    if args.save_freq == 0 or args.save_freq < -1:
        return f"--save-freq {args.save_freq}: a number of timesteps >= 1, or -1 for no checkpoints"
    if problem := count_error(args, "--eval-episodes"):
        return problem
    if args.trained_agent:
        if not args.trained_agent.endswith(".zip"):
            return f"-i/--trained-agent {args.trained_agent}: must be a .zip model file"
        if not Path(args.trained_agent).is_file():
            return f"-i/--trained-agent {args.trained_agent}: no such model file"
        from sb3_murppo.common.model_files.model_file import ModelFile

        try:
            saved = ModelFile(args.trained_agent).algorithm
        except ValueError:
            saved = None  # not a readable model: its load below says what is wrong, in one line
        if saved is not None and saved != args.algo:
            return (f"-i/--trained-agent {args.trained_agent}: a {saved.upper()} model; continue it with --algo "
                    f"{saved} (--algo {args.algo} trains {ALGO_NAMES[args.algo]} models)")
    if args.conf_file is not None and not Path(args.conf_file).is_file():
        return f"-conf/--conf-file {args.conf_file}: no such YAML file"
    if problem := count_error(args, "--n-trials", "--objective-batches", "--n-jobs", hints={
            "--n-jobs": "parallel Optuna jobs"}):
        return problem
    if args.n_startup_trials < 0:
        return f"--n-startup-trials {args.n_startup_trials}: an integer >= 0"
    if problem := count_error(args, "--n-evaluations", "--max-total-trials", hints={
            "--n-evaluations": "evaluations per trial"}):
        return problem
    if args.storage is not None and args.study_name is None:
        return f"--storage {args.storage}: a shared study needs --study-name"
    if args.storage is not None and (problem := storage_error(args.storage)):
        return problem
    if args.trial_id is not None and (args.storage is None or args.study_name is None):
        return f"--trial-id {args.trial_id}: needs --storage and --study-name (the study that holds the trial)"
    if not -1 <= args.seed < 2**32:  # numpy's and SB3's seeding take [0, 2**32)
        return f"--seed {args.seed}: an integer in [0, 2**32), or -1 for a random seed"
    if args.world_device is not None:
        if args.vec_env != "batched":
            return f"--world-device {args.world_device}: only with --vec-env batched (the array world)"
        try:
            world_namespace(args.world_device)
        except ValueError as error:
            return f"--world-device {args.world_device}: {str(error).split(': ', 1)[1]}"
    if args.sampler_seed is not None and not 0 <= args.sampler_seed < 2**32:
        return f"--sampler-seed {args.sampler_seed}: an integer in [0, 2**32)"
    if args.log_interval == 0 or args.log_interval < -1:
        return f"--log-interval {args.log_interval}: an integer >= 1 (rollouts between logs), or -1 for the default"
    if problem := thread_count_error(args.num_threads):
        return problem
    if problem := torch_device_error(args.device):
        return problem
    if not args.optimize_hyperparameters:  # the search's flags, refused rather than ignored without it
        given = flags_set(build_parser(), args, SEARCH_FLAGS)  # a new parser for the defaults: only args come here
        if args.trial_id is None:  # --trial-id reads a stored trial from these two
            given += [flag for flag, value in (("--storage", args.storage), ("--study-name", args.study_name)) if value]
        if given:
            return (f"{given[0]}: it sets up the Optuna search, which runs only with -optimize; add -optimize, or "
                    "drop it" + (" (--storage and --study-name also serve --trial-id)"
                                 if given[0] in ("--storage", "--study-name") else ""))
    for flag, folder in (("-f/--log-folder", args.log_folder), ("-tb/--tensorboard-log", args.tensorboard_log)):
        if not folder:
            continue
        if _blocked_by_a_file(Path(folder)):
            return f"{flag} {folder}: a file is in the way (the path or a folder above it is a file)"
        try:  # the last check, since it writes a test file (in folders it makes and removes again)
            check_writable(folder)
        except OSError as error:
            return f"{flag} {folder}: cannot write there ({error.strerror or error})"
    return None


def _blocked_by_a_file(path: Path) -> bool:
    """Whether ``path`` or one of the folders above it exists as something other than a folder."""
    return any(p.exists() and not p.is_dir() for p in (path, *path.parents))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import torch as th
    from stable_baselines3.common.utils import set_random_seed

    from sb3_murppo.zoo import TeamExperimentManager

    problem = check_arguments(args)
    if problem is not None:
        print(f"train.py: error: {problem}", file=sys.stderr)
        return 2
    from sb3_murppo.common.learning.validation import missing_cuda_warning

    if warning := missing_cuda_warning(args.device):
        print(f"train.py: warning: {warning}", file=sys.stderr)
        args.device = "cpu"

    env_kwargs = dict(args.env_kwargs or {})
    if args.scenario is not None:
        env_kwargs["scenario"] = args.scenario
    try:
        envs.make_config(**env_kwargs)  # fail fast, naming the field, before any folder is made
    except ValueError as error:
        print(f"train.py: error: --env-kwargs/--scenario: {error}", file=sys.stderr)
        return 2
    if args.seed < 0:
        args.seed = int(np.random.randint(2**32 - 1, dtype="int64"))
    set_random_seed(args.seed)
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    print("=" * 10, args.env, "=" * 10)
    print(f"Seed: {args.seed}")
    log_folder = Path(args.log_folder)
    created = missing_folders(log_folder / args.algo)  # removed again if left empty
    manager = TeamExperimentManager(
        args, args.algo, args.env, args.log_folder, args.tensorboard_log, args.n_timesteps, args.eval_freq,
        args.eval_episodes, args.save_freq, args.hyperparams, env_kwargs or None, args.eval_env_kwargs,
        args.trained_agent, args.optimize_hyperparameters, args.storage, args.study_name, args.n_trials,
        args.max_total_trials, args.n_jobs, args.sampler, args.pruner, args.optimization_log_path,
        n_startup_trials=args.n_startup_trials, n_evaluations=args.n_evaluations,
        uuid_str=f"_{uuid.uuid4()}" if args.uuid else "", seed=args.seed, log_interval=args.log_interval,
        verbose=args.verbose, no_optim_plots=not args.optim_plots, device=args.device,
        show_progress=sys.stdout.isatty() if args.progress is None else args.progress, trial_id=args.trial_id,
        config=args.conf_file,
        sampler_seed=args.sampler_seed, objective_batches=args.objective_batches, vec_env_backend=args.vec_env,
        world_device=args.world_device, trust_model=args.trust_model,
    )
    try:
        results = manager.setup_experiment()
    except (ValueError, FileNotFoundError) as error:
        discard_empty_run(manager, created)
        print(f"train.py: error: {error}", file=sys.stderr)
        return 2
    if results is None:
        return optimize(manager)
    model, _ = results
    from sb3_murppo.common.learning.multi_agent import NonFiniteTrainingError

    start = time.perf_counter()
    path = f"{manager.save_path}/{manager.env_name}.zip"
    try:
        manager.learn(model)
    except NonFiniteTrainingError as error:  # the model holds the parameters from before the broken update
        failed = save_or_report(manager, model, path)
        if failed is None:
            print(f"train.py: error: {error}; that model is saved to {path}", file=sys.stderr)
        return 1
    except ValueError as error:
        discard_empty_run(manager, created)
        if model.num_timesteps > 0:
            raise
        # refused at the first reset (e.g. a safe_distance the patrol zone cannot give the team): nothing trained
        print(f"train.py: error: {error}", file=sys.stderr)
        return 2
    except Exception:
        discard_empty_run(manager, created)
        raise
    failed = save_or_report(manager, model, path)
    if failed is not None:
        return failed
    if manager.interrupted:
        print(f"train.py: interrupted at {model.num_timesteps} of {manager.target_timesteps} timesteps, "
              f"saved to {path}", file=sys.stderr)
        return 130
    if model.num_timesteps < manager.target_timesteps:  # a callback's _on_step returned False
        print(f"Finished {model.num_timesteps} of {manager.target_timesteps} timesteps: a callback stopped "
              "training.")
    else:
        print(f"Finished {model.num_timesteps} timesteps.")
    print_summary(manager, model, time.perf_counter() - start)
    return 0


def _interrupt_without_traceback(record: logging.LogRecord) -> bool:
    """A logging filter: a record of an interrupted trial keeps its message and drops the traceback."""
    if record.exc_info and record.exc_info[0] is KeyboardInterrupt:
        record.exc_info, record.exc_text = None, None
    return True


def optimize(manager) -> int:
    """rl-zoo3's ``-optimize``, with SIGTERM handled as Ctrl-C: rl-zoo3 then stops the study and writes the
    report of the trials that finished (SIGTERM killed the process with no report before); exit 130 if so."""
    interrupted = []

    def count_interrupts(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGINT, count_interrupts)
    signal.signal(signal.SIGTERM, count_interrupts)
    for handler in logging.getLogger("optuna").handlers:  # the interrupted trial's warning: one line, no traceback
        handler.addFilter(_interrupt_without_traceback)
    try:
        manager.hyperparameters_optimization()  # catches the KeyboardInterrupt, then writes its report
    except ValueError:  # rl-zoo3 reads the best trial of a study that has none
        if not interrupted:
            raise
        print("train.py: interrupted before any trial finished; no report was written", file=sys.stderr)
        return 130
    if interrupted:
        print(f"train.py: interrupted; the study's report of the finished trials is in {manager.log_path}",
              file=sys.stderr)
        return 130
    return 0


def save_or_report(manager, model, path: str) -> int | None:
    """Save the trained model: None when saved, else the exit status. Where the save fails (a full disk), the
    run folder is kept and the message says what it holds; a signal during the save waits for it (130)."""
    try:
        manager.save_trained_model(model)
        return None
    except KeyboardInterrupt:
        print(f"train.py: interrupted during the final save, which finished first: {path}", file=sys.stderr)
        return 130
    except OSError as error:
        kept = sorted(p.name for p in Path(manager.save_path).glob("*.zip"))
        print(f"train.py: error: saving {path} failed ({error.strerror or error}); the run folder "
              f"{manager.save_path} is kept" + (f" with {', '.join(kept)}" if kept else " (no model file in it)"),
              file=sys.stderr)
        return 1


def discard_empty_run(manager, created: list[Path]) -> None:
    """Remove the run folder of a run that failed before saving any model (enjoy.py would pick it up), and
    the folders above it that this run created and that are now empty."""
    folder = Path(manager.save_path)
    if folder.is_dir() and not any(folder.glob("*.zip")):
        shutil.rmtree(folder, ignore_errors=True)
    remove_empty(created)


def print_summary(manager, model, seconds: float) -> None:
    """Where the model went, its training rate (with the ε in force) and its evaluation rate (ε = 0)."""
    from sb3_murppo.evaluation.callback import TeamEvalCallback
    from sb3_murppo.evaluation.episodes import EVALUATION_SEED, evaluate_team, model_policy, per_emitter_note

    stats = model.team_stats
    epsilon = getattr(model, "exploration_rate", 0.0) if getattr(model, "epsilon_greedy", False) else 0.0
    training = (f"{np.mean(stats.localization_rates):.3f} (fraction of steps, mean of the last "
                f"{counted(len(stats.localization_rates), 'training episode')}, ε = {epsilon:.3g} at the end, "
                "sampled actions)"
                if stats.localization_rates else "no training episode finished")
    evaluations = [c for c in manager.callbacks if isinstance(c, TeamEvalCallback) and c.last_metrics is not None]
    if evaluations:
        metrics, episodes = evaluations[-1].last_metrics, evaluations[-1].n_eval_episodes
    else:
        env = manager._eval_env()
        episodes = max(manager.n_eval_episodes, 1)
        metrics = evaluate_team(env, model_policy(model, env, deterministic=True), episodes, seed=EVALUATION_SEED)
    print(f"Saved the model to {manager.save_path}/{manager.env_name}.zip")
    print(f"Training localization rate: {training}")
    n_sources = (model.observation_kwargs or {}).get("n_sources", 1)
    print(f"Evaluation localization rate: {metrics['localization_rate']:.3f} (fraction of steps, "
          f"{counted(episodes, 'episode')}, ε = 0, greedy actions, as enjoy.py replays it)"
          f"{per_emitter_note(metrics, n_sources)}")
    if stats.localization_rates and metrics["localization_rate"] < np.mean(stats.localization_rates) - 0.2:
        print("Note: the greedy team scores well below the sampled training rate. That is usual for a short run: "
              "greedy actions repeat one choice where the policy is still unsure. Train longer, or replay with "
              "enjoy.py --stochastic.")
    print(f"Wall time: {seconds:.1f} s" if seconds < 60 else f"Wall time: {seconds / 60:.1f} min")


if __name__ == "__main__":
    sys.exit(main())
