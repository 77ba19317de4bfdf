"""One evaluation protocol for every policy: a frozen test grid, normalized scores, robust statistics.

``sb3-murppo evaluate POLICY [POLICY ...] --grid smoke|full --episodes N --out DIR``
runs every policy on the same fixed episodes of every grid cell and writes

* ``DIR/scores.json``: per-episode metrics in marl-eval's raw-data layout
  (``env → cell → policy → run → step_1 / absolute_metrics → metric → [one value per episode]``);
* ``DIR/summary.md``: per-cell tables and the aggregates;
* ``DIR/*.png``: IQM with CIs, the performance profile, first-localization curves, the error CDF.

A cell is one environment configuration: scenario preset × shadowing σ × obstacle density ×
team size × city (the training city and two others). A POLICY is ``random``, ``sweep``,
``bayes``, ``oracle``, a saved model (``.zip``), a run folder (``logs/<algo>/<env>_<n>``) or a folder of
exported per-UAV files (``enjoy.py --export``: its ``manifest.json`` and ``uav_<i>.pt``, played by those files
alone); ``NAME=PATH[,PATH]`` names a policy and groups several seeds' models as its runs. Learned policies are
scored greedy and sampled (ε = 0 always: ε-greedy is a training-time rule); exported files, greedy only. A
model plays only the cells of its own team size; a cell none of the asked-for policies can play is skipped.

Normalized score per cell: ``(rate − random's rate) / (oracle's rate − random's rate)`` on the same
episodes, so 0 is the floor and 1 the ceiling by construction. A run's score in a cell is its mean over
that cell's episodes. Aggregates over cells use rliable with the training run as its unit (Agarwal et
al. 2021: N runs × M tasks, the cells as tasks): IQM, mean and optimality gap with stratified-bootstrap
CIs over runs, the probability of improvement between runs, performance profiles over runs. The same
aggregates over single episodes (runs × episodes as rows) are kept as a secondary table: they show the
spread of episodes, not the uncertainty about a method.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gzip
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import counted
from envs.contract import check_positive_int
from envs.reference_policies import POLICIES
from sb3_murppo.evaluation.aggregates import BOOTSTRAP_REPS, aggregate, cell_statistics

ENV_NAME = "RadiationSearch-v0"
REFERENCE_POLICIES = tuple(POLICIES)  # random, sweep, bayes, oracle (envs.reference_policies)
EPISODE_SEED = 500_000
"""Episode k of every cell is seeded EPISODE_SEED + k: apart from training (0..) and evaluation (10000..) seeds."""
OTHER_CITIES = (1_000, 2_000)
"""Offsets of the two unseen cities' ``city_seed`` from the training city's."""
METRICS = ("localization_rate", "localized", "first_localization_step", "collisions", "team_reward",
           "emitter_localization_rate")
"""Per-episode metrics written for every episode (``first_localization_step`` is T + 1 when never localized)."""
GRIDS: dict[str, dict[str, tuple]] = {
    "full": {"scenario": ("paper", "easy", "hard"), "shadowing_sigma_db": (0.0, 2.0, 4.0),
             "obstacle_density": (0.0, 0.12, 0.25), "n_uavs": (3, 5), "city": (0, 1, 2)},
    "smoke": {"scenario": ("paper",), "shadowing_sigma_db": (0.0, 4.0), "obstacle_density": (0.12,),
              "n_uavs": (3,), "city": (0, 1)},
}


@dataclass(frozen=True)
class Cell:
    """One configuration of the grid; ``city`` 0 is the training city, 1 and 2 unseen ones."""

    scenario: str
    shadowing_sigma_db: float
    obstacle_density: float
    n_uavs: int
    city: int
    n_sectors: int = 8
    """The scanner's sectors (docs/model.md §3): 8, the paper's, in every grid but ``sectors``."""
    n_sources: int = 1
    """The emitters (docs/model.md §11): 1, the paper's, in every grid but ``emitters``."""

    @property
    def name(self) -> str:
        # the paper's 8 sectors and one emitter leave the name as it was, so results written before these
        # axes still read
        sectors = "" if self.n_sectors == 8 else f",sectors={self.n_sectors}"
        sources = "" if self.n_sources == 1 else f",sources={self.n_sources}"
        return (f"{self.scenario},sigma={self.shadowing_sigma_db:g},density={self.obstacle_density:g},"
                f"m={self.n_uavs},city={self.city}{sectors}{sources}")

    def env_kwargs(self, base: dict[str, Any]) -> dict[str, Any]:
        """The env config of this cell over the policy's training kwargs ``base`` (its city, its options)."""
        kwargs = {k: v for k, v in base.items() if k not in ("scenario", "shadowing_sigma_db", "obstacle_density",
                                                             "n_uavs", "city_seed", "track_sensing_table",
                                                             "n_sectors", "n_sources", "source_powers_dbm",
                                                             "source_frequencies_hz")}
        city_seed = int(base.get("city_seed", 0)) + (0 if self.city == 0 else OTHER_CITIES[self.city - 1])
        return {**kwargs, "scenario": self.scenario, "shadowing_sigma_db": self.shadowing_sigma_db,
                "obstacle_density": self.obstacle_density, "n_uavs": self.n_uavs, "city_seed": city_seed,
                "n_sectors": self.n_sectors, "n_sources": self.n_sources, "track_sensing_table": False}


def preset_cell(scenario: str, n_uavs: int | None = None) -> Cell:
    """The cell of a preset exactly as it is (its own noise and obstacles), on the training city."""
    import envs

    config = envs.make_config(scenario=scenario, **({} if n_uavs is None else {"n_uavs": n_uavs}))
    return Cell(scenario, config.shadowing_sigma_db, config.obstacle_density, config.n_uavs, 0,
                n_sources=config.n_sources)


