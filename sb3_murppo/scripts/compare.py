"""The paper's comparison (Figure 7): MURPPO vs IPPO, MAPPO, MAA2C, over seeds, with error bars.

    sb3-murppo compare [--scenario paper] [--seeds 5] [--episodes 1000] [--workers N]
                                 [--out logs/results/paper] [--ablation] [--learned] [--archived] [--runs NAME ...]
                                 [--engine local|ray [--address ADDRESS] [--num-gpus G]] [--n-uavs M]
                                 [--params KEY:VALUE ...]

Every run trains one algorithm from its ``hyperparams/<algo>.yml`` (key ``RadiationSearch-v0``)
for ``--episodes`` training episodes of T steps (``n_timesteps = episodes × T × m``), with
seed s for s in 0..seeds-1. Every training run and every final evaluation is one task of
``--engine`` (``sb3_murppo.engines``): ``local``, parallel processes (``--workers``, default the
core count, one torch thread each), or ``ray``, one Ray task each (one CPU, ``--num-gpus``) on
the cluster at ``--address`` / ``$RAY_ADDRESS`` or on a local Ray instance. Both give the same
numbers for the same seeds. A task that fails is retried once, then reported by name; the other
runs go on, their results are written, and the exit status is 1. Every finished run is kept in
``--out`` (``runs/<run>_seed<s>.json`` and ``models/<run>_seed<s>.zip``): rerunning the same
command trains only the runs that are missing (a run there with other settings is an error).
``--stack-seeds`` trains the seeds of every MURPPO and IPPO run (feedforward, no warm start) stacked, in
one task per worker at most (consecutive seeds): ``sb3_murppo.common.learning.stacked_seeds``, S·m per-UAV
networks on S groups of copies, each seed equal to its lone run bit for bit, so the records and results
are those of the seed-by-seed runs. MAPPO and MAA2C, whose actor the team shares, and the other runs
train seed by seed.
Written to ``--out``:

* ``curves.csv``: per training episode of every run: localization rate, team and per-UAV reward;
* ``kl.csv``: per update of every run: approx KL per UAV (Figure 8);
* ``final_eval.csv``: the final model on ``--eval-episodes`` fixed episodes of the preset's cell of
  the evaluation protocol (``sb3_murppo.evaluation.protocol``, seeds 500000..), greedy and sampled, at ε = 0,
  with its normalized score (0 = random, 1 = oracle on the same episodes); the reference policies
  on the same episodes;
* ``results.md``: mean ± 95 % CI over seeds of the rate over the last 300 training episodes,
  of the final greedy and sampled evaluation, of the mean localization error, and the episodes
  to reach half the final rate; a paired (same seed) comparison against MURPPO;
* ``figure6_rewards.png``, ``figure7_localization_rate.png``, ``figure8_kl.png``,
  ``figure5_snapshot.png`` (made by ``sb3-murppo plot``, which can remake them from the CSVs).

``--ablation`` adds MURPPO with each of its ingredients switched off (separate clip terms,
ε-greedy, detection hold, separate learning rates). ``--learned`` adds the learned configurations of
``hyperparams/learned/`` (each with its own training budget, its YAML's ``n_timesteps``), ``--archived``
the superseded ones of ``hyperparams/archive/`` that the docs report (``murppo-executed``: MURPPO as
before ``docs/model.md`` §9.4, the actor also learning from the hold's and ε's actions; ``murppo-scratch``
and ``murppo-warm``: earlier learned MURPPO configurations). ``--runs`` picks runs by name. ``--params`` overrides
constructor arguments of every run (rl-zoo3's ``key:value`` form) and renames the runs ``<run>+key=value``.

Every rate is the fraction of steps localized. The training rate is measured with the run's own
exploration in force (the ε column); the final evaluation is always at ε = 0.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

from envs.config import counted
from sb3_murppo.scripts.help import command_parser, count_error, flags_set

ALGOS = ("murppo", "ippo", "mappo", "maa2c")
ABLATIONS = {
    "murppo-no_separate_clip": ("murppo", {"separate_clip": False}),
    "murppo-no_epsilon_greedy": ("murppo", {"epsilon_greedy": False}),
    "murppo-no_hold": ("murppo", {"detection_hold": False}),
    "murppo-no_separate_lr": ("murppo", {"critic_learning_rate": None}),
}
LAST_EPISODES = 300


def learned_runs(archived: bool = False) -> dict[str, tuple[str, str]]:
    """Run name → (algorithm, configuration key) of every learned configuration
    ``hyperparams/learned/<algo>[-<name>].yml`` (``<algo>.yml`` runs as ``<algo>-learned``, ``<algo>-<name>.yml``
    as ``<algo>-<name>``), or with ``archived`` of every ``hyperparams/archive/<algo>-<name>.yml`` (as
    ``<algo>-<name>``; its key ``archive/<algo>-<name>``)."""
    from sb3_murppo import ALGO_NAMES
    from sb3_murppo.zoo_arguments import hyperparams_path

    folder = hyperparams_path("murppo", learned=True).parent
    if archived:
        folder = folder.parent / "archive"
    runs = {}
    for path in sorted(folder.glob("*.yml")):
        algo = path.stem.split("-")[0]
        if algo in ALGO_NAMES:
            key = f"archive/{path.stem}" if archived else path.stem
            runs[f"{algo}-learned" if path.stem == algo else path.stem] = (algo, key)
    return runs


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


def exploration_label(algo: str, params: dict) -> str:
    """The ε in force during training, as the results tables print it."""
    from sb3_murppo import ALGOS as CLASSES

    if not issubclass(CLASSES[algo], CLASSES["murppo"]):
        return "none"
    defaults = {"murppo": True, "ippo": False}
    if not params.get("epsilon_greedy", defaults[algo]):
        return "none"
    floor = params.get("exploration_final_eps", 0.1)
    return f"1.0→{floor:g}" + ("" if params.get("epsilon_breaks_hold", True) else ", holds kept")


def _run_setting(algo: str, overrides: dict, scenario: str, episodes: int | None, learned_key: str | None,
                 n_uavs: int | None) -> tuple[dict, dict, int, int, int]:
    """A run's constructor arguments, env options, copies, training episodes and timesteps per episode."""
    import envs
    from sb3_murppo.zoo import algorithm_hyperparams

    params = algorithm_hyperparams(learned_key or algo, learned=learned_key is not None)
    params.update(overrides)
    env_kwargs = {**params.pop("env_kwargs", {}), "scenario": scenario}
    if n_uavs is not None:
        env_kwargs["n_uavs"] = n_uavs
    n_envs = params.pop("n_envs", 1)
    n_timesteps = params.pop("n_timesteps", None)
    config = envs.make_config(**env_kwargs)
    per_episode = config.max_steps * config.n_uavs
    if episodes is None:
        episodes = int(n_timesteps // per_episode)
    return params, env_kwargs, n_envs, episodes, per_episode


def _run_result(model, run: str, algo: str, seed: int, params: dict, env_kwargs: dict, episodes: int,
                rows: list[dict], uav_keys: list[int], train_seconds: float, out: str) -> dict:
    """Save a trained run's model under ``out/models/`` and return its record: curves, per-update KL of its
    UAVs (``uav_keys``: their indices in the logged rows) and settings."""
    history = model.team_stats.history[:episodes]
    kl = [{"update": i, "timesteps": row["timesteps"],
           **{f"approx_kl_uav_{a}": row.get(f"train/approx_kl/uav_{key}", math.nan) for a, key in enumerate(uav_keys)}}
          for i, row in enumerate(r for r in rows if "train/approx_kl" in r)]
    models = Path(out) / "models"
    models.mkdir(parents=True, exist_ok=True)
    path = models / f"{run}_seed{seed}.zip"
    model.save(path)
    return {"run": run, "algo": algo, "seed": seed, "history": history, "kl": kl, "n_uavs": model.n_uavs,
            "train_seconds": train_seconds, "model": str(path), "episodes": episodes,
            "exploration": exploration_label(algo, params), "env_kwargs": env_kwargs,
            "warm_start": getattr(model, "warm_start_metrics", None)}


def train_one(run: str, algo: str, overrides: dict, seed: int, scenario: str, episodes: int | None,
              learned_key: str | None, out: str, n_uavs: int | None = None, num_threads: int = 1) -> dict:
    """Train one (run, seed), save the final model under ``out/models/``; return its curves."""
    import torch as th
    from stable_baselines3.common.logger import Logger

    import envs
    from sb3_murppo import ALGOS as CLASSES

    th.set_num_threads(num_threads)
    params, env_kwargs, n_envs, episodes, per_episode = _run_setting(algo, overrides, scenario, episodes,
                                                                     learned_key, n_uavs)
    venv = envs.make_vec_env(n_envs=n_envs, seed=seed, **env_kwargs)
    model = CLASSES[algo](env=venv, seed=seed, verbose=0, **params)
    writer = _memory_writer()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    start = time.perf_counter()
    model.learn(episodes * per_episode)
    train_seconds = time.perf_counter() - start
    model.logger.dump(model.num_timesteps)  # the last update's records (SB3 dumps them at the next rollout)
    venv.close()
    return _run_result(model, run, algo, seed, params, env_kwargs, episodes, writer.rows, list(range(model.n_uavs)),
                       train_seconds, out)


def can_stack(algo: str, overrides: dict, learned_key: str | None) -> bool:
    """Whether ``--stack-seeds`` trains this run's seeds in one process (MURPPO and IPPO, feedforward, no warm
    start: ``sb3_murppo.common.learning.stacked_seeds``); the others train seed by seed."""
    from sb3_murppo import ALGOS as CLASSES
    from sb3_murppo.common.learning.stacked_seeds import check_stackable
    from sb3_murppo.zoo import algorithm_hyperparams

    params = {**algorithm_hyperparams(learned_key or algo, learned=learned_key is not None), **overrides}
    try:
        check_stackable(CLASSES[algo], params.get("policy", "MlpPolicy"), params)
    except ValueError:
        return False
    return True


def seed_stacks(seeds: list[int], workers: int) -> list[list[int]]:
    """A run's seeds as stacks of consecutive seeds, one per worker at most (the workers share the run)."""
    return [[seeds[i] for i in part] for part in np.array_split(np.arange(len(seeds)), min(workers, len(seeds)))]


def train_stack(run: str, algo: str, overrides: dict, seeds: list[int], scenario: str, episodes: int | None,
                learned_key: str | None, out: str, n_uavs: int | None = None, num_threads: int = 1) -> list[dict]:
    """Train the seeds of one run stacked in this process (each equal to its lone run, bit for bit), save the
    models under ``out/models/``; return one record per seed, as :func:`train_one` does."""
    import torch as th
    from stable_baselines3.common.logger import Logger

    from sb3_murppo import ALGOS as CLASSES
    from sb3_murppo.common.learning.stacked_seeds import StackedSeeds

    th.set_num_threads(num_threads)
    params, env_kwargs, n_envs, episodes, per_episode = _run_setting(algo, overrides, scenario, episodes,
                                                                     learned_key, n_uavs)
    policy = params.pop("policy", "MlpPolicy")
    stack = StackedSeeds(CLASSES[algo], seeds, n_envs=n_envs, env_kwargs=env_kwargs, policy=policy, verbose=0,
                         **params)
    writer = _memory_writer()
    stack.model.set_logger(Logger(folder=None, output_formats=[writer]))
    start = time.perf_counter()
    stack.learn(episodes * per_episode)
    train_seconds = (time.perf_counter() - start) / len(seeds)  # each run's share of the stack's time
    stack.model.logger.dump(stack.model.num_timesteps)
    team = stack.env.team_size
    rows = [{**row, "timesteps": row["timesteps"] // len(seeds)} for row in writer.rows]  # each run's own count
    return [_run_result(model, run, algo, seed, params, env_kwargs, episodes, rows,
                        list(range(index * team, (index + 1) * team)), train_seconds, out)
            for index, (seed, model) in enumerate(zip(seeds, stack.split()))]


def final_evaluation(results: list[dict], scenario: str, eval_episodes: int, workers: int, engine: str = "local",
                     address: str | None = None, num_gpus: float = 0.0, num_threads: int = 1):
    """Every final model greedy and sampled, with random, sweep and oracle, on the preset's protocol cell."""
    from sb3_murppo.evaluation import protocol

    runs = list(dict.fromkeys(r["run"] for r in results))
    specs = [protocol.PolicySpec("sweep")]
    specs += [protocol.PolicySpec(run, tuple(r["model"] for r in sorted(results, key=lambda r: r["seed"])
                                             if r["run"] == run)) for run in runs]
    cell = protocol.preset_cell(scenario, results[0]["n_uavs"])
    evaluation = protocol.evaluate(specs, episodes=eval_episodes, workers=workers, cells=[cell], engine=engine,
                                   address=address, num_gpus=num_gpus, num_threads=num_threads)
    return evaluation, cell


def episodes_to_half(rates: np.ndarray, final: float, window: int = 50) -> float:
    """First episode where the moving average (``window``) reaches half the final rate."""
    if len(rates) == 0 or not final > 0:
        return math.nan
    smooth = np.convolve(rates, np.ones(window) / window, mode="valid") if len(rates) >= window else rates
    hits = np.flatnonzero(smooth >= 0.5 * final)
    return float(hits[0] + (window - 1 if len(rates) >= window else 0)) if len(hits) else math.nan


def final_rows(evaluation, cell, results: list[dict]) -> tuple[list[dict], list[dict]]:
    """Per (run, seed, mode) and per reference policy: rate, normalized score, error, team reward."""
    per = evaluation.rows[cell.name]

    def row(episodes: list[dict]) -> dict:
        rate = float(np.mean([e["localization_rate"] for e in episodes]))
        errors = [e["localization_error"] for e in episodes if e["localization_error"] is not None]
        return {"localization_rate": rate, "normalized_score": evaluation.normalized_rate(cell.name, rate),
                "localization_error": float(np.mean(errors)) if errors else None,
                "team_reward": float(np.mean([e["team_reward"] for e in episodes])),
                "rates": [e["localization_rate"] for e in episodes]}

    seeds = {}
    for r in results:
        seeds.setdefault(r["run"], []).append(r["seed"])
    learned = []
    for run, run_seeds in seeds.items():
        for mode in ("greedy", "sampled"):
            for index, seed in enumerate(sorted(run_seeds)):
                learned.append({"run": run, "seed": seed, "mode": mode, **row(per[f"{run}/{mode}"][index])})
    references = [{"run": name, "seed": "", "mode": "policy", **row(per[f"{name}/policy"][0])}
                  for name in ("random", "sweep", "oracle")]
    return learned, references


RESULTS_TITLE = "# Comparison on the `{scenario}` scenario, m = {m} UAVs"
"""The first line of a compare folder's ``results.md``: where ``plot`` reads the folder's scenario."""
_RESULTS_TITLE_READ = re.compile(r"# Comparison on the `(?P<scenario>[^`]+)` scenario(, m = [0-9]+ UAVs)?")
"""``RESULTS_TITLE`` read back; older folders' titles end before the team size."""


def results_scenario(folder: Path) -> str | None:
    """The scenario a compare output folder's runs trained on, from its ``results.md`` title (None without)."""
    path = Path(folder) / "results.md"
    if not path.is_file():
        return None
    with open(path, encoding="utf-8") as f:
        title = f.readline().rstrip("\n")
    match = _RESULTS_TITLE_READ.fullmatch(title)
    return match["scenario"] if match else None


def write_outputs(out: Path, results: list[dict], finals: list[dict], references: list[dict], scenario: str,
                  seeds: int, eval_episodes: int, command: str, elapsed: float, failed: list[str] = ()) -> None:
    from sb3_murppo.evaluation.intervals import format_interval as interval
    from sb3_murppo.evaluation.intervals import mean_confidence_interval, paired_difference
    from sb3_murppo.evaluation.protocol import EPISODE_SEED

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
        w.writerow(["run", "seed", "mode", "localization_rate", "normalized_score", "localization_error",
                    "team_reward"])
        for e in [*finals, *references]:
            w.writerow([e["run"], e["seed"], e["mode"], e["localization_rate"], e["normalized_score"],
                        e["localization_error"], e["team_reward"]])

    def fmt(values, digits: int = 3) -> str:
        return interval(*mean_confidence_interval(np.asarray(values, dtype=np.float64)), digits=digits)

    runs = list(dict.fromkeys(r["run"] for r in results))
    per_run = {run: sorted((r for r in results if r["run"] == run), key=lambda r: r["seed"]) for run in runs}
    last = {run: [np.mean([h["localization_rate"] for h in r["history"][-LAST_EPISODES:]]) if r["history"]
                  else math.nan for r in rs]  # nan: no training episode ended, shown as a dash
            for run, rs in per_run.items()}

    # the window the training rate is read over: the last 300 episodes, or all of them in a shorter run
    window = min(LAST_EPISODES, max((r["episodes"] for rs in per_run.values() for r in rs), default=LAST_EPISODES))

    def final(run: str, mode: str, key: str) -> list:
        return [e[key] for e in finals if e["run"] == run and e["mode"] == mode and e[key] is not None]

    lines = [RESULTS_TITLE.format(scenario=scenario, m=m), "",
             f"Command: `{command}`  ",
             f"{seeds} seed{'s' if seeds != 1 else ''} per run; final evaluation on {eval_episodes} fixed episodes "
             f"of the evaluation protocol's `{scenario}` cell (seeds {EPISODE_SEED}.."
             f"{EPISODE_SEED + eval_episodes - 1}) at ε = 0; wall time {elapsed / 60:.1f} min. "
             + ("Mean ± 95 % CI over seeds (t distribution). " if seeds > 1 else
                "One seed: its values, without an interval over seeds. ")
             + "Every rate is the fraction of steps localized; "
             "the training rate is measured with the run's own exploration "
             "(column ε) in force; normalized = (rate − random) / (oracle − random) on the evaluation episodes.", "",
             f"| run | ε in training | training episodes | training rate, last {counted(window, 'episode')} | "
             "final greedy rate (ε = 0) | final sampled rate (ε = 0) | normalized, greedy | normalized, sampled | "
             "mean error (m), greedy | episodes to half the final rate | train time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for run, rs in per_run.items():
        halves = [episodes_to_half(np.array([h["localization_rate"] for h in r["history"]]), value)
                  for r, value in zip(rs, last[run])]
        lines.append(f"| {run} | {rs[0]['exploration']} | {rs[0]['episodes']} | {fmt(last[run])} | "
                     f"{fmt(final(run, 'greedy', 'localization_rate'))} | "
                     f"{fmt(final(run, 'sampled', 'localization_rate'))} | "
                     f"{fmt(final(run, 'greedy', 'normalized_score'))} | "
                     f"{fmt(final(run, 'sampled', 'normalized_score'))} | "
                     f"{fmt(final(run, 'greedy', 'localization_error'))} | {fmt(halves, digits=1)} | "
                     f"{fmt([r['train_seconds'] for r in rs], digits=1)} |")
    for e in references:
        mean, half = mean_confidence_interval(np.array(e["rates"]))
        err = "–" if e["localization_error"] is None else f"{e['localization_error']:.1f}"
        normalized = "–" if e["normalized_score"] is None else f"{e['normalized_score']:.3f}"
        lines.append(f"| {e['run']} (reference policy; CI over episodes) | – | – | – | {interval(mean, half)} | – | "
                     f"{normalized} | – | {err} | – | – |")
    warm = [(run, rs[0]["warm_start"]) for run, rs in per_run.items() if rs[0].get("warm_start")]
    if warm:
        lines += ["", "Warm starts (behaviour cloning, first seed): " + "; ".join(
            f"{run}: move accuracy {w['accuracy_move']:.2f}, scan accuracy {w['accuracy_scan']:.2f}"
            for run, w in warm)]
    if "murppo" in per_run and any(run != "murppo" and len(rs) == len(per_run["murppo"])
                                   for run, rs in per_run.items()):  # a run to pair MURPPO with, seed by seed
        lines += ["", "Paired by seed, MURPPO minus each run (training rate over the last "
                  f"{counted(window, 'episode')}; final greedy evaluation):", "",
                  "| run | Δ training rate | Δ final greedy rate |", "|---|---|---|"]
        base = per_run["murppo"]
        for run, rs in per_run.items():
            if run == "murppo" or len(rs) != len(base):
                continue
            d_last = paired_difference(last["murppo"], last[run])
            d_eval = paired_difference(final("murppo", "greedy", "localization_rate"),
                                       final(run, "greedy", "localization_rate"))
            lines.append(f"| {run} | {interval(*d_last, sign='+')} | {interval(*d_eval, sign='+')} |")
    if failed:
        lines += ["", f"Missing ({counted(len(failed), 'run')} failed after a retry; rerun the same command to train "
                  "them):", "",
                  *[f"- {failure}" for failure in failed]]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def run_key(run: str, algo: str, overrides: dict, seed: int, scenario: str, episodes: int | None,
            learned_key: str | None, hyperparams: dict, n_uavs: int | None = None) -> dict:
    """What makes a training run what it is: a finished run in ``--out`` is reused only when this matches
    (its YAML block ``hyperparams`` included, so an edited ``hyperparams/`` file is not mistaken for the one
    a run used)."""
    return {"run": run, "algo": algo, "overrides": overrides, "seed": seed, "scenario": scenario,
            "episodes": episodes, "learned_key": learned_key, **({} if n_uavs is None else {"n_uavs": n_uavs}),
            "hyperparams": hyperparams}


def run_record(out: Path, run: str, seed: int) -> Path:
    """Where a finished training run's curves and settings are kept (its model is in ``models/``)."""
    return out / "runs" / f"{run}_seed{seed}.json"


def as_json(value):
    """Plain JSON values (numpy scalars to floats and ints), so that a fresh and a reused run write the same."""
    return json.loads(json.dumps(value, default=lambda v: v.item() if hasattr(v, "item") else str(v)))


def finished_runs(out: Path, keys: list[dict]) -> dict[tuple[str, int], dict]:
    """The runs of ``keys`` that ``--out`` already holds, trained with the same settings; a clash is an error."""
    found = {}
    for key in keys:
        path = run_record(out, key["run"], key["seed"])
        if not path.exists():
            continue
        record, expected = json.loads(path.read_text()), as_json(key)
        if record["key"] != expected:
            changed = sorted(k for k in expected if expected[k] != record["key"].get(k))
            raise ValueError(f"--out {out}: run {key['run']} seed {key['seed']} there was trained with other "
                             f"settings ({', '.join(changed)}); use another --out or remove {path}")
        model = out / "models" / Path(record["result"]["model"]).name  # stored relative to --out
        if model.exists():
            found[key["run"], key["seed"]] = {**record["result"], "model": str(model)}
    return found


def main(argv: list[str] | None = None) -> int:
    import envs
    from sb3_murppo.common.files import atomic_write
    from sb3_murppo.engines import (
        EngineError,
        Task,
        add_engine_arguments,
        check_engine_arguments,
        engine_session,
        run_tasks,
    )
    from sb3_murppo.zoo_arguments import CheckedStoreDict, ListOnce, hyperparams_path

    parser = command_parser(__doc__)
    parser.add_argument("--scenario", default="paper", choices=list(envs.SCENARIOS))
    parser.add_argument("--n-uavs", type=int, default=None, help="team size m (default: the preset's, 3)")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=1000,
                        help="training episodes per run (learned configurations: their YAML's budget)")
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="local processes (engine local), CPUs of the local Ray instance (engine ray, no address)")
    add_engine_arguments(parser)
    parser.add_argument("--algos", nargs="+", action=ListOnce, default=list(ALGOS), choices=list(ALGOS))
    parser.add_argument("--ablation", action="store_true", help="also MURPPO with each ingredient off")
    parser.add_argument("--learned", action="store_true", help="also the learned configurations")
    parser.add_argument("--archived", action="store_true",
                        help="also the superseded configurations of hyperparams/archive/ that the docs report")
    parser.add_argument("--runs", nargs="+", action=ListOnce, default=None, metavar="RUN",
                        help="only these runs, by name: the --algos names, with --ablation "
                             f"{', '.join(ABLATIONS)}, with --learned {', '.join(learned_runs())}, with --archived "
                             f"{', '.join(learned_runs(archived=True))}")
    parser.add_argument("-params", "--params", nargs="+", action=CheckedStoreDict, default=None,
                        help="constructor overrides for every run, rl-zoo3's key:value form (e.g. "
                             "exploration_final_eps:0.02; not seed or verbose, which compare sets per run, nor "
                             "tensorboard_log: compare logs each run to its own curves.csv); each run's name gets "
                             "+key=value")
    parser.add_argument("--out", type=str, default=None,
                        help="output folder (default results/<scenario> in the current folder); runs it already "
                             "holds are not retrained")
    parser.add_argument("--stack-seeds", action="store_true",
                        help="train the seeds of each MURPPO and IPPO run in one process, stacked (each seed equal "
                             "to its lone run; the other runs train seed by seed)")
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)
    if problem := count_error(args, "--seeds", "--episodes", "--eval-episodes", "--workers"):
        parser.error(problem)
    check_engine_arguments(parser, args)
    if args.n_uavs is not None:
        from sb3_murppo.evaluation.protocol import check_localizing_team

        try:
            check_localizing_team(args.n_uavs, [args.scenario])
        except ValueError as error:
            parser.error(str(error))
    jobs = [(algo, algo, {}, None) for algo in args.algos]
    if args.ablation:
        jobs += [(name, algo, overrides, None) for name, (algo, overrides) in ABLATIONS.items()]
    if args.learned:
        jobs += [(name, algo, {}, key) for name, (algo, key) in learned_runs().items()]
    if args.archived:
        jobs += [(name, algo, {}, key) for name, (algo, key) in learned_runs(archived=True).items()]
    if args.runs is not None:
        unknown = sorted(set(args.runs) - {name for name, *_ in jobs})
        if unknown:
            parser.error(f"--runs {unknown}: allowed with these flags are {[name for name, *_ in jobs]}")
        jobs = [job for job in jobs if job[0] in args.runs]
    if args.params:
        from sb3_murppo import ALGOS as CLASSES
        from sb3_murppo.zoo import override_names

        for name, algo, _, _ in jobs:
            # each run logs to compare's own writer (curves.csv), which would leave a tensorboard_log unused
            allowed = override_names(CLASSES[algo]) - {"tensorboard_log"}
            unknown = sorted(set(args.params) - allowed)
            if unknown:
                parser.error(f"--params {unknown}: not a hyperparameter of {algo} (run {name}) that compare "
                             f"leaves to you; allowed are {sorted(allowed)}")
        suffix = "+" + ",".join(f"{k}={v}" for k, v in sorted(args.params.items()))
        if "/" in suffix or os.sep in suffix:
            parser.error(f"--params {suffix[1:]}: compare names each run's files by its overrides "
                         f"(<run>{suffix}), and a file name cannot hold '/'")
        jobs = [(name + suffix, algo, {**overrides, **args.params}, key) for name, algo, overrides, key in jobs]
    # absolute: a Ray worker does not run in this folder
    out = Path(args.out or Path("results") / args.scenario).resolve()
    episodes_given = bool(flags_set(parser, args, ("--episodes",), sys.argv[1:] if argv is None else argv))
    from sb3_murppo.zoo import hyperparams_block  # after the parse: it imports rl-zoo3, SB3 and torch

    keys = []
    for run, algo, overrides, key in jobs:
        block = hyperparams_block(hyperparams_path(key or algo, learned=key is not None))  # once per run
        episodes = None if key is not None and not episodes_given else args.episodes
        keys += [run_key(run, algo, overrides, seed, args.scenario, episodes, key, block, args.n_uavs)
                 for seed in range(args.seeds)]
    from sb3_murppo.common.files import ensure_writable, missing_folders, remove_empty

    created = missing_folders(out)  # removed again if nothing is written
    try:
        ensure_writable(out)
    except OSError as error:
        parser.error(f"--out {args.out or out}: cannot write there ({error.strerror})")
    try:
        done = finished_runs(out, keys)
    except ValueError as error:
        parser.error(str(error))
    command = "sb3-murppo compare " + " ".join(argv if argv is not None else sys.argv[1:])
    start = time.perf_counter()
    results = list(done.values())
    if done:
        print(f"Reusing {counted(len(done), 'finished run')} in {out}: " + ", ".join(f"{r} seed {s}" for r, s in done))
    by_run: dict[str, list[dict]] = {}  # the (run, seed) keys still to train, run by run
    for k in keys:
        if (k["run"], k["seed"]) not in done:
            by_run.setdefault(k["run"], []).append(k)
    stacked = {run for run, group in by_run.items()  # a run's keys differ only in the seed
               if args.stack_seeds and can_stack(group[0]["algo"], group[0]["overrides"], group[0]["learned_key"])}
    if args.stack_seeds and by_run:
        seed_by_seed = [run for run in by_run if run not in stacked]
        print("--stack-seeds: " + (f"stacking the seeds of {', '.join(sorted(stacked))}" if stacked else
                                   "no run here can be stacked") + (
              f"; {', '.join(seed_by_seed)} {'trains' if len(seed_by_seed) == 1 else 'train'} seed by seed (only "
              "feedforward MURPPO and IPPO without a warm start stack)" if seed_by_seed else ""))
    tasks, keys_of = [], {}  # keys_of: task name → the (run, seed) keys it trains
    for run, group in by_run.items():
        k = group[0]
        if run in stacked:
            by_seed = {g["seed"]: g for g in group}
            for seeds in seed_stacks(list(by_seed), args.workers):
                task = Task(f"train {run} seeds {','.join(map(str, seeds))} stacked", train_stack,
                            (run, k["algo"], k["overrides"], seeds, k["scenario"], k["episodes"], k["learned_key"],
                             str(out), k.get("n_uavs"), args.num_threads))
                tasks.append(task)
                keys_of[task.name] = [by_seed[seed] for seed in seeds]
        else:
            for g in group:
                task = Task(f"train {run} seed {g['seed']}", train_one,
                            (run, g["algo"], g["overrides"], g["seed"], g["scenario"], g["episodes"],
                             g["learned_key"], str(out), g.get("n_uavs"), args.num_threads))
                tasks.append(task)
                keys_of[task.name] = [g]
    failed = []
    from sb3_murppo.common.files import sigterm_as_interrupt

    sigterm_as_interrupt()
    session = contextlib.ExitStack()  # Ray joined or started once, for the training runs and the evaluation
    try:
        session.enter_context(engine_session(args.engine, args.workers, args.address))
    except EngineError as error:  # the cluster cannot be joined: before any run was trained
        remove_empty(created)
        print(f"sb3-murppo compare: error: {error}", file=sys.stderr)
        return 2
    with session:  # run_tasks finds Ray running in it, so it starts nothing and cannot fail to join
        outcomes = run_tasks(tasks, engine=args.engine, workers=args.workers, address=args.address,
                             num_gpus=args.num_gpus, desc="runs")
        try:
            with contextlib.closing(outcomes):  # an interrupt stops the workers (sb3_murppo.engines)
                for outcome in outcomes:
                    finished = outcome.result if isinstance(outcome.result, list) else [outcome.result]  # a stack: S
                    lost = [r["model"] for r in finished if outcome.ok and not Path(r["model"]).exists()]
                    if lost:
                        outcome.error = (f"its model {lost[0]} is not on this machine: with a multi-node "
                                         "Ray cluster, --out must be a folder that every node mounts")
                    if not outcome.ok:
                        failed.append(f"{outcome.task.name}: {outcome.error}")
                        print(f"sb3-murppo compare: {outcome.task.name} failed after a retry: {outcome.error}",
                              file=sys.stderr)
                        continue
                    for key, result in zip(keys_of[outcome.task.name], map(as_json, finished)):
                        record = {"key": as_json(key),  # the model relative to --out, which can move
                                  "result": {**result, "model": f"models/{Path(result['model']).name}"}}
                        atomic_write(run_record(out, result["run"], result["seed"]),
                                     lambda path, record=record: path.write_text(json.dumps(record)))
                        results.append(result)
        except KeyboardInterrupt:
            print(f"sb3-murppo compare: interrupted; the workers are stopped. The {counted(len(results), 'run')} "
                  f"that finished {'is' if len(results) == 1 else 'are'} kept in {out}/runs: the same command trains "
                  "only the missing ones", file=sys.stderr)
            return 130
        if not results:
            print("sb3-murppo compare: error: no run finished", file=sys.stderr)
            return 1
        order = {run: i for i, (run, *_) in enumerate(jobs)}
        results.sort(key=lambda r: (order[r["run"]], r["seed"]))
        evaluation, cell = final_evaluation(results, args.scenario, args.eval_episodes, args.workers, args.engine,
                                            args.address, args.num_gpus, args.num_threads)
    finals, references = final_rows(evaluation, cell, results)
    write_outputs(out, results, finals, references, args.scenario, args.seeds, args.eval_episodes, command,
                  time.perf_counter() - start, failed)
    if not args.no_plots:
        from sb3_murppo.scripts.plot import make_figures

        oracle = next(e["localization_rate"] for e in references if e["run"] == "oracle")
        snapshot = next((r["model"] for r in results if r["run"] == "murppo" and r["seed"] == 0), None)
        make_figures(out, oracle_rate=oracle, scenario=args.scenario, snapshot=snapshot)
    if failed:
        print(f"sb3-murppo compare: {counted(len(failed), 'run')} failed; the results of the others are in {out}; "
              "rerun the same command to train only the missing runs", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
