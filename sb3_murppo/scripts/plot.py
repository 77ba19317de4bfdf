"""The paper's Figures 5-8 from a ``sb3-murppo compare`` output folder, without retraining.

    sb3-murppo plot results/paper [--add results/paper-memory ...]
        [--snapshot MODEL.zip] [--snapshot-mode sampled|greedy]

Reads ``curves.csv`` (or ``curves.csv.gz``), ``kl.csv`` and ``final_eval.csv`` (and ``murppo_seed0.zip`` for the
Figure 5-style snapshot, or ``--snapshot``); writes the PNGs next to them. Without ``kl.csv`` (Figure 8) or the
model (Figure 5) that figure is left out, with a line on stderr that says so. ``--add`` draws the
runs of other output folders of the same scenario into Figure 7 too (a run name may appear in
one folder only). Curves are moving averages over ``--window`` episodes (over a quarter of the
shortest run's, where that is fewer); bands are 95 % confidence intervals over seeds. The scenario
(the titles, the snapshot's city) is the one named in the folder's ``results.md``; ``--scenario``
may only repeat it (a folder without one: paper by default).
"""

from __future__ import annotations

import csv
import gzip
import sys
from collections import Counter, defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from envs.config import SCENARIOS, counted
from sb3_murppo.scripts.help import command_parser, count_error
from sb3_murppo.zoo_arguments import ListOnce

EXTRA_COLORS = ("black", "magenta", "saddlebrown", "navy", "gold")


def _stored(path: Path) -> Path:
    """``path``, or ``path.gz`` where only the gzipped form exists (``slim_results.py``)."""
    path = Path(path)
    gzipped = path.with_name(path.name + ".gz")
    return gzipped if not path.is_file() and gzipped.is_file() else path


def read_csv(path: Path) -> list[dict]:
    """The rows of ``path`` or of its gzipped form."""
    path = _stored(path)
    with (gzip.open(path, "rt", newline="") if path.suffix == ".gz" else open(path, newline="")) as f:
        return list(csv.DictReader(f))


CURVE_COLUMNS = ("run", "seed", "episode", "localization_rate", "team_reward")
"""The columns ``curves.csv`` must have (``sb3-murppo compare`` writes them, and ``reward_uav_<i>`` per UAV)."""


def read_table(path: Path, required: tuple[str, ...], numbers: tuple[str, ...] = (), number_prefix: str | None = None,
               blanks: bool = False) -> list[dict]:
    """The rows of a results CSV, checked: at least one row, the ``required`` columns, and a number in each of
    ``numbers`` and of the columns starting with ``number_prefix`` (an empty cell too where ``blanks``); else a
    one-line ``ValueError`` naming the file, the line and the column."""
    rows = read_csv(path)
    shown = _stored(path)
    if not rows:
        raise ValueError(f"{shown} holds no rows (an sb3-murppo compare run writes one per episode)")
    missing = [column for column in required if column not in rows[0]]
    if missing:
        raise ValueError(f"{shown} has no column(s) {missing}: not an sb3-murppo compare table")
    columns = [*numbers, *(key for key in rows[0] if number_prefix and key.startswith(number_prefix))]
    for line, row in enumerate(rows, start=2):  # line 1 is the header
        for column in columns:
            value = row.get(column)
            if blanks and value == "":
                continue
            try:
                float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{shown} line {line}: {column}={value!r} is not a number") from None
    return rows


def has_csv(path: Path) -> bool:
    return _stored(path).is_file()


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) < window or window <= 1:
        return values
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="valid")


def curve_window(window: int, rows: list[dict], unit: str = "episode") -> int:
    """The moving average's window for the curves of ``rows`` (one row per ``unit``, an episode or an update, of
    a run and seed): ``window``, or a quarter of the shortest run's rows where ``window`` is longer (a window as
    long as a run would leave one point of it), said on stderr."""
    shortest = min(Counter((row["run"], row["seed"]) for row in rows).values())
    if shortest >= 4 * window:
        return window
    fitted = max(1, shortest // 4)
    print(f"plot: a moving average over {counted(window, unit)} is over a quarter of the shortest run "
          f"({counted(shortest, unit)}): the curves average over {counted(fitted, unit)}", file=sys.stderr)
    return fitted


def by_run(rows: list[dict], key: str) -> dict[str, dict[int, np.ndarray]]:
    grouped: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        grouped[row["run"]][int(row["seed"])].append(float(row[key]))
    return {run: {seed: np.array(v) for seed, v in seeds.items()} for run, seeds in grouped.items()}


def plot_curves(ax, per_seed: dict[int, np.ndarray], window: int, label: str, **style) -> None:
    curves = [smooth(v, window) for v in per_seed.values()]
    n = min(len(c) for c in curves)
    stacked = np.stack([c[:n] for c in curves])
    from sb3_murppo.evaluation.intervals import mean_confidence_interval

    stats = [mean_confidence_interval(stacked[:, i]) for i in range(n)]
    mean = np.array([s[0] for s in stats])
    half = np.nan_to_num(np.array([s[1] for s in stats]))
    x = np.arange(n) + (window - 1 if n < max(len(v) for v in per_seed.values()) else 0)
    line = ax.plot(x, mean, label=label, **({"marker": "o"} if n == 1 else {}), **style)[0]  # one point: a dot
    if len(curves) > 1:
        ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2)