PRESET_GRID = "presets"
"""Each one-emitter preset exactly as it is (its own noise and obstacles) on the training city and the two
others."""
PRESET_SCENARIOS = ("paper", "easy", "hard")
"""The presets of the ``presets`` grid: the paper's one-emitter task (``multi`` has its own grid)."""
SECTORS_GRID = "sectors"
"""``paper`` and ``hard`` as they are, on the training city, with 4, 8, 16 and 32 scan sectors."""
EMITTERS_GRID = "emitters"
"""``multi`` as it is with 1, 2 and 3 of its emitters on the training city, and with 3 on the two others."""
GRID_NAMES = (*GRIDS, PRESET_GRID, SECTORS_GRID, EMITTERS_GRID)


def grid_cells(grid: str, n_uavs: int | None = None) -> list[Cell]:
    """The cells of the named grid; with ``n_uavs``, each of them with a team of that size instead (a grid that
    varies the team size, ``full``, then has each of its other cells once). A team size that cannot localize
    in a cell, or that a cell's config refuses, is a one-line ``ValueError`` naming ``--n-uavs``."""
    cells = _named_grid_cells(grid)
    if n_uavs is None:
        return cells
    check_localizing_team(n_uavs, sorted({cell.scenario for cell in cells}))
    cells = list(dict.fromkeys(dataclasses.replace(cell, n_uavs=int(n_uavs)) for cell in cells))
    import envs

    for cell in cells:  # the config's own checks (a team too large for the patrol zone), before any task
        try:
            envs.make_config(**cell.env_kwargs({}))
        except ValueError as error:
            raise ValueError(f"--n-uavs {n_uavs}: in cell {cell.name}: {error}") from None
    return cells


def _cells_with_team(grid: str, n_uavs: int) -> list[Cell]:
    """:func:`grid_cells` of ``grid`` with ``n_uavs``, or none where that team size is refused there (quietly:
    it only finds the grids to name in a refusal, so the configs' team-size warnings are not the user's)."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return grid_cells(grid, n_uavs)
    except ValueError:
        return []


def check_localizing_team(n_uavs: Any, scenarios: list[str], flag: str = "--n-uavs") -> int:
    """``n_uavs`` as an int, or a one-line ``ValueError`` naming ``flag``: not a team size, or a team too small
    to localize in one of ``scenarios`` (eq. 16 needs ``min_detecting`` UAVs detecting at once: every rate
    would be 0, and the normalized scores undefined)."""
    import envs
    from envs.contract import is_team_size

    least = max(envs.make_config(scenario=scenario).min_detecting for scenario in scenarios)
    if not is_team_size(n_uavs):
        raise ValueError(f"{flag} {n_uavs!r}: allowed is an integer >= {least}")
    if n_uavs < least:
        raise ValueError(f"{flag} {n_uavs}: a team of fewer than {least} UAVs never localizes (eq. 16 needs "
                         f"{least} detecting at once); allowed is an integer >= {least}")
    return int(n_uavs)


def _named_grid_cells(grid: str) -> list[Cell]:
    if grid == PRESET_GRID:

        return [dataclasses.replace(preset_cell(scenario), city=city) for scenario in PRESET_SCENARIOS
                for city in (0, 1, 2)]
    if grid == EMITTERS_GRID:
        multi = preset_cell("multi")
        return ([dataclasses.replace(multi, n_sources=k) for k in range(1, multi.n_sources + 1)]
                + [dataclasses.replace(multi, city=city) for city in (1, 2)])
    if grid == SECTORS_GRID:
        from envs.contract import SECTOR_COUNTS

        return [dataclasses.replace(preset_cell(scenario), n_sectors=n) for scenario in ("paper", "hard")
                for n in SECTOR_COUNTS]
    if grid not in GRIDS:
        raise ValueError(f"--grid {grid!r} is unknown: allowed are {sorted(GRID_NAMES)}")
    axes = GRIDS[grid]
    return [Cell(*values) for values in itertools.product(*axes.values())]


# ------------------------------------------------------------------ policies
@dataclass(frozen=True)
class PolicySpec:
    """A named policy: a reference policy, or one or more saved models (its runs)."""

    name: str
    paths: tuple[str, ...] = ()

    @property
    def learned(self) -> bool:
        return bool(self.paths)

    @functools.cached_property
    def modes(self) -> tuple[str, ...]:
        """How the policy acts: its own rule, or a model's greedy and sampled modes; exported files act greedily
        only (sb3_murppo.common.model_files.export), and a policy's runs are of one kind. Read once: the
        evaluation asks for every cell."""
        if not self.learned:
            return ("policy",)
        return ("greedy",) if exported_manifest(self.paths[0]) is not None else ("greedy", "sampled")


def exported_manifest(path: str | Path) -> dict[str, Any] | None:
    """The manifest of a folder of exported per-UAV files (``enjoy.py --export``), or None for any other path;
    one that cannot be read is a one-line ``ValueError``
    (:func:`sb3_murppo.common.model_files.export.read_manifest`)."""
    if not Path(path).is_dir():
        return None
    # imported for a folder only: the export module imports torch, which a model zip's checks do not need yet
    from sb3_murppo.common.model_files.export import MANIFEST, read_manifest

    if not (Path(path) / MANIFEST).is_file():
        return None
    try:
        return read_manifest(path)
    except ValueError as error:
        raise ValueError(f"POLICY {error}") from None


def model_file(path: str) -> Path:
    """A model zip from a zip path or a run folder (its ``<env>.zip``), or a folder of exported files; a clear error
    otherwise."""
    candidate = Path(path)
    if exported_manifest(candidate) is not None:
        return candidate
    if candidate.is_dir():
        found = sorted(candidate.glob(f"{ENV_NAME}.zip")) or sorted(candidate.glob("*.zip"))
        if len(found) > 1:  # no final model, several others (compare's models/, a run's checkpoints): no guess
            names = ", ".join(file.name for file in found[:5]) + (", ..." if len(found) > 5 else "")
            raise ValueError(f"POLICY {path}: a folder of {len(found)} model files and no {ENV_NAME}.zip ({names}): "
                             "give the file, or several runs of one policy as NAME=PATH,PATH")
        if not found:
            runs = sorted(run.name for run in candidate.iterdir() if run.is_dir() and any(run.glob("*.zip")))
            hint = (f"; it holds run folders with models ({', '.join(runs[:5])}{', ...' if len(runs) > 5 else ''}):"
                    f" give one of them, or several as NAME=PATH,PATH" if runs else "")
            raise ValueError(f"POLICY {path}: the run folder holds no model .zip{hint}")
        candidate = found[0]
    if candidate.suffix != ".zip" or not candidate.is_file():
        raise ValueError(f"POLICY {path}: not {'/'.join(REFERENCE_POLICIES)}, a model .zip, a run folder or a folder "
                         "of exported files")
    return candidate


def parse_policy(text: str) -> PolicySpec:
    """A reference policy (``random`` | ``sweep`` | ``bayes`` | ``oracle``) | ``PATH`` | ``NAME=PATH[,PATH...]``;
    paths are checked now."""
    if text in REFERENCE_POLICIES:
        return PolicySpec(text)
    if Path(text).exists():  # a path that holds "=" or "," itself is one path
        return PolicySpec(Path(text).parent.name if Path(text).is_file() else Path(text).name,
                          (str(model_file(text)),))
    name, _, rest = text.partition("=") if "=" in text else ("", "", text)
    if "=" in text and not name:
        raise ValueError(f"POLICY {text!r}: an empty NAME before '='; give NAME=PATH[,PATH...], or the PATH alone")
    parts = [rest] if rest and Path(rest).exists() else [p for p in rest.split(",") if p]  # "" is no path (not ".")
    paths = tuple(str(model_file(p)) for p in parts)
    if not paths:
        raise ValueError(f"POLICY {text!r}: no model path given (NAME=PATH[,PATH...])")
    resolved = [Path(path).resolve() for path in paths]
    twice = next((path for path, file in zip(paths, resolved) if resolved.count(file) > 1), None)
    if twice is not None:  # one run counted twice would narrow the intervals over runs with no new information
        raise ValueError(f"POLICY {text!r}: the model {twice} is given twice: give each run once")
    exported = [exported_manifest(path) is not None for path in paths]
    if any(exported) and not all(exported):  # greedy-only runs beside greedy-and-sampled ones
        raise ValueError(f"POLICY {text!r}: model files and folders of exported files in one policy; give each kind "
                         "as a policy of its own")
    return PolicySpec(name or (Path(paths[0]).name if exported[0] else Path(paths[0]).parent.name)
                      or Path(paths[0]).stem, paths)


def model_env_kwargs(path: str) -> dict[str, Any]:
    """The env kwargs the model was trained with: its run folder's ``config.yml`` (else {}), with the
    observation options saved in the model file itself (``scan_memory``), which a bare model file carries too.
    For a folder of exported files, the env its export was checked on (the manifest's ``env_kwargs``, which
    ``enjoy.py --export`` writes) in the run folder's place."""
    from sb3_murppo.common.model_files.model_file import read_run_config, saved_observation_kwargs

    if (manifest := exported_manifest(path)) is not None:  # exported files carry their observation options
        return {**(manifest.get("env_kwargs") or {}), **(manifest.get("observation_kwargs") or {})}
    kwargs = {}
    config = Path(path).parent / ENV_NAME / "config.yml"
    if config.is_file():
        kwargs = dict(read_run_config(config).get("env_kwargs") or {})
    return {**kwargs, **saved_observation_kwargs(path)}


