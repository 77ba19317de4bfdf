"""Watch and score a trained team (or a reference policy): ``python enjoy.py --algo murppo``.

The flags are rl-zoo3's (``rl_zoo3/enjoy.py``) plus ``--n-episodes``, ``--scenario``, ``--record
PATH.gif|.mp4``, ``--json PATH``, ``--model PATH`` (a model file or an export folder instead of a run
folder's: its algorithm, team size and scenario are read from it) and ``--export DIR`` (the model's per-UAV
TorchScript files and their manifest, written to DIR; the episodes are then played by those files alone, as a
deployment runs them). ``--algo random|sweep|bayes|oracle`` runs the reference policies (docs/model.md §8)
with no model, so the floor and the ceiling come from the same command; the flags that pick or drive a model
(``--stochastic``, ``--load-best``, ``--exp-id``, ``--export``, ...) are refused with them. rl-zoo3's own
``enjoy()`` steps one slot at a time and breaks on multi-agent dones, so this script has its own loop
(:func:`sb3_murppo.evaluation.episodes.evaluate_team`); it reuses rl-zoo3's ``get_model_path`` and the run's
saved ``config.yml`` (its ``env_kwargs``).

Episode k is seeded ``--seed + k``, so two commands with the same seed score the same episodes.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import zipfile
from pathlib import Path

import envs
from envs.config import counted
from envs.reference_policies import POLICIES
from sb3_murppo import ALGO_NAMES
from sb3_murppo.common.files import check_writable, is_stream
from sb3_murppo.scripts.help import command_parser
from sb3_murppo.zoo_arguments import CheckedStoreDict

# torch, SB3 and rl-zoo3 are imported where a replay needs them: the parser alone (--help, a usage error)
# answers without their few seconds of imports

REFERENCE = tuple(POLICIES)


def build_parser() -> argparse.ArgumentParser:
    parser = command_parser(__doc__)
    parser.add_argument("--algo", default="murppo", type=str, choices=[*ALGO_NAMES, *REFERENCE],
                        help="trained algorithm, or a reference policy")
    parser.add_argument("--env", type=str, default=envs.ENV_ID, choices=[envs.ENV_ID])
    parser.add_argument("-f", "--folder", type=str, default="logs", help="log folder")
    parser.add_argument("--exp-id", type=int, default=0, help="experiment id (0: latest, -1: no id)")
    parser.add_argument("--load-best", action="store_true", default=False, help="load best_model.zip")
    parser.add_argument("--load-checkpoint", type=int, default=None, help="load rl_model_<N>_steps.zip")
    parser.add_argument("--load-last-checkpoint", action="store_true", default=False)
    parser.add_argument("--model", type=str, default=None, metavar="PATH",
                        help="replay this model .zip instead of a run folder's (compare's models/, the docs' "
                             "results), or a folder of exported files (--export's, played by the files alone); "
                             "its algorithm, team size and scenario are read from it")
    parser.add_argument("--deterministic", action="store_true", default=False,
                        help="greedy actions (the default; kept for rl-zoo3 compatibility)")
    parser.add_argument("--stochastic", action="store_true", default=False, help="sample actions")
    parser.add_argument("--no-render", action="store_true", default=False, help="do not show a window")
    parser.add_argument("--seed", type=int, default=0, help="episode k is seeded seed + k")
    parser.add_argument("--n-episodes", type=int, default=10, help="episodes to run")
    parser.add_argument("--scenario", type=str, default=None, choices=list(envs.SCENARIOS))
    parser.add_argument("--env-kwargs", type=str, nargs="+", action=CheckedStoreDict, help="config fields to override")
    parser.add_argument("--record", type=str, default=None,
                        help="write the first --record-episodes episodes to PATH.gif or PATH.mp4")
    parser.add_argument("--record-episodes", type=int, default=1,
                        help="how many of the scored episodes --record writes (rendering takes about 6 s each)")
    parser.add_argument("--json", type=str, default=None, help="write the metrics to this JSON file")
    parser.add_argument("--export", type=str, default=None, metavar="DIR",
                        help="write the model's per-UAV TorchScript files (uav_<i>.pt) and manifest.json to DIR, "
                             "and play the episodes with those files alone (greedy, no SB3)")
    parser.add_argument("--device", type=str, default="cpu", help="PyTorch device")
    parser.add_argument("--trust-model", action="store_true", default=False,
                        help="let the load unpickle values it cannot rebuild safely (runs the code a file names: "
                             "only for files you trust)")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="a progress bar over the episodes (default: on when the output is a terminal)")
    parser.add_argument("--num-threads", type=int, default=1,
                        help="torch threads (1 is the fastest for these small networks here)")
    return parser


def latest_run_with_model(folder: Path, env_id: str) -> int:
    """The largest n of ``folder/<env_id>_<n>`` that holds a model zip (0: none)."""
    found = []
    for run in folder.glob(f"{env_id}_*"):
        suffix = run.name[len(env_id) + 1:]
        if suffix.isdigit() and run.is_dir() and any(run.glob("*.zip")):
            found.append(int(suffix))
    return max(found, default=0)


def _missing_saved_model(args: argparse.Namespace) -> str | None:
    """For a run folder that exists but lacks the asked-for checkpoint or best model: what it has instead."""
    run = Path(args.folder) / args.algo / f"{args.env}_{args.exp_id}"
    if not run.is_dir():
        return None
    if args.load_checkpoint is not None or args.load_last_checkpoint:
        steps = sorted(int(match.group(1)) for path in run.glob("rl_model_*_steps.zip")
                       if (match := re.fullmatch(r"rl_model_(\d+)_steps\.zip", path.name)))
        has = (f"its checkpoints are at {steps} timesteps" if steps
               else "it has no checkpoints (train.py --save-freq N saves them)")
        asked = ("--load-last-checkpoint" if args.load_checkpoint is None
                 else f"--load-checkpoint {args.load_checkpoint}")
        return f"{asked}: {run} holds no such checkpoint; {has}"
    if args.load_best:
        return f"--load-best: {run} has no best_model.zip (train.py --eval-freq N saves the best evaluated model)"
    return None


def write_summary(path: str | Path, summary: dict) -> Path:
    """``--json``: the replay's summary as indented JSON ending in a newline, written atomically (a stream such as
    ``/dev/stdout`` in place)."""
    from sb3_murppo.common.files import atomic_write

    text = json.dumps(summary, indent=2, default=float) + "\n"
    return atomic_write(path, lambda partial: partial.write_text(text))


def write_recording(path: str | Path, frames: list, fps: float) -> Path:
    """The (H, W, 3) uint8 ``frames`` as a looping GIF or an MP4 (by ``path``'s suffix), written atomically: an
    interrupted or failed write leaves any earlier file whole, never a 0-byte one."""
    from sb3_murppo.common.files import atomic_write

    if Path(path).suffix.lower() == ".gif":
        return atomic_write(path, lambda partial: _write_gif(partial, frames, fps))
    import imageio.v3 as iio

    return atomic_write(path, lambda partial: iio.imwrite(partial, frames, extension=".mp4", fps=fps))


def _write_gif(path: Path, frames: list, fps: float) -> None:
    # Pillow itself, not imageio: Pillow's GIF writer turns each RGB frame into a palette with its median cut,
    # and imageio's plugin cannot ask for another method. The fast octree gives the same-looking 256-colour
    # frames in about a third of the time (a 100-step replay: 2.1 s against 5.8 s on the 2-core machine).
    from PIL import Image

    images = [Image.fromarray(frame).quantize(colors=256, method=Image.Quantize.FASTOCTREE) for frame in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=1000 / fps, loop=0)


def fail(message: str) -> int:
    print(f"enjoy.py: error: {message}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    arguments = sys.argv[1:] if argv is None else argv
    exported = args.model is not None and Path(args.model).is_dir()  # --model DIR: exported files alone
    from rl_zoo3.utils import get_model_path

    from sb3_murppo import ALGOS
    from sb3_murppo.common.learning.validation import missing_cuda_warning, thread_count_error, torch_device_error
    from sb3_murppo.common.model_files.export import MANIFEST, ExportedTeam, read_manifest
    from sb3_murppo.common.model_files.model_file import RunConfigError, check_observation_shape
    from sb3_murppo.evaluation.protocol import (
        exported_manifest,
        model_env_kwargs,
        saved_algorithm,
        saved_cell_shape,
        saved_scenario,
    )
    from sb3_murppo.scripts.help import count_error, flags_set, naming_once

    if args.record is not None and Path(args.record).suffix.lower() not in (".gif", ".mp4"):
        return fail(f"--record {args.record}: the allowed suffixes are .gif and .mp4")
    if problem := count_error(args, "--n-episodes"):
        return fail(problem)
    if args.seed < 0:
        return fail(f"--seed {args.seed}: an integer >= 0 (episode k is seeded seed + k)")
    if not 1 <= args.record_episodes <= args.n_episodes:
        return fail(f"--record-episodes {args.record_episodes}: an integer from 1 to --n-episodes ({args.n_episodes})")
    if problem := thread_count_error(args.num_threads) or torch_device_error(args.device):
        return fail(problem)
    if warning := missing_cuda_warning(args.device):
        print(f"enjoy.py: warning: {warning}", file=sys.stderr)
        args.device = "cpu"
    if args.deterministic and args.stochastic:
        return fail("--deterministic and --stochastic: choose one (greedy is the default)")
    picks = [flag for flag, given in (("--load-best", args.load_best),
                                      ("--load-checkpoint", args.load_checkpoint is not None),
                                      ("--load-last-checkpoint", args.load_last_checkpoint)) if given]
    if len(picks) > 1:  # rl-zoo3's get_model_path would take the first silently
        return fail(f"{' and '.join(picks)}: each picks the model file; choose one (none: the run's final model)")
    if args.model is not None:  # the file is the model: the run lookup's flags would pick another one
        lookup = flags_set(parser, args, ("--folder", "--exp-id", "--load-best", "--load-checkpoint",
                                          "--load-last-checkpoint"), arguments)
        if lookup:
            return fail(f"--model and {lookup[0]}: --model names the model file, {lookup[0]} picks one in a run "
                        "folder; choose one")
        try:
            if exported and exported_manifest(args.model) is None:
                return fail(f"--model {args.model}: a folder without {MANIFEST}; give a model .zip file or a folder "
                            "of exported files (enjoy.py --export; a run folder is -f with --exp-id)")
        except ValueError as error:
            return fail(f"--model {args.model}: {naming_once(error, args.model)}")
        for flag, given, why in (("--stochastic", args.stochastic, "exported files act greedily"),
                                 ("--export", args.export is not None, "the folder holds exported files already")):
            if exported and given:
                return fail(f"--model {args.model} and {flag}: {why}; drop {flag}")
    if args.record is None and flags_set(parser, args, ("--record-episodes",), arguments):
        return fail("--record-episodes: it counts the episodes --record writes; add --record PATH.gif|.mp4")
    if args.exp_id < -1:
        return fail(f"--exp-id {args.exp_id}: 0 (the latest run), a run number >= 1, or -1 (a model with no run id)")
    if args.algo in REFERENCE:  # flags that choose or drive a trained model: refused, not ignored
        model_flags = {"--stochastic": args.stochastic, "--load-best": args.load_best,
                       "--load-checkpoint": args.load_checkpoint is not None,
                       "--load-last-checkpoint": args.load_last_checkpoint, "--exp-id": args.exp_id != 0,
                       "--trust-model": args.trust_model, "--export": args.export is not None,
                       "--model": args.model is not None}
        given = [flag for flag, set_ in model_flags.items() if set_]
        if given:
            return fail(f"{given[0]}: --algo {args.algo} is a reference policy, which plays by its own rule; the "
                        f"flag is for a trained model (--algo {'|'.join(ALGOS)})")
    if args.export is not None and args.stochastic:
        return fail("--export and --stochastic: the exported files act greedily (each branch's most likely "
                    "action, then the detection hold); drop --stochastic")
    if args.export is not None:
        if Path(args.export).exists() and not Path(args.export).is_dir():
            return fail(f"--export {args.export}: a file; give a folder (it is made if missing)")
        try:
            check_writable(args.export)
        except OSError:
            return fail(f"--export {args.export}: the folder cannot be written")
    for flag, target in (("--record", args.record), ("--json", args.json)):
        if target is None or is_stream(target):  # a stream (/dev/stdout, a FIFO) is written in place
            continue
        if Path(target).is_dir():
            return fail(f"{flag} {target}: a folder; give a file path")
        folder = Path(target).resolve().parent
        try:
            check_writable(folder)
        except OSError:
            return fail(f"{flag} {target}: the folder {folder} cannot be written")
    env_kwargs: dict = {}
    model = None
    model_path = None
    if args.algo not in REFERENCE and args.model is not None:
        if not exported and not Path(args.model).is_file():
            return fail(f"--model {args.model}: no such file (a model .zip that train.py, compare or the library "
                        "saved)")
        try:
            saved = saved_algorithm(args.model)
            n_uavs = saved_cell_shape(args.model)[0]
        except ValueError as error:
            return fail(f"--model {args.model}: {naming_once(error, args.model)}")
        if saved != args.algo and flags_set(parser, args, ("--algo",), arguments):
            return fail(f"--model {args.model}: a {saved.upper()} model; give --algo {saved} (or leave --algo out: "
                        "the file names its algorithm)")
        args.algo, model_path = saved, args.model
        env_kwargs["n_uavs"] = n_uavs  # a bare file has no run config: its team is the one it acts for
        # its run's config (or the env its export was checked on) and observation options, then its scenario
        env_kwargs.update(model_env_kwargs(model_path))
        trained_on = saved_scenario(model_path)
        if trained_on is not None:
            env_kwargs.setdefault("scenario", trained_on)  # --scenario, read below, replays it on another
        elif "scenario" not in env_kwargs and args.scenario is None:
            print(f"enjoy.py: {model_path} does not record its scenario (saved before files did): replaying on "
                  "paper; --scenario picks another", file=sys.stderr)
    elif args.algo not in REFERENCE:
        if args.exp_id == 0:  # the latest run folder that holds a model (a failed run's empty folder is skipped)
            args.exp_id = latest_run_with_model(Path(args.folder) / args.algo, args.env)
            if args.exp_id > 0:
                print(f"Using run folder {Path(args.folder) / args.algo / f'{args.env}_{args.exp_id}'}")
        try:
            _, model_path, _ = get_model_path(args.exp_id, args.folder, args.algo, args.env, args.load_best,
                                                     None if args.load_checkpoint is None
                                                     else str(args.load_checkpoint), args.load_last_checkpoint)
        except (AssertionError, ValueError) as error:
            missing = _missing_saved_model(args)
            return fail(missing or f"no trained {args.algo} model found ({error}); train one with "
                                   f"`python train.py --algo {args.algo}`")
        try:  # the run folder's env options, and what the model file says it observes (scan_memory)
            env_kwargs.update(model_env_kwargs(model_path))
        except RunConfigError as error:  # the env the model trained on is unknown: no replay on a guess
            return fail(str(error))
        except (ValueError, OSError, zipfile.BadZipFile, EOFError, KeyError):
            pass  # a corrupt model file: loading it below says so, in the algorithm's words
    env_kwargs.update(args.env_kwargs or {})
    if args.scenario is not None:
        env_kwargs["scenario"] = args.scenario
    if args.record:
        env_kwargs["track_sensing_table"] = True  # panel (b) of the pictures shows the sensing table
    render_mode = "rgb_array" if args.record else (None if args.no_render else "human")
    if render_mode == "human" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        print("enjoy.py: no display found: not opening a window (use --record PATH.gif to see the episodes)",
              file=sys.stderr)
        render_mode = None
    try:
        env = envs.RadiationSearchEnv(render_mode=render_mode, **env_kwargs)
        env.reset(seed=args.seed)  # a team the patrol zone cannot hold at safe_distance is refused here
    except ValueError as error:
        return fail(f"--env-kwargs/--scenario: {error}")

    from envs.reference_policies import make_reference_policy
    from sb3_murppo.evaluation.episodes import evaluate_team, model_policy, per_emitter_note

    if exported:
        width, env_width = read_manifest(model_path)["observation_size"], env.observation_space(
            env.possible_agents[0]).shape[0]
        if width != env_width:
            return fail(f"--model {model_path}: files for observations of {width} floats; the env's have {env_width}: "
                        f"make the env with the manifest's observation_kwargs")
        try:
            policy = ExportedTeam(model_path, env.possible_agents)
        except ValueError as error:
            return fail(f"--model {model_path}: {naming_once(error, model_path)}")
        print(f"Loaded the exported files of {model_path}")
    elif model_path is not None:
        try:
            model = ALGOS[args.algo].load(model_path, device=args.device, trust=args.trust_model)
        except (ValueError, FileNotFoundError) as error:
            return fail(str(error))
        if model.n_uavs != env.config.n_uavs:
            return fail(f"{model_path} is a model for a team of n_uavs={model.n_uavs} UAVs; the env has "
                        f"n_uavs={env.config.n_uavs}")
        try:
            check_observation_shape(model_path, model.observation_space.shape, model.observation_kwargs,
                                    env.observation_space(env.possible_agents[0]).shape,
                                    env.config.observation_kwargs())
        except ValueError as error:
            return fail(str(error))
        policy = model_policy(model, env, deterministic=not args.stochastic)
        print(f"Loaded {model_path}")
        if args.export is not None:
            try:
                checked_on = {key: value for key, value in env_kwargs.items() if key != "track_sensing_table"}
                files = model.export_uav_policies(args.export, env_kwargs=checked_on)
            except ValueError as error:  # files of another export in the folder: refused, none written
                return fail(f"--export {args.export}: {error}")
            policy = ExportedTeam(args.export, env.possible_agents)
            print(f"Exported {', '.join(path.name for path in files)} and {MANIFEST} to {args.export}; the "
                  "episodes are played by those files alone")
    elif args.algo == "random":
        policy = make_reference_policy("random", env, seed=args.seed)
    else:
        policy = make_reference_policy(args.algo, env)

    import torch as th

    th.set_num_threads(args.num_threads)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    # all episodes scored (a model's at once, in the batched world); the recorded ones are replayed on the
    # rendering env with the same seeds, so the pictures are the first scored episodes
    frames: list = []
    finished: list = []  # each episode's fields as soon as it is done: an interrupt keeps them
    mode = "policy" if model is None and not exported else ("sampled" if args.stochastic else "greedy")
    played_by = args.algo if args.export is None and not exported else f"{args.algo} (the exported files)"
    try:
        metrics = evaluate_team(env, policy, args.n_episodes, seed=args.seed, progress=progress,
                                batched=render_mode != "human",  # a window shows the episodes one by one
                                finished=finished)
        if args.record:
            from sb3_murppo.evaluation.episodes import run_episode

            if model is None and not exported:  # a fresh reference policy: random draws its first episodes again
                policy = make_reference_policy(args.algo, env,
                                               **({"seed": args.seed} if args.algo == "random" else {}))
            for k in range(args.record_episodes):
                run_episode(env, policy, seed=args.seed + k, frames=frames)
    except KeyboardInterrupt:
        if not (args.json and finished):
            print("enjoy.py: interrupted before the episodes finished; nothing was written", file=sys.stderr)
            return 130
        from sb3_murppo.evaluation.episodes import summarize_episodes

        summary = {"algo": args.algo, "model": model_path, "env_kwargs": env_kwargs, "seed": args.seed,
                   "deterministic": not args.stochastic, "mode": mode, "epsilon": 0.0, "interrupted": True,
                   "episodes_asked": args.n_episodes, **summarize_episodes(finished, list(env.possible_agents))}
        write_summary(args.json, summary)
        print(f"enjoy.py: interrupted; the {len(finished)} of {args.n_episodes} episodes that finished are in "
              f"{args.json} (\"interrupted\": true)", file=sys.stderr)
        return 130
    env.close()
    if args.record:
        write_recording(args.record, frames, env.metadata["render_fps"])
        print(f"Recorded {counted(args.record_episodes, 'episode')}, {len(frames)} frames, to {args.record}")
    summary = {"algo": args.algo, "model": model_path, "env_kwargs": env_kwargs, "seed": args.seed,
               "deterministic": not args.stochastic, "mode": mode, "epsilon": 0.0,
               **({"exported": str(args.export)} if args.export is not None else {}), **metrics}
    episodes = counted(args.n_episodes, "episode")
    per_emitter = per_emitter_note(metrics, env.config.n_sources)
    print(f"{played_by}: mean localization rate {metrics['localization_rate']:.3f} (fraction of steps, ε = 0, "
          f"{mode} actions) over {episodes}{per_emitter}; team reward {metrics['team_reward']:.2f}; "
          f"localized in {metrics['episodes_localized']} of {episodes}"
          + (f", mean error {metrics['localization_error']:.2f} m" if metrics["localization_error"] is not None
             else ""))
    if args.json:
        write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
