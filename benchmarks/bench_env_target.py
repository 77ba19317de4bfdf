"""The batched env's speed target as the docs measure it: 256 batched copies against the first release's scalar env.

    git worktree add /tmp/first-release 7da35bf
    python benchmarks/bench_env_target.py --first-release /tmp/first-release [--scenario paper] [--rounds 4]
        [--steps 240000] [--episodes 60] [--copies 256]

The target compares the batched world with the plain ParallelEnv it replaced, the first release's scalar env
(commit 7da35bf; today's ParallelEnv is the one-copy view of the batched world, docs/benchmarks.md). The two
cannot run in one process, so each round runs, each in a new process: the scalar env of the --first-release
tree for --steps agent-steps (that tree's benchmarks/bench_env.py, bench_parallel: random actions, sensing table
off), then this checkout's make_vec_env(--copies, backend="batched") for --episodes whole episodes of every copy
(this tree's bench_env.bench_vec). Each round prints both rates, their ratio and the round's CPU steal; the
last lines give the median ratio and the target (20 x on paper, 10 x on hard). On a shared machine the two
rates move by a third from one process to the next, so one round says little: the rounds, in turn, are what
a standing rests on.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
from pathlib import Path

import envs
from envs.config import counted
from sb3_murppo.scripts.cpu_steal import StealMeter, run_reporting_steal, steal_percent
from sb3_murppo.scripts.help import command_parser, count_error

ROOT = Path(__file__).resolve().parent.parent

TARGETS = {"paper": 20.0, "hard": 10.0}
"""The batched world's targets: 256 copies against the scalar env's agent-steps/s, per scenario."""

# The first release's bench_parallel takes (scenario, track, agent_steps), this tree's (scenario, agent_steps,
# track_sensing_table): the sensing table is switched off by whichever name the tree's function has.
SCALAR_RATE = """
import inspect
from bench_env import bench_parallel
table = "track" if "track" in inspect.signature(bench_parallel).parameters else "track_sensing_table"
print(bench_parallel({scenario!r}, agent_steps={steps}, **{{table: False}}))
"""

BATCHED_RATE = """
from bench_env import bench_vec
print(bench_vec({scenario!r}, "batched", {copies}, {steps}))
"""


def rate_in_new_process(tree: Path, code: str) -> float:
    """Agent-steps/s that ``code`` prints, run by this Python in a new process in ``tree``, whose packages and
    benchmarks/ come first on its import path."""
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), str(tree / "benchmarks")])}
    result = subprocess.run([sys.executable, "-c", code], cwd=tree, env=environment, capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"the benchmark in {tree} failed:\n{result.stderr[-2000:]}")
    return float(result.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__)
    parser.add_argument("--first-release", required=True, type=Path,
                        help="a checkout of the first release (git worktree add DIR 7da35bf)")
    parser.add_argument("--scenario", default="paper", choices=envs.SCENARIOS)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--steps", type=int, default=240_000, help="agent-steps of the scalar env per round")
    parser.add_argument("--episodes", type=int, default=60,
                        help="whole episodes of every batched copy per round")
    parser.add_argument("--copies", type=int, default=256)
    args = parser.parse_args(argv)
    if problem := count_error(args, "--rounds", "--steps", "--episodes", "--copies"):
        parser.error(problem)
    first_release = args.first_release.resolve()
    if not (first_release / "benchmarks" / "bench_env.py").is_file() or not (first_release / "envs").is_dir():
        parser.error(f"--first-release {args.first_release} is invalid: a checkout with benchmarks/bench_env.py and "
                     f"envs/ (git worktree add {args.first_release} 7da35bf)")
    config = envs.make_config(scenario=args.scenario)
    batched_steps = args.episodes * config.max_steps * args.copies * config.n_uavs
    print(f"scenario={args.scenario}: the scalar env of {first_release} ({args.steps} agent-steps) against "
          f"{args.copies} batched copies of this checkout ({counted(args.episodes, 'whole episode')} each), "
          f"each in a new process, {counted(args.rounds, 'round')}")
    print(f"{'round':>5}{'scalar env':>14}{f'{args.copies} batched':>16}{'ratio':>9}{'CPU steal':>11}")
    ratios = []
    for round_number in range(1, args.rounds + 1):
        meter = StealMeter()
        scalar = rate_in_new_process(first_release, SCALAR_RATE.format(scenario=args.scenario, steps=args.steps))
        batched = rate_in_new_process(ROOT, BATCHED_RATE.format(scenario=args.scenario, copies=args.copies,
                                                                steps=batched_steps))
        ratios.append(batched / scalar)
        steal = steal_percent(meter.share())
        print(f"{round_number:>5}{scalar:>14,.0f}{batched:>16,.0f}{ratios[-1]:>8.1f}x{steal:>11}", flush=True)
    median = statistics.median(ratios)
    target = TARGETS.get(args.scenario) if args.copies == 256 else None  # the targets are set for 256 copies
    rounds_met = "" if target is None else f", {sum(r >= target for r in ratios)} of {args.rounds} rounds at or over it"
    print(f"median ratio: {median:.1f} x; target: "
          f"{f'{target:g} x' if target else 'none set for this scenario and copy count'}{rounds_met}")


if __name__ == "__main__":
    sys.exit(run_reporting_steal(main))