def saved_scenario(path: str) -> str | None:
    """The preset a saved model (or the model of a folder of exported files) last trained on, or None where the
    file was saved before it was recorded (:attr:`ModelFile.scenario`)."""
    from sb3_murppo.common.model_files.model_file import ModelFile, recorded_scenario

    if (manifest := exported_manifest(path)) is not None:
        return recorded_scenario(manifest.get("training_scenario"))
    return ModelFile(path).scenario


_MODELS: dict[tuple[str, bool], Any] = {}


def saved_algorithm(path: str) -> str:
    """Which of the plugin's algorithms saved ``path``: its ``algorithm`` entry, else its run folder's name
    (read without unpickling, :class:`sb3_murppo.common.model_files.model_file.ModelFile`)."""
    from sb3_murppo import ALGOS
    from sb3_murppo.common.model_files.model_file import ModelFile

    if (manifest := exported_manifest(path)) is not None:
        name = str(manifest.get("algorithm", "")).lower()
        if name not in ALGOS:
            raise ValueError(f"POLICY {path}: its manifest names no algorithm of this plugin "
                             f"({manifest.get('algorithm')!r}); allowed are {sorted(ALGOS)}")
        return name
    model_file = ModelFile(path)
    name = model_file.algorithm
    if name is None:  # saved before models recorded it: logs/<algo>/<env>_<n>/<file>.zip, else the policy class
        parts = [p for p in Path(path).resolve().parts if p in ALGOS]
        module = model_file.class_module("policy_class") or ""
        if parts:
            name = parts[-1]
        elif module == "sb3_murppo.murppo.policies":
            name = "murppo"  # IPPO's networks and predict are MURPPO's
        elif module == "sb3_murppo.common.centralized.policies":
            name = "mappo" if "n_epochs" in model_file.raw else "maa2c"
    if name not in ALGOS:
        raise ValueError(f"POLICY {path}: cannot tell which algorithm saved it; allowed are {sorted(ALGOS)}")
    return name