def per_uav_panels(n_uavs: int, extra: int, height: float, xlabel: str, sharey: bool):
    """One row of panels titled "UAV 1".."UAV m" (plus ``extra`` untitled ones), grid and x label set."""
    fig, axes = plt.subplots(1, n_uavs + extra, figsize=(4 * (n_uavs + extra), height), sharey=sharey,
                             squeeze=False)
    axes = axes[0]
    for i, ax in enumerate(axes):
        if i < n_uavs:
            ax.set_title(f"UAV {i + 1}")
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    return fig, axes


def save_figure(fig, path: Path, written: list[Path]) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    written.append(path)


def read_curves(folder: Path) -> list[dict]:
    """A compare folder's training curves, checked (:func:`read_table`)."""
    return read_table(folder / "curves.csv", CURVE_COLUMNS, CURVE_COLUMNS[1:], "reward_uav_")


def make_figures(folder: Path, oracle_rate: float | None = None, scenario: str = "paper",
                 window: int = 20, snapshot: str | Path | None = None, add: tuple[Path, ...] = (),
                 snapshot_mode: str = "sampled") -> list[Path]:
    folder = Path(folder)
    curves = read_curves(folder)  # every table read and checked before the first figure is drawn
    kl = (read_table(folder / "kl.csv", ("run", "seed", "update"), ("seed", "update"), "approx_kl_uav_", blanks=True)
          if has_csv(folder / "kl.csv") else [])
    added = []
    for other in add:
        rows = read_curves(Path(other))
        clash = sorted({r["run"] for r in rows} & {r["run"] for r in curves + added})
        if clash:
            raise ValueError(f"--add {other}: runs {clash} are already drawn from another folder")
        added += rows
    written = []
    n_uavs = len([k for k in curves[0] if k.startswith("reward_uav_")])
    if oracle_rate is None and (folder / "final_eval.csv").is_file():
        for row in read_table(folder / "final_eval.csv", ("run", "localization_rate"), ("localization_rate",)):
            if row["run"] == "oracle":
                oracle_rate = float(row["localization_rate"])
    runs = list(dict.fromkeys(row["run"] for row in curves))
    window = curve_window(window, curves + added)

    # Figure 6: reward per UAV and total, MURPPO (or the first run).
    focus = "murppo" if "murppo" in runs else runs[0]
    fig, axes = per_uav_panels(n_uavs, 1, 3.4, "episode", sharey=False)
    for i in range(n_uavs):
        plot_curves(axes[i], by_run(curves, f"reward_uav_{i}")[focus], window, focus)
    plot_curves(axes[-1], by_run(curves, "team_reward")[focus], window, focus, color="k")
    axes[-1].set_title("team total")
    axes[0].set_ylabel("episode reward")
    fig.suptitle(f"Figure 6: {focus} rewards per episode ({scenario}; mean and 95 % CI over seeds)")
    save_figure(fig, folder / "figure6_rewards.png", written)

    # Figure 7: localization rate of every run, oracle dashed.
    fig, ax = plt.subplots(figsize=(8, 4.5))
    rates = by_run(curves + added, "localization_rate")
    added_runs = {row["run"] for row in added}
    for index, run in enumerate(dict.fromkeys(row["run"] for row in curves + added)):
        style = ({"linestyle": "-", "linewidth": 2.2} if run in added_runs  # the runs asked for with --add
                 else {"linestyle": "-" if "-" not in run else ":"})
        # matplotlib's cycle has 10 colours: more runs get colours of their own, not the first ones again
        color = f"C{index}" if index < 10 else EXTRA_COLORS[(index - 10) % len(EXTRA_COLORS)]
        plot_curves(ax, rates[run], window, run, color=color, **style)
    if oracle_rate is not None:
        ax.axhline(oracle_rate, color="k", linestyle="--", label=f"oracle ({oracle_rate:.2f})")
    ax.set_xlabel("training episode")
    ax.set_ylabel("training localization rate (1/T) Σ I(t)")
    ax.set_title(f"Figure 7: localization rate per training episode, each run's own ε ({scenario}; "
                 f"moving average {window})", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, folder / "figure7_localization_rate.png", written)

    # Figure 8: KL per UAV (MURPPO).
    if kl and any(row["run"] == focus for row in kl):
        kl_window = curve_window(5, [row for row in kl if row["run"] == focus], "update")
        fig, axes = per_uav_panels(n_uavs, 0, 3.2, "update", sharey=True)
        for i in range(n_uavs):
            per_seed = by_run([r for r in kl if r[f"approx_kl_uav_{i}"] not in ("", "nan")], f"approx_kl_uav_{i}")
            if focus in per_seed:
                plot_curves(axes[i], per_seed[focus], kl_window, focus)
        axes[0].set_ylabel("approx. KL(π_old ‖ π_new)")
        fig.suptitle(f"Figure 8: {focus} KL divergence per update ({scenario})")
        save_figure(fig, folder / "figure8_kl.png", written)
    else:
        print(f"plot: Figure 8 left out: {folder / 'kl.csv'} " + ("holds no rows of " + focus if kl else "is missing"),
              file=sys.stderr)

    # Figure 5-style snapshot of the trained team.
    if snapshot is None:
        candidates = [folder / "models" / "murppo_seed0.zip", folder / "murppo_seed0.zip"]
        snapshot = next((c for c in candidates if c.is_file()), candidates[0])
    snapshot = Path(snapshot)
    if snapshot.is_file():
        import imageio.v3 as iio

        import envs
        from sb3_murppo import MURPPO
        from sb3_murppo.common.model_files.model_file import saved_observation_kwargs
        from sb3_murppo.evaluation.episodes import EVALUATION_SEED, model_policy

        model = MURPPO.load(snapshot, device="cpu")
        # the model's own team (compare --n-uavs trains teams of other sizes than the preset's)
        env = envs.RadiationSearchEnv(scenario=scenario, render_mode="rgb_array", n_uavs=model.n_uavs,
                                      **saved_observation_kwargs(snapshot))
        policy = model_policy(model, env, deterministic=snapshot_mode == "greedy")
        observations, _ = env.reset(seed=EVALUATION_SEED)
        best = None
        while env.agents:
            observations, _, _, _, infos = env.step(policy(observations))
            if infos["uav_0"]["localized"] or env.time_step == 60:
                best = env.render()
                if infos["uav_0"]["localized"] and env.time_step >= 30:
                    break
        path = folder / "figure5_snapshot.png"
        iio.imwrite(path, best if best is not None else env.render())
        written.append(path)
    else:
        print(f"plot: Figure 5 left out: no MURPPO seed 0 model ({snapshot}); --snapshot MODEL.zip draws it",
              file=sys.stderr)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("folder", type=str)
    parser.add_argument("--scenario", default=None, choices=SCENARIOS,
                        help="the preset the runs trained on (titles; the snapshot's env); default: the one in "
                             "the folder's results.md, else paper")
    parser.add_argument("--window", type=int, default=20, help="episodes of the moving averages (default: 20)")
    parser.add_argument("--add", nargs="+", action=ListOnce, default=[], metavar="FOLDER",
                        help="other sb3-murppo compare output folders whose runs Figure 7 draws too")
    parser.add_argument("--snapshot", default=None, help="the model of the Figure 5-style snapshot")
    parser.add_argument("--snapshot-mode", default="sampled", choices=["sampled", "greedy"])
    args = parser.parse_args(argv)
    if problem := count_error(args, "--window", hints={"--window": "episodes"}):
        parser.error(problem)
    for folder in [args.folder, *args.add]:
        if not has_csv(Path(folder) / "curves.csv"):
            parser.error(f"{folder}: no curves.csv there (give a sb3-murppo compare output folder)")
    from sb3_murppo.scripts.compare import results_scenario

    trained_on = {folder: results_scenario(Path(folder)) for folder in [args.folder, *args.add]}
    for folder, scenario in trained_on.items():
        if scenario is not None and args.scenario is not None and scenario != args.scenario:
            parser.error(f"--scenario {args.scenario}: the runs in {folder} trained on {scenario} (its results.md); "
                         f"allowed is {scenario}, or leaving --scenario out")
    known = sorted({scenario for scenario in trained_on.values() if scenario is not None})
    if len(known) > 1:
        parser.error(f"--add: the folders' runs trained on different scenarios ({', '.join(known)}); Figure 7 "
                     "compares runs of one scenario")
    scenario = args.scenario or (known[0] if known else "paper")
    if args.snapshot is not None and not Path(args.snapshot).is_file():
        parser.error(f"--snapshot {args.snapshot}: no such model file")
    try:
        written = make_figures(Path(args.folder), scenario=scenario, window=args.window, snapshot=args.snapshot,
                               add=tuple(Path(f) for f in args.add), snapshot_mode=args.snapshot_mode)
    except ValueError as error:
        parser.error(str(error))
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
