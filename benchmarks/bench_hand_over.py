"""Does a worker that finished its seed stack save time by training runs the slower stack hands over?

    python benchmarks/bench_hand_over.py [--pairs 14] [--stacks 0,1,2/3,4] [--episodes 200] [--pin-cores]

Trains the learned MURPPO configuration's stacks (``--stacks``: consecutive seeds per worker, ``/`` between
workers) in a pool of one worker process per stack, ``--pairs`` times each way, in a random order per pair
(seeded): once with every worker keeping its stack (a worker that finishes idles), once with the workers
sharing a ``sb3_murppo.common.learning.hand_over.WorkerHandOver`` (an idle worker trains runs the other
stacks hand over at an episode boundary). Prints each pair's wall times (the slowest worker's), which
workers ended with which seeds, and the median and mean ratio over the pairs. ``--pin-cores`` instead
compares workers pinned one to a core (``os.sched_setaffinity``) with free ones, both without hand-over.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_stacked import train_stack, warm_up  # noqa: E402

from sb3_murppo.scripts.help import command_parser  # noqa: E402


def train_on_core(core: int | None, *args):
    """``train_stack(*args)`` with this worker pinned to ``core`` (None: every core)."""
    os.sched_setaffinity(0, {core} if core is not None else set(range(os.cpu_count() or 1)))
    return train_stack(*args)


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--pairs", type=int, default=14)
    parser.add_argument("--stacks", default="0,1,2/3,4", help="each worker's seeds, '/' between workers")
    parser.add_argument("--episodes", type=int, default=200, help="training episodes per seed")
    parser.add_argument("--pin-cores", action="store_true", help="compare pinned workers with free ones instead")
    args = parser.parse_args(argv)
    stacks = [[int(seed) for seed in part.split(",")] for part in args.stacks.split("/")]
    from sb3_murppo.common.learning.hand_over import WorkerHandOver

    kinds = ("free", "pinned") if args.pin_cores else ("kept", "hand-over")
    order, ratios, moved_ratios = random.Random(0), [], []
    workers = len(stacks)
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context, initializer=warm_up) as pool, \
            multiprocessing.Manager() as shared:
        list(pool.map(time.sleep, [0.5] * workers))  # every worker started and warm before the first pair
        hand_over = WorkerHandOver(shared)
        for pair in range(args.pairs):
            walls, finished = {}, {}
            first = order.sample(kinds, len(kinds))
            for kind in first:
                cores = list(range(workers)) if kind == "pinned" else [None] * workers
                shares = [hand_over if kind == "hand-over" else None] * workers
                start = time.perf_counter()
                outcomes = list(pool.map(train_on_core, cores, ["murppo"] * workers, stacks,
                                         [args.episodes] * workers, [True] * workers, shares))
                walls[kind] = time.perf_counter() - start
                finished[kind] = [outcome[3] for outcome in outcomes]
            ratio = walls[kinds[1]] / walls[kinds[0]]
            ratios.append(ratio)
            moved = finished[kinds[1]] != stacks
            if moved:
                moved_ratios.append(ratio)
            print(f"pair {pair + 1} ({first[0]} first): {kinds[0]} {walls[kinds[0]]:.1f} s, {kinds[1]} "
                  f"{walls[kinds[1]]:.1f} s ({ratio:.3f}); seeds per worker {finished[kinds[1]]}", flush=True)
    print(f"{kinds[1]} / {kinds[0]} over {args.pairs} pairs: median {statistics.median(ratios):.3f}, mean "
          f"{statistics.mean(ratios):.3f}")
    if not args.pin_cores:
        print(f"pairs where a run moved: {len(moved_ratios)}"
              + (f", median {statistics.median(moved_ratios):.3f}" if moved_ratios else ""))


if __name__ == "__main__":
    main()
