"""What a shared Optuna store costs: the same tiny study in memory, on a journal file, and split over two workers.

    python benchmarks/bench_tuning.py [--trials 4] [--timesteps 1200]

Runs ``train.py -optimize`` (MURPPO, ``easy``, 20-step episodes, random sampler, one evaluation
episode per batch) three ways, one after the other, into a temporary folder: one process with
Optuna's in-memory storage, one process on a journal file (``--storage study.log``), and two
processes at once on one journal file with half the trials each. Prints the wall time of each
and the journal's cost per trial against the in-memory study.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sb3_murppo.scripts.cpu_steal import run_reporting_steal
from sb3_murppo.scripts.help import command_parser, count_error

ROOT = Path(__file__).resolve().parent.parent


def optimize(folder: Path, trials: int, timesteps: int, storage: str | None = None) -> list[str]:
    command = [sys.executable, str(ROOT / "train.py"), "--algo", "murppo", "--scenario", "easy", "-n", str(timesteps),
               "--seed", "0", "-f", str(folder), "-optimize", "--n-trials", str(trials), "--n-evaluations", "1",
               "--eval-episodes", "1", "--sampler", "random", "--verbose", "0", "--env-kwargs", "max_steps:20"]
    if storage is not None:
        command += ["--storage", storage, "--study-name", "bench"]
    return command


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("--trials", type=int, default=4, help="trials per study (even: the two workers split them)")
    parser.add_argument("--timesteps", type=int, default=1200, help="training timesteps per trial")
    args = parser.parse_args(argv)
    if args.trials < 2 or args.trials % 2:
        parser.error(f"--trials {args.trials}: an even integer >= 2")
    if problem := count_error(args, "--timesteps"):
        parser.error(problem)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        times = {}
        for name, storage in (("in memory, 1 worker", None), ("journal file, 1 worker", str(folder / "one.log"))):
            start = time.perf_counter()
            subprocess.run(optimize(folder / name.split(",")[0], args.trials, args.timesteps, storage), check=True,
                           capture_output=True, cwd=ROOT)
            times[name] = time.perf_counter() - start
        start = time.perf_counter()
        workers = [subprocess.Popen(optimize(folder / f"w{i}", args.trials // 2, args.timesteps,
                                             str(folder / "two.log")), stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, cwd=ROOT) for i in range(2)]
        if any(worker.wait() != 0 for worker in workers):
            print("a worker failed", file=sys.stderr)
            return 1
        times["journal file, 2 workers"] = time.perf_counter() - start
    print(f"{args.trials} trials of {args.timesteps} timesteps each (process start-up included)")
    for name, seconds in times.items():
        print(f"  {name:24s} {seconds:6.1f} s")
    journal = (times["journal file, 1 worker"] - times["in memory, 1 worker"]) / args.trials
    print(f"journal storage: {journal:+.2f} s per trial against in-memory; two workers: "
          f"{times['journal file, 1 worker'] / times['journal file, 2 workers']:.2f}x the one-worker speed")
    return 0


if __name__ == "__main__":
    sys.exit(run_reporting_steal(main))
