"""Evaluate policies on the frozen test grid (sb3_murppo.evaluation.protocol): scores.json, summary.md, figures.

    sb3-murppo evaluate POLICY [POLICY ...] --grid smoke|full|presets|sectors|emitters --episodes N --out DIR
                                  [--n-uavs M] [--workers N] [--engine local|ray [--address ADDRESS] [--num-gpus G]]

POLICY: ``random``, ``sweep``, ``oracle``, a model ``.zip``, a run folder, or ``NAME=PATH[,PATH...]``
(several seeds' models as the runs of one policy). random and oracle always run: they are the
normalization's floor and ceiling. Every (cell, policy, run, mode) is one task on ``--engine``
(``sb3_murppo.engines``): a local process pool by default, or Ray tasks on a cluster.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from envs.config import counted
from sb3_murppo.scripts.help import command_parser, count_error, flags_set, naming_once

PLAYING_FLAGS = ("--grid", "--episodes", "--n-uavs", "--workers", "--engine", "--address", "--num-gpus",
                 "--num-threads", "--trust-model")
"""The flags that choose or drive the episodes, which ``--rescore`` (no episode played) refuses."""

INTERRUPTED = "interrupted.json"
"""What an interrupted evaluation wrote beside its partial ``scores.json``: its grid, episodes, policies and
finished cells, so that the same command resumes it."""


def resumable(out: Path, protocol):
    """The finished cells of this evaluation's interrupted run in ``out`` (:func:`other_evaluation` has refused
    any other), or None: none there, or scores it cannot read (every cell is then played again, and said so)."""
    marker = out / INTERRUPTED
    if not marker.is_file():
        return None
    try:
        return protocol.read_scores(out)
    except ValueError as error:
        print(f"{marker}: the interrupted run's scores cannot be read ({error}); this one plays every cell")
        return None


def other_evaluation(out: Path, run: dict, protocol) -> str | None:
    """How the evaluation in ``out`` differs from this one (``run``: its grid, episodes and policies), or None:
    none there, the same one interrupted (it is resumed), or the same one finished (played again, it writes the
    same scores). A finished one is compared by its ``scores.json`` (its policies, cells and episodes), an
    interrupted one by its marker."""
    marker = out / INTERRUPTED
    if marker.is_file():
        try:
            recorded = json.loads(marker.read_text())
        except (OSError, ValueError):
            return f"an interrupted one whose {INTERRUPTED} it cannot read"
        if not isinstance(recorded, dict) or any(recorded.get(key) != value for key, value in run.items()):
            return "an interrupted one of other policies, grid or episodes, whose finished cells are kept there"
        return None
    if not any((out / name).is_file() for name in ("scores.json", "scores.json.gz")):
        return None
    try:
        finished = protocol.read_scores(out)
    except ValueError:
        return "a scores file it cannot read"
    played = {label.split("/")[0] for label in finished.labels()}
    if played - {"random", "oracle"} != set(run["policies"]) - {"random", "oracle"}:
        return f"policies {sorted(played)}"
    if finished.episodes != run["episodes"]:
        return f"{counted(finished.episodes, 'episode')} per cell"
    grid = {cell.name for cell in protocol.grid_cells(run["grid"], run["n_uavs"])}
    if not {cell.name for cell in finished.cells} <= grid:
        return "cells of another grid"
    return None


def main(argv: list[str] | None = None) -> int:
    from sb3_murppo.common.files import ensure_writable, missing_folders, remove_empty
    from sb3_murppo.engines import EngineError, add_engine_arguments, check_engine_arguments
    from sb3_murppo.evaluation import protocol
    from sb3_murppo.zoo_arguments import ListOnce

    parser = command_parser(__doc__)
    parser.add_argument("policies", nargs="*", action=ListOnce, metavar="POLICY",
                        help="the policies to evaluate (see above)")
    parser.add_argument("--rescore", metavar="FOLDER", default=None,
                        help="compute the aggregates, tables and figures again from FOLDER's scores.json(.gz), "
                             "playing no episode (POLICY and the grid flags are then not used)")
    parser.add_argument("--grid", default="smoke", choices=sorted(protocol.GRID_NAMES),
                        help="full: the whole grid; smoke: 4 paper cells; presets: each preset on 3 cities; "
                             "sectors: paper and hard with 4, 8, 16 and 32 scan sectors")
    parser.add_argument("--episodes", type=int, default=50, help="fixed episodes per cell")
    parser.add_argument("--n-uavs", type=int, default=None, metavar="M",
                        help="every cell of the grid with a team of M UAVs (default: the grid's own team sizes, "
                             "3, and 5 in full; 6 in emitters): for teams trained at another size")
    parser.add_argument("--out", type=str, default=None, help="output folder (required; with --rescore: FOLDER)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel worker processes")
    add_engine_arguments(parser)
    parser.add_argument("--no-plots", action="store_true", help="write no figures")
    parser.add_argument("--trust-model", action="store_true", default=False,
                        help="let the models' load unpickle values it cannot rebuild safely (runs the code a file "
                             "names: only for files you trust)")
    args = parser.parse_args(argv)
    if args.rescore is not None:
        playing = flags_set(parser, args, PLAYING_FLAGS, sys.argv[1:] if argv is None else argv)
        if args.policies or playing:  # refused, not ignored: the scores already hold their policies and grid
            given = f"POLICY {args.policies[0]}" if args.policies else playing[0]
            parser.error(f"{given}: --rescore plays no episode, it summarizes {args.rescore}'s scores again; "
                         "drop it (or drop --rescore to play an evaluation)")
        return rescore(parser, args, protocol)
    if not args.policies:
        parser.error("give at least one POLICY (or --rescore FOLDER)")
    if not args.out:  # "" as unset, as --rescore reads it (not the current folder)
        parser.error("--out is required: the folder for scores.json, summary.md and the figures")
    if problem := count_error(args, "--episodes", "--workers"):
        parser.error(problem)
    check_engine_arguments(parser, args)
    try:
        cells = protocol.grid_cells(args.grid, args.n_uavs)
        policies = [protocol.parse_policy(p) for p in args.policies]
        for spec in policies:
            for path in spec.paths:
                protocol.saved_algorithm(path)
        protocol.check_policy_names(policies)  # before the --out folder is made
        protocol.check_policies_fit(policies, cells, n_uavs=args.n_uavs)
    except ValueError as error:
        parser.error(str(error))
    run = {"grid": args.grid, "n_uavs": args.n_uavs, "episodes": args.episodes,
           "policies": {p.name: list(p.paths) for p in policies}}
    other = other_evaluation(Path(args.out), run, protocol)
    if other is not None:
        parser.error(f"--out {args.out}: it holds the scores of another evaluation ({other}), which this one would "
                     f"replace; give another --out (--rescore {args.out} summarizes those again)")
    created = missing_folders(args.out)  # removed again if nothing is written
    try:
        out = ensure_writable(args.out)
    except OSError as error:
        parser.error(f"--out {args.out}: cannot write there ({error.strerror})")
    from sb3_murppo.common.files import atomic_write, sigterm_as_interrupt

    sigterm_as_interrupt()
    start = time.perf_counter()
    command = "sb3-murppo evaluate " + " ".join(argv if argv is not None else sys.argv[1:])
    finished = resumable(out, protocol)
    if finished is not None:
        print(f"Resuming: {counted(len(finished.cells), 'cell')} finished by the interrupted run in {out} "
              f"{'is' if len(finished.cells) == 1 else 'are'} kept")
    try:
        evaluation = protocol.evaluate(policies, cells=cells, episodes=args.episodes, workers=args.workers,
                                       engine=args.engine, address=args.address, num_gpus=args.num_gpus,
                                       trust=args.trust_model, num_threads=args.num_threads, finished=finished)
    except EngineError as error:  # before any cell was played
        remove_empty(created)
        print(f"sb3-murppo evaluate: error: {error}", file=sys.stderr)
        return 2
    except protocol.EvaluationInterrupted as interrupt:
        elapsed = time.perf_counter() - start
        done = interrupt.partial
        if not done.cells:
            print(f"sb3-murppo evaluate: interrupted after {elapsed:.1f} s; the workers are stopped and no cell had "
                  f"finished, so nothing was written to {out}", file=sys.stderr)
            return 130
        protocol.write_scores(done, out)  # the summary waits for every cell (or --rescore): this stops at once
        marker = json.dumps({**run, "finished_cells": [c.name for c in done.cells], "cells": interrupt.total_cells},
                            indent=2)
        atomic_write(out / INTERRUPTED, lambda partial: partial.write_text(marker))
        print(f"sb3-murppo evaluate: interrupted after {elapsed:.1f} s; the workers are stopped. The "
              f"{len(done.cells)} of {interrupt.total_cells} cells that finished are in {out / 'scores.json'}; the "
              "same command again plays only the others (--rescore summarizes these)", file=sys.stderr)
        return 130
    result = protocol.write_outputs(evaluation, out, command=command, elapsed=time.perf_counter() - start,
                                    plots=not args.no_plots)
    (out / INTERRUPTED).unlink(missing_ok=True)
    print_aggregates(result)
    print(f"Wrote {out / 'scores.json'}, {out / 'summary.md'} in {(time.perf_counter() - start) / 60:.1f} min")
    return 0


def print_aggregates(result: dict) -> None:
    """One line per policy and mode: the IQM of the normalized score over runs, with its CI."""
    for label, values in result["aggregates"].items():
        iqm = values["iqm"]
        print(f"{label}: IQM normalized score {iqm['point']:.3f} [{iqm['ci'][0]:.3f}, {iqm['ci'][1]:.3f}] "
              f"over {counted(result['runs'][label], 'run')}")


def rescore(parser, args, protocol) -> int:
    """--rescore: the outputs again from a finished evaluation's per-episode scores."""
    import re

    from sb3_murppo.common.files import ensure_writable

    start = time.perf_counter()
    try:
        evaluation = protocol.read_scores(args.rescore)
        out = ensure_writable(args.out or args.rescore)
    except ValueError as error:
        parser.error(f"--rescore {args.rescore}: {naming_once(error, args.rescore)}")
    except OSError as error:
        parser.error(f"--out {args.out or args.rescore}: cannot write there ({error.strerror})")
    summary = Path(args.rescore) / "summary.md"
    text = summary.read_text() if summary.is_file() else ""
    # the command that played the episodes: a re-scored folder names it after "re-scored from the episodes of"
    original = (re.search(r"re-scored from the episodes of `([^`]*)`", text)
                or re.search(r"^Command: `([^`]*)`", text, re.M))
    command = f"sb3-murppo evaluate --rescore {args.rescore}" + (
        f"`, re-scored from the episodes of `{original.group(1)}" if original else "")
    result = protocol.write_outputs(evaluation, out, command=command, plots=not args.no_plots)
    print_aggregates(result)
    print(f"Re-scored {counted(len(evaluation.cells), 'cell')} into {out} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
