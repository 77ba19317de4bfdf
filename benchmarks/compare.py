"""The paper's comparison (Figure 7): MURPPO vs IPPO, MAPPO, MAA2C, over seeds, with error bars.

    python benchmarks/compare.py [--scenario paper] [--seeds 5] [--episodes 1000] [--workers N]
                                 [--out results/paper] [--ablation]

Every run trains one algorithm from its ``hyperparams/<algo>.yml`` (key ``RadiationSearch-v0``)
for ``--episodes`` training episodes of T steps (``n_timesteps = episodes × T × m``), with
seed s for s in 0..seeds-1; runs execute in parallel processes (``--workers``, default the
core count, one torch thread each). Written to ``--out``:

* ``curves.csv``: per training episode of every run: localization rate, team and per-UAV reward;
* ``kl.csv``: per update of every run: approx KL per UAV (Figure 8);
* ``final_eval.csv``: the final model on 200 fixed evaluation episodes (seeds 10000..), greedy
  and sampled actions; the reference policies on the same episodes;
* ``results.md``: mean ± 95 % CI over seeds of the rate over the last 300 training episodes,
  of the final greedy and sampled evaluation, of the mean localization error, and the episodes
  to reach half the final rate; a paired (same seed) comparison against MURPPO;
* ``figure6_rewards.png``, ``figure7_localization_rate.png``, ``figure8_kl.png``,
  ``figure5_snapshot.png`` (made by ``benchmarks/plot.py``, which can remake them from the CSVs).

``--ablation`` adds MURPPO with each of its ingredients switched off (separate clip terms,
ε-greedy, detection hold, separate learning rates).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ALGOS = ("murppo", "ippo", "mappo", "maa2c")
ABLATIONS = {
    "murppo-no_separate_clip": ("murppo", {"separate_clip": False}),
    "murppo-no_epsilon_greedy": ("murppo", {"epsilon_greedy": False}),
    "murppo-no_hold": ("murppo", {"detection_hold": False}),
    "murppo-no_separate_lr": ("murppo", {"critic_learning_rate": None}),
}
EVAL_SEED = 10_000
LAST_EPISODES = 300


def load_hyperparams(algo: str) -> dict:
    """The YAML's ``RadiationSearch-v0`` block with rl-zoo's string forms turned into objects."""
    from torch import nn  # noqa: F401  (policy_kwargs strings name nn.*)

    from sb3_murppo.zoo import hyperparams_path

    with open(hyperparams_path(algo)) as f:
        params = dict(yaml.safe_load(f)["RadiationSearch-v0"])
    if isinstance(params.get("policy_kwargs"), str):
        params["policy_kwargs"] = eval(params["policy_kwargs"])  # rl-zoo3 does the same
    return params


def _memory_writer():
    """An SB3 logger output (a ``KVWriter``, which SB3's ``Logger.dump`` requires) keeping every row."""
    from stable_baselines3.common.logger import KVWriter

    class MemoryWriter(KVWriter):
        def __init__(self):
            self.rows: list[dict] = []

        def write(self, key_values, key_excluded, step=0):
            self.rows.append({"timesteps": step,
                              **{k: v for k, v in key_values.items() if isinstance(v, (int, float))}})

        def close(self):
            pass

    return MemoryWriter()


def train_one(run: str, algo: str, overrides: dict, seed: int, scenario: str, episodes: int,
              eval_episodes: int) -> dict:
    """Train one (algorithm, seed), evaluate it, return its curves and metrics."""
    import torch as th
    from stable_baselines3.common.logger import Logger

    import envs
    from sb3_murppo import ALGOS as CLASSES
    from sb3_murppo.common.evaluation import evaluate_team, model_policy

    th.set_num_threads(1)
    params = load_hyperparams(algo)
    params.update(overrides)
    env_kwargs = {**params.pop("env_kwargs", {}), "scenario": scenario}
    n_envs = params.pop("n_envs", 1)
    params.pop("n_timesteps", None)
    config = envs.make_config(**env_kwargs)
    venv = envs.make_vec_env(n_envs=n_envs, seed=seed, **env_kwargs)
    model = CLASSES[algo](env=venv, seed=seed, verbose=0, **params)
    writer = _memory_writer()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    start = time.perf_counter()
    model.learn(episodes * config.max_steps * config.n_uavs)
    train_seconds = time.perf_counter() - start
    model.logger.dump(model.num_timesteps)  # the last update's records (SB3 dumps them at the next rollout)
    venv.close()
    history = model.team_stats.history[:episodes]
    eval_env = envs.RadiationSearchEnv(**env_kwargs)
    greedy = evaluate_team(eval_env, model_policy(model, eval_env, deterministic=True), eval_episodes, EVAL_SEED)
    sampled = evaluate_team(eval_env, model_policy(model, eval_env, deterministic=False), eval_episodes, EVAL_SEED)
    kl = [{"update": i, "timesteps": row["timesteps"],
           **{f"approx_kl_uav_{a}": row.get(f"train/approx_kl/uav_{a}", math.nan) for a in range(config.n_uavs)}}
          for i, row in enumerate(r for r in writer.rows if "train/approx_kl" in r)]
    snapshot = None
    if seed == 0 and algo == "murppo" and not overrides:
        snapshot = str(Path(os.environ.get("COMPARE_OUT", ".")) / "murppo_seed0.zip")
        model.save(snapshot)
    return {"run": run, "algo": algo, "seed": seed, "history": history, "kl": kl, "n_uavs": config.n_uavs,
            "greedy": greedy, "sampled": sampled, "train_seconds": train_seconds, "snapshot": snapshot}


def reference_rows(scenario: str, eval_episodes: int) -> list[dict]:
    import envs
    from envs.reference_policies import make_reference_policy
    from sb3_murppo.common.evaluation import evaluate_team

    env = envs.RadiationSearchEnv(scenario=scenario, track_sensing_table=False)
    rows = []
    for name in ("random", "sweep", "oracle"):
        policy = make_reference_policy(name, env, **({"seed": 0} if name == "random" else {}))
        rows.append({"run": name, "metrics": evaluate_team(env, policy, eval_episodes, EVAL_SEED)})
    return rows


def episodes_to_half(rates: np.ndarray, final: float, window: int = 50) -> float:
    """First episode where the moving average (``window``) reaches half the final rate."""
    if len(rates) == 0 or not final > 0:
        return math.nan
    smooth = np.convolve(rates, np.ones(window) / window, mode="valid") if len(rates) >= window else rates
    hits = np.flatnonzero(smooth >= 0.5 * final)
    return float(hits[0] + (window - 1 if len(rates) >= window else 0)) if len(hits) else math.nan


def write_outputs(out: Path, results: list[dict], references: list[dict], scenario: str, seeds: int,
                  episodes: int, eval_episodes: int, command: str, elapsed: float) -> None:
    from sb3_murppo.common.stats import mean_confidence_interval, paired_difference

    out.mkdir(parents=True, exist_ok=True)
    m = results[0]["n_uavs"]
    with open(out / "curves.csv", "w", newline="") as f:
        fields = ["run", "algo", "seed", "episode", "localization_rate", "team_reward",
                  *[f"reward_uav_{i}" for i in range(m)]]
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in results:
            for h in r["history"]:
                w.writerow({"run": r["run"], "algo": r["algo"], "seed": r["seed"], **h})
    with open(out / "kl.csv", "w", newline="") as f:
        fields = ["run", "algo", "seed", "update", "timesteps", *[f"approx_kl_uav_{i}" for i in range(m)]]
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in results:
            for row in r["kl"]:
                w.writerow({"run": r["run"], "algo": r["algo"], "seed": r["seed"], **row})
    with open(out / "final_eval.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", "seed", "mode", "localization_rate", "localization_error", "team_reward"])
        for r in results:
            for mode in ("greedy", "sampled"):
                e = r[mode]
                w.writerow([r["run"], r["seed"], mode, e["localization_rate"], e["localization_error"],
                            e["team_reward"]])
        for ref in references:
            e = ref["metrics"]
            w.writerow([ref["run"], "", "policy", e["localization_rate"], e["localization_error"], e["team_reward"]])

    def fmt(values) -> str:
        mean, half = mean_confidence_interval(np.asarray(values, dtype=np.float64))
        if math.isnan(mean):
            return "–"
        return f"{mean:.3f}" if math.isnan(half) else f"{mean:.3f} ± {half:.3f}"

    runs = list(dict.fromkeys(r["run"] for r in results))
    per_run = {run: sorted((r for r in results if r["run"] == run), key=lambda r: r["seed"]) for run in runs}
    last = {run: [np.mean([h["localization_rate"] for h in r["history"][-LAST_EPISODES:]]) for r in rs]
            for run, rs in per_run.items()}
    lines = [f"# Comparison on the `{scenario}` scenario", "",
             f"Command: `{command}`  ", f"{seeds} seeds, {episodes} training episodes per run, final evaluation on "
             f"{eval_episodes} fixed episodes (seeds {EVAL_SEED}..{EVAL_SEED + eval_episodes - 1}); "
             f"wall time {elapsed / 60:.1f} min. Mean ± 95 % CI over seeds (t distribution).", "",
             f"| run | rate, last {LAST_EPISODES} training episodes | final eval, greedy | final eval, sampled | "
             "mean error (m), sampled | episodes to half the final rate | train time (s) |",
             "|---|---|---|---|---|---|---|"]
    for run, rs in per_run.items():
        errors = [r["sampled"]["localization_error"] for r in rs if r["sampled"]["localization_error"] is not None]
        halves = [episodes_to_half(np.array([h["localization_rate"] for h in r["history"]]), final)
                  for r, final in zip(rs, last[run])]
        lines.append(f"| {run} | {fmt(last[run])} | {fmt([r['greedy']['localization_rate'] for r in rs])} | "
                     f"{fmt([r['sampled']['localization_rate'] for r in rs])} | {fmt(errors)} | {fmt(halves)} | "
                     f"{fmt([r['train_seconds'] for r in rs])} |")
    for ref in references:
        e = ref["metrics"]
        mean, half = mean_confidence_interval(np.array(e["localization_rate_per_episode"]))
        err = "–" if e["localization_error"] is None else f"{e['localization_error']:.3f}"
        lines.append(f"| {ref['run']} (reference policy; CI over episodes) | – | {mean:.3f} ± {half:.3f} | – | "
                     f"{err} | – | – |")
    if "murppo" in per_run:
        lines += ["", f"Paired by seed, MURPPO minus each run (rate over the last {LAST_EPISODES} training episodes; "
                  "sampled final evaluation):", "", "| run | Δ last-300 rate | Δ final sampled rate |", "|---|---|---|"]
        base = per_run["murppo"]
        for run, rs in per_run.items():
            if run == "murppo" or len(rs) != len(base):
                continue
            d_last = paired_difference(last["murppo"], last[run])
            d_eval = paired_difference([r["sampled"]["localization_rate"] for r in base],
                                       [r["sampled"]["localization_rate"] for r in rs])
            lines.append(f"| {run} | {d_last[0]:+.3f} ± {d_last[1]:.3f} | {d_eval[0]:+.3f} ± {d_eval[1]:.3f} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper", choices=["paper", "easy", "hard"])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=1000, help="training episodes per run")
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    parser.add_argument("--ablation", action="store_true", help="also MURPPO with each ingredient off")
    parser.add_argument("--out", type=str, default=None, help="output folder (default results/<scenario>)")
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.episodes < 1 or args.eval_episodes < 1 or args.workers < 1:
        parser.error("--seeds, --episodes, --eval-episodes and --workers must be >= 1")
    out = Path(args.out or ROOT / "results" / args.scenario)
    out.mkdir(parents=True, exist_ok=True)
    os.environ["COMPARE_OUT"] = str(out)
    jobs = [(algo, algo, {}) for algo in args.algos]
    if args.ablation:
        jobs += [(name, algo, overrides) for name, (algo, overrides) in ABLATIONS.items()]
    tasks = [(run, algo, overrides, seed) for run, algo, overrides in jobs for seed in range(args.seeds)]
    command = "python benchmarks/compare.py " + " ".join(argv if argv is not None else sys.argv[1:])
    start = time.perf_counter()
    results = []
    from tqdm.auto import tqdm

    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(train_one, run, algo, overrides, seed, args.scenario, args.episodes,
                               args.eval_episodes) for run, algo, overrides, seed in tasks]
        for future in tqdm(as_completed(futures), total=len(futures), desc="runs", unit="run"):
            results.append(future.result())
    references = reference_rows(args.scenario, args.eval_episodes)
    order = {run: i for i, (run, _, _) in enumerate(jobs)}
    results.sort(key=lambda r: (order[r["run"]], r["seed"]))
    write_outputs(out, results, references, args.scenario, args.seeds, args.episodes, args.eval_episodes, command,
                  time.perf_counter() - start)
    if not args.no_plots:
        from benchmarks.plot import make_figures

        oracle = next(r["metrics"]["localization_rate"] for r in references if r["run"] == "oracle")
        make_figures(out, oracle_rate=oracle, scenario=args.scenario)
    return 0


if __name__ == "__main__":
    sys.exit(main())