def saved_cell_shape(path: str) -> tuple[int, int, int]:
    """(n_uavs, n_sectors, n_sources) a saved model acts with: the cells it can play (read from the zip once,
    without building the model; a file that records no observation options has their defaults)."""
    from envs.config import observation_defaults
    from envs.contract import n_sectors_of
    from sb3_murppo.common.model_files.model_file import ModelFile

    if (manifest := exported_manifest(path)) is not None:
        options = {**observation_defaults(), **(manifest.get("observation_kwargs") or {})}
        return int(manifest["n_uavs"]), n_sectors_of(manifest["action_nvec"]), int(options["n_sources"])
    model_file = ModelFile(path)
    if model_file.team_size is None:
        raise ValueError(f"POLICY {path}: not a model of this plugin (no n_uavs saved)")
    options = model_file.observation_kwargs or observation_defaults()
    return model_file.team_size, int(options["n_sectors"]), int(options["n_sources"])


def saved_team_size(path: str) -> int:
    """The team size a saved model acts for (:func:`saved_cell_shape`)."""
    return saved_cell_shape(path)[0]


def load_model(path: str, trust: bool = False):
    """Load a model of any of the plugin's algorithms (cached per process); ``trust`` as in ``load``."""
    if (path, trust) not in _MODELS:
        from sb3_murppo import ALGOS

        _MODELS[path, trust] = ALGOS[saved_algorithm(path)].load(path, device="cpu", trust=trust)
    return _MODELS[path, trust]


# ---------------------------------------------------------------- episodes
def _episode_rows(task: tuple[Cell, str, str | None, str, int, bool, int]) -> list[dict] | None:
    """Worker: the fixed episodes of one (cell, policy, run, mode); None where the model cannot act."""
    import torch as th

    import envs
    from envs.reference_policies import make_reference_policy
    from sb3_murppo.evaluation.episodes import model_episodes, run_episode

    cell, policy_name, path, mode, episodes, trust, num_threads = task
    th.set_num_threads(num_threads)
    # The team policies' greedy actions build torch Categoricals from normalized logits at every step;
    # checking their arguments costs time and changes no result.
    th.distributions.Distribution.set_default_validate_args(False)
    base = model_env_kwargs(path) if path else {}
    env = envs.RadiationSearchEnv(**cell.env_kwargs(base))
    seeds = [EPISODE_SEED + k for k in range(episodes)]
    if path is None:
        policy = make_reference_policy(policy_name, env, **({"seed": 0} if policy_name == "random" else {}))
        rows = [run_episode(env, policy, seed=seed) for seed in seeds]
    elif exported_manifest(path) is not None:  # the deployed team: its TorchScript files alone, greedy
        from sb3_murppo.common.model_files.export import ExportedTeam

        team = ExportedTeam(path, env.possible_agents)
        rows = [run_episode(env, team, seed=seed) for seed in seeds]
    else:
        model = load_model(path, trust)
        if model.n_uavs != cell.n_uavs:
            return None  # a model has one network per UAV of its training team
        # all episodes at once; sampled actions from each episode's own stream, so the draws do not
        # depend on the worker or on what it ran before
        rows = model_episodes(model, env.config, seeds, deterministic=mode == "greedy")
    for row in rows:
        row.pop("uav_rewards")
    return rows


def normalized(rates, floor, ceiling):
    """The normalized score (rate − random) / (oracle − random): 0 is the random floor, 1 the oracle ceiling
    (docs/results.md, "The evaluation protocol"); ``floor`` and ``ceiling`` are their mean rates on the
    same episodes."""
    return (rates - floor) / (ceiling - floor)


