"""What the Ray engine costs against the local pool: the same comparison, side by side, in one run.

    python benchmarks/bench_engines.py [--seeds 2] [--episodes 20] [--eval-episodes 20] [--workers 2]

Runs ``sb3-murppo compare`` (MURPPO and MAPPO on the ``easy`` preset, ``--seeds`` seeds each) once
with ``--engine local`` and once with ``--engine ray`` on a local Ray instance of ``--workers`` CPUs,
into temporary folders; prints both wall times, Ray's start-up, the overhead per task (training runs
and evaluation tasks) and whether the results are the same (they must be).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from sb3_murppo.scripts.cpu_steal import run_reporting_steal
from sb3_murppo.scripts.help import command_parser, count_error


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if problem := count_error(args, "--seeds", "--episodes", "--eval-episodes", "--workers"):
        parser.error(problem)
    from sb3_murppo.engines import check_engine

    try:
        check_engine("ray")
    except ValueError as error:
        parser.error(str(error))
    import ray

    from sb3_murppo.scripts import compare

    common = ["--seeds", str(args.seeds), "--episodes", str(args.episodes), "--eval-episodes",
              str(args.eval_episodes), "--workers", str(args.workers), "--scenario", "easy", "--algos", "murppo",
              "mappo", "--no-plots"]
    runs = 2 * args.seeds
    evaluations = 2 * runs + 3  # greedy and sampled per model; random, oracle and sweep
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        compare.main([*common, "--out", f"{folder}/local"])
        local = time.perf_counter() - start
        start = time.perf_counter()
        ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
        startup = time.perf_counter() - start
        start = time.perf_counter()
        compare.main([*common, "--out", f"{folder}/ray", "--engine", "ray"])
        on_ray = time.perf_counter() - start
        ray.shutdown()
        same = all((Path(folder, "local", name).read_bytes() == Path(folder, "ray", name).read_bytes())
                   for name in ("curves.csv", "kl.csv", "final_eval.csv"))
    tasks = runs + evaluations
    print(f"\n{runs} training runs ({args.episodes} episodes each) + {evaluations} evaluation tasks "
          f"({args.eval_episodes} episodes each), {args.workers} workers")
    print(f"local pool: {local:.1f} s")
    print(f"ray:        {on_ray:.1f} s, plus {startup:.1f} s to start the local Ray instance")
    print(f"ray overhead: {(on_ray - local) / tasks:+.2f} s per task ({on_ray / local:.2f}x the local wall time, "
          "start-up excluded)")
    print(f"same results (curves.csv, kl.csv, final_eval.csv byte for byte): {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(run_reporting_steal(main))