@dataclass
class Evaluation:
    """Everything one protocol run measured: ``rows[cell][label][run] = episodes``, labels ``policy/mode``."""

    cells: list[Cell]
    episodes: int
    max_steps: int
    rows: dict[str, dict[str, dict[int, list[dict]]]]

    def labels(self) -> list[str]:
        return list(dict.fromkeys(label for per_cell in self.rows.values() for label in per_cell))

    def rate_matrix(self, label: str, cells: list[str] | None = None) -> np.ndarray:
        """Per-episode localization rates, shape (runs × episodes, cells)."""
        cells = cells or [c.name for c in self.cells]
        columns = []
        for name in cells:
            runs = self.rows[name][label]
            columns.append(np.concatenate([[e["localization_rate"] for e in runs[r]] for r in sorted(runs)]))
        return np.stack(columns, axis=1)

    def normalized_matrix(self, label: str) -> tuple[np.ndarray, list[str]]:
        """(rate − random) / (oracle − random) per episode, with the cell means of random and oracle on the same
        episodes; cells where the oracle is no better than random (no scale) are left out and listed."""
        usable = self.scored_cells(label)
        floor, ceiling = self._scale(usable)
        return normalized(self.rate_matrix(label, usable), floor, ceiling), usable

    def run_score_matrix(self, label: str) -> tuple[np.ndarray, list[str]]:
        """Each run's normalized score per cell, shape (runs, cells): the run's mean rate over the cell's
        episodes, normalized by random's and oracle's mean rates on the same episodes (rliable's unit)."""
        usable = self.scored_cells(label)
        runs = sorted(self.rows[usable[0]][label]) if usable else []
        rates = np.array([[np.mean([e["localization_rate"] for e in self.rows[name][label][run]]) for name in usable]
                          for run in runs]).reshape(len(runs), len(usable))
        floor, ceiling = self._scale(usable)
        return normalized(rates, floor, ceiling), usable

    def normalized_rate(self, cell: str, rate: float) -> float | None:
        """One mean rate on ``cell``'s episodes as a normalized score; None where the cell has no scale (its
        oracle no better than random)."""
        if cell not in self.scored_cells("oracle/policy"):
            return None
        floor, ceiling = self._scale([cell])
        return float(normalized(rate, floor[0], ceiling[0]))

    def _scale(self, cells: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """The normalization's floor and ceiling per cell: random's and oracle's mean rates on its episodes."""
        return (self.rate_matrix("random/policy", cells).mean(axis=0),
                self.rate_matrix("oracle/policy", cells).mean(axis=0))

    def scored_cells(self, label: str) -> list[str]:
        """Cells where ``label`` ran and where the oracle beats random (the normalization is defined)."""
        names = []
        for cell in self.cells:
            per = self.rows[cell.name]
            if label not in per or not all(per[label].values()):
                continue
            floor = np.mean([e["localization_rate"] for e in per["random/policy"][0]])
            ceiling = np.mean([e["localization_rate"] for e in per["oracle/policy"][0]])
            if ceiling - floor > 1e-9:
                names.append(cell.name)
        return names


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during :func:`evaluate`: ``partial`` holds the cells whose every task had finished
    (``total_cells`` were asked for), so that a caller can write them and a rerun can finish the others."""

    def __init__(self, partial: Evaluation, total_cells: int):
        super().__init__(f"interrupted with {len(partial.cells)} of {total_cells} cells finished")
        self.partial, self.total_cells = partial, total_cells


def _plays(spec: PolicySpec, cell: Cell, shapes: dict[str, tuple[int, int, int]]) -> bool:
    """A reference policy plays every cell; a model only those of its own team size, sector count and emitter
    count (``shapes``: :func:`saved_cell_shape` of each model path)."""
    return all(shapes[path] == (cell.n_uavs, cell.n_sectors, cell.n_sources) for path in spec.paths)


def check_policy_names(policies: list[PolicySpec]) -> None:
    """A one-line ``ValueError`` where two asked-for policies share a name (the scores are kept by name: one
    would replace the other), or a model takes a reference policy's name."""
    seen: dict[str, PolicySpec] = {}
    for spec in policies:
        if spec.learned and spec.name in REFERENCE_POLICIES:
            raise ValueError(f"POLICY {spec.name}={','.join(spec.paths)}: {spec.name!r} is a reference policy's "
                             "name; give the model another (NAME=PATH)")
        if spec.name in seen and seen[spec.name] != spec:
            first, second = (", ".join(other.paths) or other.name for other in (seen[spec.name], spec))
            raise ValueError(f"POLICY name {spec.name!r} is given to two policies ({first}; {second}): name each "
                             "one (NAME=PATH)")
        seen[spec.name] = spec


def check_policies_fit(policies: list[PolicySpec], cells: list[Cell] | str,
                       shapes: dict[str, tuple[int, int, int]] | None = None, n_uavs: int | None = None) -> None:
    """A one-line ``ValueError`` for a learned policy that no cell of ``cells`` (or of the grid of that name)
    can play: its models act for a team size, sector count or emitter count the grid does not have. The
    message names the grids that have them, if any; ``n_uavs``, the team size the cells were given
    (``evaluate --n-uavs``), is named when the models act for another one."""
    cells = grid_cells(cells) if isinstance(cells, str) else cells
    if shapes is None:
        shapes = {path: saved_cell_shape(path) for spec in policies for path in spec.paths}
    grid_sizes = sorted({(cell.n_uavs, cell.n_sectors, cell.n_sources) for cell in cells})
    for spec in policies:
        if spec.learned and not any(_plays(spec, cell, shapes) for cell in cells):
            sizes = sorted({shapes[path] for path in spec.paths})
            fitting = [name for name in sorted(GRID_NAMES)
                       if any(_plays(spec, cell, shapes) for cell in grid_cells(name))]
            teams = sorted({team for team, _, _ in sizes})
            with_team = [name for name in sorted(GRID_NAMES) if len(teams) == 1
                         and any(_plays(spec, cell, shapes) for cell in _cells_with_team(name, teams[0]))]
            nowhere = "no named grid has them: score it with enjoy.py, or pass protocol.evaluate cells of its size"
            if n_uavs is not None and teams != [n_uavs] and (fitting or with_team):
                given = f"they act for a team of {' and '.join(map(str, teams))}, not the --n-uavs {n_uavs} given"
                where = (f"{given}: give --n-uavs {teams[0]} (with --grid {' or '.join(with_team)})" if with_team
                         else f"{given}: leave --n-uavs out (with --grid {' or '.join(fitting)})")
            elif n_uavs is not None:  # the team size is theirs (or nowhere fits): the grids that have the rest
                where = (f"pick a grid with them: --grid {' or '.join(with_team)} (with --n-uavs {n_uavs})"
                         if with_team else nowhere)
            elif fitting:
                where = f"pick a grid with them: --grid {' or '.join(fitting)}"
            elif with_team:
                where = f"give the team size: --n-uavs {teams[0]} with --grid {' or '.join(with_team)}"
            else:
                where = nowhere
            raise ValueError(f"POLICY {spec.name}: its models act for (n_uavs, n_sectors, n_sources)={sizes}, and "
                             f"no cell of the grid has them (the grid's: {grid_sizes}); {where}")


def evaluate(policies: list[PolicySpec], grid: str = "smoke", episodes: int = 50, workers: int | None = None,
             progress: bool = True, cells: list[Cell] | None = None, engine: str = "local",
             address: str | None = None, num_gpus: float = 0.0, trust: bool = False,
             num_threads: int = 1, finished: Evaluation | None = None) -> Evaluation:
    """Run every policy (and random and oracle, for the normalization) on every cell of ``grid`` (or ``cells``).

    Each (cell, policy, run, mode) is one task on ``engine`` (``sb3_murppo.engines``: ``local`` or ``ray``,
    with ``address`` and ``num_gpus``); the scores do not depend on the engine. A task that still fails
    after its retry raises a ``RuntimeError`` naming it, once the others have finished. ``trust`` lets the
    models' load unpickle what it cannot rebuild safely (``sb3_murppo.common.model_files.model_file``); ``num_threads``
    is each task's torch thread count. ``finished``: an interrupted run's :class:`EvaluationInterrupted` partial
    (the same policies, grid and episodes); its cells are kept and not played again. An interrupt raises
    :class:`EvaluationInterrupted` once the workers are stopped.
    """
    check_positive_int(episodes, "episodes")
    from sb3_murppo.engines import Task, run_tasks

    cells = grid_cells(grid) if cells is None else cells
    import envs

    max_steps = envs.make_config().max_steps
    specs = {p.name: p for p in [PolicySpec("random"), PolicySpec("oracle"), *policies]}
    shapes = {path: saved_cell_shape(path) for spec in policies for path in spec.paths}
    check_policy_names(policies)
    check_policies_fit(policies, cells, shapes)

    def plays(spec: PolicySpec, cell: Cell) -> bool:
        return _plays(spec, cell, shapes)
    # A cell where none of the asked-for policies can play is skipped whole: its random and
    # oracle episodes (the normalization) would serve nothing.
    cells = [cell for cell in cells if any(plays(spec, cell) for spec in policies)] if policies else cells
    tasks, keys = [], {}
    for cell in cells:
        for spec in specs.values():
            if not plays(spec, cell):
                continue
            for mode in spec.modes:
                for run, path in enumerate(spec.paths or (None,)):
                    # an absolute model path: a Ray worker does not run in this folder
                    task = Task(f"evaluate {spec.name}/{mode} run {run} on {cell.name}", _episode_rows,
                                ((cell, spec.name, path and str(Path(path).resolve()), mode, episodes, trust,
                                  num_threads),))
                    tasks.append(task)
                    keys[task.name] = (cell.name, f"{spec.name}/{mode}", run)
    results, failed = {}, []
    for task in tasks:  # an interrupted run's finished cells: their episodes, not played again
        cell_name, label, run = keys[task.name]
        if finished is not None and run in finished.rows.get(cell_name, {}).get(label, {}):
            results[task.name] = finished.rows[cell_name][label][run]
    outcomes = run_tasks([task for task in tasks if task.name not in results], engine=engine, workers=workers,
                         address=address, num_gpus=num_gpus, progress=progress, desc="cells x policies")

    def collected(done_cells: list[Cell]) -> Evaluation:
        rows: dict[str, dict[str, dict[int, list[dict]]]] = {c.name: {} for c in done_cells}
        for task in tasks:  # in task order, whatever order they finished in
            cell_name, label, run = keys[task.name]
            if cell_name in rows and results[task.name] is not None:
                rows[cell_name].setdefault(label, {})[run] = results[task.name]
        return Evaluation(done_cells, episodes, max_steps, rows)

    try:
        with contextlib.closing(outcomes):  # an interrupt stops the workers (sb3_murppo.engines)
            for outcome in outcomes:
                if outcome.ok:
                    results[outcome.task.name] = outcome.result
                else:
                    failed.append(f"{outcome.task.name}: {outcome.error}")
    except KeyboardInterrupt:
        complete = [cell for cell in cells
                    if all(name in results for name, key in keys.items() if key[0] == cell.name)]
        raise EvaluationInterrupted(collected(complete), len(cells)) from None
    if failed:
        raise RuntimeError(f"{len(failed)} evaluation task(s) failed after a retry: " + "; ".join(failed))
    return collected(cells)


# -------------------------------------------------------------------- outputs
def marl_eval_scores(evaluation: Evaluation) -> dict[str, Any]:
    """marl-eval's raw-data layout; ``first_localization_step`` of a never-localized episode is T + 1."""
    out: dict[str, Any] = {ENV_NAME: {}}
    for cell in evaluation.cells:
        task = out[ENV_NAME].setdefault(cell.name, {})
        for label, runs in evaluation.rows[cell.name].items():
            algo = task.setdefault(label, {})
            for run, episodes in sorted(runs.items()):
                metrics = {name: [float(_episode_value(e, name, evaluation.max_steps)) for e in episodes]
                           for name in METRICS}
                metrics["localization_error"] = [float(e["localization_error"]) for e in episodes
                                                 if e["localization_error"] is not None]
                algo[f"run_{run + 1}"] = {"step_1": {"step_count": len(episodes) * evaluation.max_steps, **metrics},
                                          "absolute_metrics": metrics}
    return out


def _episode_value(episode: dict, name: str, max_steps: int) -> float:
    value = episode[name]
    if name == "first_localization_step" and value is None:
        return max_steps + 1
    return float(value)


def cell_from_name(name: str) -> Cell:
    """The inverse of :attr:`Cell.name` (``paper,sigma=4,density=0.12,m=3,city=1[,sectors=16][,sources=3]``)."""
    scenario, *fields = name.split(",")
    try:
        values = dict(field.split("=", 1) for field in fields)
        return Cell(scenario, float(values["sigma"]), float(values["density"]), int(values["m"]), int(values["city"]),
                    int(values.get("sectors", 8)), int(values.get("sources", 1)))
    except (KeyError, ValueError):
        raise ValueError(f"cell {name!r} is not a protocol cell name (scenario,sigma=..,density=..,m=..,city=..)"
                         ) from None


def read_scores(path: str | Path) -> Evaluation:
    """An :class:`Evaluation` back from the ``scores.json`` (or ``scores.json.gz``) that :func:`write_outputs`
    wrote, so that its aggregates can be computed again without playing any episode."""
    path = Path(path)
    if path.is_dir():
        folder = path
        path = folder / "scores.json" if (folder / "scores.json").is_file() else folder / "scores.json.gz"
        if not path.is_file():
            raise ValueError(f"{folder}: no scores.json or scores.json.gz there (an sb3-murppo evaluate --out "
                             "folder)")
    if not path.is_file():
        raise ValueError(f"{path}: no such scores file (a scores.json or scores.json.gz, or the sb3-murppo evaluate "
                         "--out folder that holds one)")
    try:
        data = json.loads(gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_text())
    except (OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable scores file ({error})") from None
    try:
        validate_marl_eval(data)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
    if ENV_NAME not in data:
        raise ValueError(f"{path}: no {ENV_NAME} scores (an sb3-murppo evaluate output)")
    tasks = data[ENV_NAME]
    for task, labels in tasks.items():  # the protocol's metrics (emitter_localization_rate: newer scores only)
        for label, runs in labels.items():
            for run, steps in runs.items():
                missing = [m for m in METRICS
                           if m != "emitter_localization_rate" and m not in steps["absolute_metrics"]]
                if missing:
                    raise ValueError(f"{path}: {task}/{label}/{run} has no {missing} (an sb3-murppo evaluate output)")
    cells = [cell_from_name(name) for name in tasks]
    rows: dict[str, dict[str, dict[int, list[dict]]]] = {cell.name: {} for cell in cells}
    episodes = max_steps = 0
    for cell in cells:
        for label, runs in tasks[cell.name].items():
            for run_name, steps in runs.items():
                metrics = steps["absolute_metrics"]
                episodes = len(metrics["localization_rate"])
                max_steps = steps["step_1"]["step_count"] // episodes
                errors = iter(metrics.get("localization_error", []))
                # scores written before the emitters axis hold one emitter: its rate is the localization rate
                emitter_rates = metrics.get("emitter_localization_rate", metrics["localization_rate"])
                lengths = {len(series) for series in (metrics["localization_rate"], metrics["localized"],
                                                      metrics["first_localization_step"], metrics["collisions"],
                                                      metrics["team_reward"], emitter_rates)}
                if len(lengths) > 1:
                    raise ValueError(f"{path}: {cell.name}/{label}/{run_name} has metric lists of lengths "
                                     f"{sorted(lengths)}: one value per episode in each")
                rows[cell.name].setdefault(label, {})[int(run_name.split("_")[1]) - 1] = [
                    {"localization_rate": rate, "localized": bool(localized),
                     "first_localization_step": int(first) if localized else None,
                     "localization_error": next(errors) if localized else None,
                     "emitter_localization_rate": emitter_rate, "collisions": collisions, "team_reward": reward}
                    for rate, localized, first, collisions, reward, emitter_rate in zip(
                        metrics["localization_rate"], metrics["localized"], metrics["first_localization_step"],
                        metrics["collisions"], metrics["team_reward"], emitter_rates)]
    check_scores_layout(rows, path)
    return Evaluation(cells, episodes, max_steps, rows)


def check_scores_layout(rows: dict[str, dict[str, dict[int, list[dict]]]], path: Path) -> None:
    """What the aggregates need of scores read back, beyond marl-eval's layout: the normalization's floor and
    ceiling (``random/policy``, ``oracle/policy``) in every cell, the same runs of a policy in every cell that
    has it, the same episodes in every run, and rates that are fractions of steps. One line names the first
    breach (a file edited or joined by hand)."""
    counts = {len(episodes) for labels in rows.values() for runs in labels.values() for episodes in runs.values()}
    if len(counts) > 1:
        raise ValueError(f"{path}: the runs hold different numbers of episodes ({sorted(counts)}); every policy "
                         "plays the same episodes of a cell")
    runs_of: dict[str, tuple[str, list[int]]] = {}
    for cell, labels in rows.items():
        for reference in ("random/policy", "oracle/policy"):
            if reference not in labels:
                raise ValueError(f"{path}: cell {cell!r} has no {reference} (the normalization's floor and "
                                 "ceiling are scored in every cell)")
        for label, runs in labels.items():
            first = runs_of.setdefault(label, (cell, sorted(runs)))
            if sorted(runs) != first[1]:
                raise ValueError(f"{path}: {label} has runs {[r + 1 for r in sorted(runs)]} in cell {cell!r} but "
                                 f"{[r + 1 for r in first[1]]} in cell {first[0]!r}")
            for run, episodes in runs.items():
                if not all(0.0 <= e["localization_rate"] <= 1.0 for e in episodes):
                    raise ValueError(f"{path}: {cell}/{label}/run_{run + 1} has a localization_rate outside [0, 1] "
                                     "(a fraction of the episode's steps)")


def validate_marl_eval(data: dict[str, Any]) -> None:
    """Raise ``ValueError`` unless ``data`` has the layout marl-eval's ``data_process_pipeline`` reads."""
    def mapping(value: Any, where: str) -> dict:
        if not isinstance(value, dict):
            raise ValueError(f"{where}: a mapping (marl-eval's env/task/algorithm/run/step layout), got "
                             f"{type(value).__name__}")
        return value

    for env_name, tasks in mapping(data, "scores").items():
        for task, algos in mapping(tasks, env_name).items():
            for algo, runs in mapping(algos, f"{env_name}/{task}").items():
                for run, steps in mapping(runs, f"{env_name}/{task}/{algo}").items():
                    where = f"{env_name}/{task}/{algo}/{run}"
                    if not run.startswith("run_") or "absolute_metrics" not in mapping(steps, where):
                        raise ValueError(f"{where}: runs are named run_<i> and hold absolute_metrics")
                    for step, values in steps.items():
                        values = mapping(values, f"{where}/{step}")
                        if step != "absolute_metrics" and not (step.startswith("step_")
                                                               and isinstance(values.get("step_count"), int)):
                            raise ValueError(f"{where}/{step}: steps are step_<k> with an int step_count")
                        for metric, series in values.items():
                            if metric == "step_count":
                                continue
                            if not isinstance(series, list) or not all(isinstance(v, (int, float)) and
                                                                       math.isfinite(v) for v in series):
                                raise ValueError(f"{where}/{step}/{metric}: a list of finite numbers")


def write_scores(evaluation: Evaluation, out: str | Path) -> Path:
    """``scores.json`` (marl-eval's layout) into ``out``, atomically; a slimmed folder's ``scores.json.gz``
    (``sb3_murppo.experiments.slim_results``) is written in that one, gzipped, form."""
    from sb3_murppo.common.files import atomic_write

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scores = marl_eval_scores(evaluation)
    validate_marl_eval(scores)
    if (out / "scores.json.gz").is_file() and not (out / "scores.json").is_file():
        data = gzip.compress(json.dumps(scores).encode(), compresslevel=9, mtime=0)
        return atomic_write(out / "scores.json.gz", lambda partial: partial.write_bytes(data))
    return atomic_write(out / "scores.json", lambda partial: partial.write_text(json.dumps(scores)))


def write_outputs(evaluation: Evaluation, out: str | Path, command: str = "", elapsed: float | None = None,
                  plots: bool = True) -> dict[str, Any]:
    """scores.json, summary.md and the figures into ``out``; returns the aggregates."""
    out = Path(out)
    write_scores(evaluation, out)
    result = aggregate(evaluation)
    matrices = result.pop("_matrices")
    per_cell = {cell.name: {label: cell_statistics([e for run in runs.values() for e in run], evaluation.max_steps)
                            for label, runs in evaluation.rows[cell.name].items()} for cell in evaluation.cells}
    (out / "aggregates.json").write_text(json.dumps({**result, "cells": per_cell}, indent=1))
    (out / "summary.md").write_text(summary_markdown(evaluation, result, per_cell, command, elapsed))
    if plots:
        from sb3_murppo.evaluation.plots import make_protocol_figures

        make_protocol_figures(evaluation, result, matrices, out)
    return result


def summary_markdown(evaluation: Evaluation, result: dict[str, Any], per_cell: dict[str, dict], command: str,
                     elapsed: float | None) -> str:
    lines = ["# Evaluation protocol", ""]
    if command:
        lines.append(f"Command: `{command}`" + (f" ({elapsed / 60:.1f} min)" if elapsed is not None else ""))
        lines.append("")
    cells = counted(len(evaluation.cells), "cell")
    last_seed = EPISODE_SEED + evaluation.episodes - 1
    episodes = (f"{evaluation.episodes} fixed episodes each (seeds {EPISODE_SEED}..{last_seed})"
                if evaluation.episodes != 1 else f"1 fixed episode each (seed {EPISODE_SEED})")
    lines += [f"{cells} (those the policies asked for can play: a model plays the cells of its own team size, sector "
              f"count and emitter count), {episodes}; ε = 0 for every policy; `greedy` = argmax actions, "
              "`sampled` = actions drawn from the policy. Rates are the **fraction of steps localized** (I(t) = 1); "
              "\"localized episodes\" is the fraction of episodes localized at least once.", "",
              "## Aggregates over cells, over runs (normalized score: 0 = random, 1 = oracle; rliable, 95 % "
              f"stratified-bootstrap CIs over runs, {BOOTSTRAP_REPS} reps)", "",
              "A run's score in a cell is its mean over the cell's episodes; the bootstrap resamples runs. A "
              "reference policy is one run, so its interval has no width: the per-episode table below shows "
              "its spread.", "",
              "| policy / mode | runs | IQM | mean | optimality gap |", "|---|---|---|---|---|"]

    def row(values: dict) -> str:
        return " | ".join(f"{values[k]['point']:.3f} [{values[k]['ci'][0]:.3f}, {values[k]['ci'][1]:.3f}]"
                          for k in ("iqm", "mean", "optimality_gap"))

    for label, values in result["aggregates"].items():
        lines.append(f"| {label} | {result['runs'][label]} | {row(values)} |")
    if result["probability_of_improvement"]:
        lines += ["", "Probability of improvement (P(X > Y) of a run of X over a run of Y in a cell, averaged over "
                  "the cells):", "", "| X > Y | P |", "|---|---|"]
        lines += [f"| {pair} | {p:.3f} |" for pair, p in result["probability_of_improvement"].items()]
    if result.get("aggregates_per_episode"):
        lines += ["", "### The same over single episodes (a description of the episodes' spread, not of the "
                  "uncertainty about a policy)", "", "| policy / mode | IQM | mean | optimality gap |",
                  "|---|---|---|---|"]
        lines += [f"| {label} | {row(values)} |" for label, values in result["aggregates_per_episode"].items()]
    lines += ["", "## Per cell", "",
              "| cell | policy / mode | rate (fraction of steps) | localized episodes | first localization: median "
              "[2.5, 97.5 %] | error mean / median (m) | collisions per episode | rate per emitter |",
              "|---|---|---|---|---|---|---|---|"]
    for cell, labels in per_cell.items():
        for label, s in labels.items():
            error = ("–" if s["localization_error_mean"] is None else
                     f"{s['localization_error_mean']:.1f} / {s['localization_error_median']:.1f}")
            lines.append(f"| {cell} | {label} | {s['localization_rate']:.3f} | {s['localized_episode_fraction']:.2f} | "
                         f"{s['first_localization_step_median']:.0f} [{s['first_localization_step_p2_5']:.0f}, "
                         f"{s['first_localization_step_p97_5']:.0f}] | {error} | {s['collisions_per_episode']:.1f} | "
                         f"{s['emitter_localization_rate']:.3f} |")
    lines += ["", f"A first-localization step of {evaluation.max_steps + 1} means never localized (censored). "
              "The rate counts the steps where every emitter is localized; the rate per emitter is the emitters' "
              "mean of the fraction of steps each is (the same with one emitter; docs/model.md §11)."]
    return "\n".join(lines) + "\n"
