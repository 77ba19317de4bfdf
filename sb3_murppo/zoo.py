"""rl-zoo3 integration: our algorithms in ``rl_zoo3.ALGOS``, our env in its experiment manager.

``TeamExperimentManager`` is rl-zoo3's ``ExperimentManager`` (YAML parsing, schedules,
``logs/<algo>/<env>_<n>/`` layout, saving, checkpoints, continuing, Optuna) with the
parts that must know about teams replaced:

* ``create_envs`` builds ``envs.make_vec_env`` (n_envs copies × m UAV slots, the ``--vec-env`` backend);
* callback frequencies are given in timesteps and SB3 counts ``n_envs × m`` timesteps per
  vec-env step, so they are divided by ``n_envs × m`` (rl-zoo divides by ``n_envs``);
* evaluation is :class:`~sb3_murppo.evaluation.callback.TeamEvalCallback`: localization rate
  and team reward, and ``best_model.zip`` chosen by localization rate;
* ``env_kwargs`` from the command line update the YAML's (rl-zoo replaces them whole);
* ``-optimize`` maximizes the evaluation localization rate with our samplers.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import io
import math
import os
import pprint
import re
import signal
import socket
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import rl_zoo3
from rl_zoo3 import hyperparams_opt
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import SimpleLinearSchedule, get_callback_list
from stable_baselines3.common.callbacks import CheckpointCallback, ProgressBarCallback
from torch import nn

import envs
from envs.config import OBSERVATION_FIELDS, first_line, message_line
from envs.vec_env import check_world_device
from sb3_murppo import ALGOS
from sb3_murppo.common.files import sigterm_as_interrupt
from sb3_murppo.common.learning.training_output import CompactLogCallback
from sb3_murppo.common.learning.validation import check_positive_int
from sb3_murppo.evaluation.callback import TeamEvalCallback
from sb3_murppo.evaluation.episodes import evaluate_team, model_policy
from sb3_murppo.zoo_arguments import LINEAR_SCHEDULE, OBJECTIVE_BATCHES, CheckedStoreDict, hyperparams_path


def hyperparams_block(path: str | Path) -> dict[str, Any]:
    """The ``RadiationSearch-v0`` block of a hyperparameter YAML (else its ``default`` block), as written:
    the one reader of the YAML files besides rl-zoo3's own (which ``train.py`` uses, after
    ``TeamExperimentManager`` has checked the file with this one). A parse error names the file and the
    line; a file without such a block names what it holds instead."""
    import yaml

    try:
        content = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(error, "problem", None) or message_line(error)
        raise ValueError(f"{where}: not valid YAML ({problem})") from None
    block = content.get(envs.ENV_ID, content.get("default")) if isinstance(content, dict) else None
    if not isinstance(block, dict):
        if content is None:
            found = "an empty file"
        elif isinstance(content, dict) and (envs.ENV_ID in content or "default" in content):
            name = envs.ENV_ID if envs.ENV_ID in content else "default"
            found = f"'{name}': {content[name]!r}"
        elif isinstance(content, dict) and content:
            found = f"the sections {sorted(map(str, content))}"
        else:
            found = f"a {type(content).__name__}"
        raise ValueError(f"{path}: expected a mapping with a '{envs.ENV_ID}' or 'default' section of "
                         f"hyperparameters, got {found}")
    return dict(block)


def policy_kwargs_from_string(text: str) -> dict[str, Any]:
    """A YAML ``policy_kwargs`` string as the dict it names, evaluated as rl-zoo3 does (``nn`` and ``dict`` in
    scope), or a ``ValueError`` naming it."""
    try:
        value = eval(text, {"nn": nn, "dict": dict})  # rl-zoo3 evaluates it the same way
    except Exception as error:
        raise ValueError(f"policy_kwargs={text!r} is invalid: a Python expression such as \"dict(net_arch=[64, 64])\""
                         f" ({type(error).__name__}: {error})") from None
    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs={text!r} is invalid: it must give a dict")
    return value


def algorithm_hyperparams(algo_or_path: str | Path, learned: bool = False) -> dict[str, Any]:
    """The constructor arguments of a shipped configuration (``hyperparams/[learned/]<algo>.yml``) or of a
    YAML path, with ``policy_kwargs`` evaluated; ``env_kwargs``, ``n_envs`` and ``n_timesteps`` included."""
    path = Path(algo_or_path) if str(algo_or_path).endswith((".yml", ".yaml")) else hyperparams_path(
        str(algo_or_path), learned=learned)
    params = hyperparams_block(path)
    if isinstance(params.get("policy_kwargs"), str):
        params["policy_kwargs"] = policy_kwargs_from_string(params["policy_kwargs"])
    return params


def register() -> None:
    """Put our algorithms, env id and samplers where rl-zoo3 looks them up (idempotent)."""
    rl_zoo3.ALGOS.update(ALGOS)  # the same dict object as rl_zoo3.utils.ALGOS / exp_manager's
    hyperparams_opt.HYPERPARAMS_SAMPLER.update(SAMPLERS)
    # our samplers suggest constructor arguments directly, so a stored trial's params need no conversion
    hyperparams_opt.HYPERPARAMS_CONVERTER.update({algo: dict for algo in SAMPLERS})
    # envs registers the env id on import (gym.make says how to build it), which rl-zoo3's id checks need


def constructor_arguments(cls: type) -> set[str]:
    """Every keyword ``cls(...)`` takes: the named parameters up the MRO while a constructor passes ``**kwargs`` on."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        parameters = inspect.signature(klass.__init__).parameters.values()
        names |= {p.name for p in parameters if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            break
    return names


def hyperparameter_names(cls: type) -> set[str]:
    """The keywords of ``cls(...)`` that a YAML file or ``-params`` may set: its constructor's arguments less
    ``self``, ``env`` and SB3's private ones (``_init_setup_model`` is no hyperparameter)."""
    return {name for name in constructor_arguments(cls) - {"self", "env"} if not name.startswith("_")}


def override_names(cls: type) -> set[str]:
    """The hyperparameters of ``cls`` that a command's overrides (``compare --params``, ``probe_learning
    --params``) may set: :func:`hyperparameter_names` less ``seed`` and ``verbose``, which such a command sets
    for each run itself."""
    return hyperparameter_names(cls) - {"seed", "verbose"}


SET_BY_TRAIN_FLAGS = {"seed": "--seed", "verbose": "--verbose", "device": "--device",
                      "tensorboard_log": "-tb/--tensorboard-log"}
"""Constructor arguments that ``train.py`` passes from its own flags (as rl-zoo3 does), so that a YAML file or
``--hyperparams`` giving one as well would reach the constructor twice."""


_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _number_or_itself(value: Any) -> Any:
    """``"1e-4"`` → ``1e-4`` (PyYAML's reading of a float without a dot), anything else unchanged."""
    if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
        number = float(value)
        return int(number) if number.is_integer() and not any(c in value for c in ".eE") else number
    return value


_UNSUPPORTED_WRAPPING = {
    "normalize": "VecNormalize would rescale the observation fields the policy's rules read (docs/model.md §3, §6)",
    "frame_stack": "stacked frames would move the observation fields the policy's rules read (docs/model.md §3, §6)",
    "env_wrapper": "the team's vec env is one batched world (or SuperSuit's per-agent views), not Gymnasium envs "
                   "to wrap",
    "vec_env_wrapper": "the team's vec env and its SlotVecMonitor are built by the plugin (make_vec_env); wrap it in "
                       "your own script",
    "monitor_kwargs": "the team's episodes are recorded by SlotVecMonitor, with the env's infos",
}
"""rl-zoo3's hyperparameters that wrap the env, which this integration does not apply: each with why."""


# ------------------------------------------------------------------ Optuna samplers
def sample_murppo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    return {
        "learning_rate": trial.suggest_float("learning_rate", 3e-5, 1e-3, log=True),
        "critic_learning_rate": trial.suggest_float("critic_learning_rate", 1e-4, 3e-3, log=True),
        "n_epochs": trial.suggest_categorical("n_epochs", [4, 10, 20]),
        "batch_size": trial.suggest_categorical("batch_size", [50, 100, 200]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
    }


def sample_mappo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 2e-3, log=True),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 15]),
        "batch_size": trial.suggest_categorical("batch_size", [50, 100, 200]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.99]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
    }


def sample_maa2c_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 2e-3, log=True),
        "n_steps": trial.suggest_categorical("n_steps", [5, 10, 20]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
    }


SAMPLERS = {"murppo": sample_murppo_params, "ippo": sample_murppo_params, "mappo": sample_mappo_params,
            "maa2c": sample_maa2c_params}


class TeamTrialEvalCallback(TeamEvalCallback):
    """Reports the evaluation localization rate to an Optuna trial and prunes (rl-zoo's TrialEvalCallback)."""

    def __init__(self, eval_env, trial: optuna.Trial, **kwargs: Any):
        super().__init__(eval_env, verbose=0, **kwargs)
        self.trial, self.eval_idx, self.is_pruned = trial, 0, False

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            metrics = self.evaluate()
            self.eval_idx += 1
            self.trial.report(metrics["localization_rate"], self.eval_idx)
            if self.trial.should_prune():
                self.is_pruned = True
                return False
        return True


def storage_error(storage: str) -> str | None:
    """Why ``--storage`` cannot hold an Optuna study, in one line, or None: rl-zoo3 takes a path ending in
    ``.log`` as a journal file and anything else as an RDB URL, which SQLAlchemy must parse and whose
    database driver must be installed (checked here, before any work, without connecting)."""
    if storage.endswith(".log"):
        path = Path(storage)
        if path.is_dir() or any(parent.exists() and not parent.is_dir() for parent in path.parents):
            return f"--storage {storage}: a journal file path (*.log) whose folder can hold it"
        return None
    from sqlalchemy.engine import make_url

    try:
        make_url(storage).get_dialect().import_dbapi()
    except Exception as error:  # a string SQLAlchemy cannot parse, or a driver that is not installed
        reason = message_line(error)
        return (f"--storage {storage}: a journal file (*.log) or an RDB URL whose driver is installed "
                f"(sqlite:///study.db, postgresql://...); {type(error).__name__}: {reason}")
    return None


def worker_sampler_seed(seed: int) -> int:
    """A sampler seed of this worker's own: the training seed mixed with the host name and process id.

    Several ``train.py -optimize`` workers on one study then draw different parameters even with the same
    ``--seed``; ``--sampler-seed`` gives a fixed one instead (one worker, reproducible).
    """
    digest = hashlib.sha256(f"{seed}:{socket.gethostname()}:{os.getpid()}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


class TeamExperimentManager(ExperimentManager):
    """rl-zoo3's ExperimentManager for the per-agent radiation-search vec env (module docstring)."""

    def __init__(self, *args: Any, sampler_seed: int | None = None, objective_batches: int = OBJECTIVE_BATCHES,
                 vec_env_backend: str = "batched", world_device: str | None = None, trust_model: bool = False,
                 **kwargs: Any):
        register()
        if vec_env_backend not in envs.BACKENDS:
            raise ValueError(f"vec_env_backend={vec_env_backend!r} is invalid: allowed are {list(envs.BACKENDS)}")
        check_world_device(world_device, vec_env_backend)  # before any work (the run folder is claimed below)
        self.vec_env_backend = vec_env_backend
        self.world_device = world_device
        self.trust_model = trust_model  # -i: let the load unpickle what it cannot rebuild (model_files)
        algo = kwargs.get("algo", args[1] if len(args) > 1 else None)
        if kwargs.get("config") is None:
            kwargs["config"] = str(hyperparams_path(algo))
        check_positive_int(objective_batches, "objective_batches")
        super().__init__(*args, **kwargs)
        self._cli_env_kwargs = dict(self.env_kwargs)  # the command line's, before the YAML is read
        self._claim_run_folder()
        self.sampler_seed = worker_sampler_seed(self.seed) if sampler_seed is None else sampler_seed
        self.objective_batches = objective_batches

    # ------------------------------------------------------------- config
    def _claim_run_folder(self) -> None:
        """Create ``<log folder>/<algo>/<env>_<n>`` now, taking the next free n: rl-zoo3 picks n from the
        folders that exist and creates the folder later, so two runs started together in one ``-f`` shared
        an id and one overwrote the other's model. ``os.mkdir`` fails on an existing folder, atomically."""
        folder = Path(self.save_path)
        if self.optimize_hyperparameters:
            return  # Optuna's trials save nothing here
        prefix, _, run_id = folder.name.rpartition("_")
        if not run_id.isdigit():  # --uuid: the id is unique already
            folder.mkdir(parents=True, exist_ok=True)
            return
        number = int(run_id)
        folder.parent.mkdir(parents=True, exist_ok=True)
        while True:
            candidate = folder.parent / f"{prefix}_{number}"
            try:
                candidate.mkdir()
                break
            except FileExistsError:
                number += 1
        self.save_path = str(candidate)
        self.params_path = f"{self.save_path}/{self.env_name}"

    def _check_config_file(self) -> None:
        """The YAML file's shape, before rl-zoo3 reads it (:func:`hyperparams_block`): a parse error names the
        file and the line; a file that is not ``{env id or default: {hyperparameter: value}}``, or has no
        ``policy`` or ``n_timesteps``, is named too."""
        path = str(self.config)
        if not path.endswith((".yml", ".yaml")):
            return
        try:
            section = hyperparams_block(path)
        except ValueError as error:
            raise ValueError(f"-conf {error}") from None
        for key, example in (("policy", "policy: MlpPolicy"), ("n_timesteps", "n_timesteps: !!float 3e5")):
            if key not in section:
                raise ValueError(f"-conf {path}: the section has no '{key}' (e.g. {example})")
        if not isinstance(section.get("env_kwargs", {}) or {}, dict):
            raise ValueError(f"-conf {path}: env_kwargs must be a mapping of config fields (e.g. scenario: hard), "
                             f"got {type(section['env_kwargs']).__name__}")

    def _check_counts(self, hyperparams: dict[str, Any]) -> None:
        """``n_envs`` and ``n_timesteps`` of the merged hyperparameters (the YAML's, or ``-params``' that override
        them), named by where they came from."""
        for key, kinds, allowed in (("n_envs", int, "an integer >= 1 (copies of the env)"),
                                    ("n_timesteps", (int, float), "a number of timesteps >= 1")):
            if key not in hyperparams:
                continue
            value = _number_or_itself(hyperparams[key])
            if isinstance(value, kinds) and not isinstance(value, bool) and math.isfinite(value) and value >= 1:
                continue
            where = "-params" if key in (self.custom_hyperparams or {}) else f"-conf {self.config}:"
            raise ValueError(f"{where} {key}={hyperparams[key]!r} is invalid: {allowed}")

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        self._check_config_file()
        cli = self._cli_env_kwargs
        self.env_kwargs = {}  # keep rl-zoo from replacing the YAML's env_kwargs wholesale
        # rl-zoo3 prints the YAML's values before the command line's env options are merged in (a
        # --scenario easy run would show scenario: paper); the merged values are printed below instead
        with contextlib.redirect_stdout(io.StringIO()):
            hyperparams, saved = super().read_hyperparameters()
        self._check_counts(hyperparams)
        if self.trial_id is not None and self.trial_id == 0 and self.storage and self.study_name:
            # rl-zoo3 tests the trial id for truth, so trial 0 would be ignored
            hyperparams.update({**self.load_trial(self.storage, self.study_name, 0), **(self.custom_hyperparams or {})})
            saved = type(saved)(sorted({**saved, **hyperparams}.items()))
        merged = {**(hyperparams.get("env_kwargs") or {}), **cli}
        trained = envs.make_config(**merged)  # an unknown scenario or field fails here, naming it
        hyperparams["env_kwargs"] = merged
        saved["env_kwargs"] = merged
        # --eval-env-kwargs override the training env's settings field by field (rl-zoo3 replaces them whole)
        self.eval_env_kwargs = {**merged, **(self._eval_env_kwargs_args or {})}
        # the evaluation env's warnings (a team too small for its emitters) are held back until the checks
        # below pass: a refused command prints its one-line error alone
        with warnings.catch_warnings(record=True) as held_back:
            warnings.simplefilter("always")
            evaluated = envs.make_config(**self.eval_env_kwargs)
        if evaluated.n_uavs != trained.n_uavs:
            raise ValueError(f"--eval-env-kwargs n_uavs:{evaluated.n_uavs} cannot evaluate a team trained with "
                             f"n_uavs={trained.n_uavs}: a model acts for the team size it was trained with")
        for name in OBSERVATION_FIELDS:  # what a UAV observes and can do must match too
            if getattr(evaluated, name) != getattr(trained, name):
                raise ValueError(f"--eval-env-kwargs {name}:{getattr(evaluated, name)!r} cannot evaluate a team "
                                 f"trained with {name}={getattr(trained, name)!r}: a model acts on the observations "
                                 "and actions it was trained with")
        for warning in held_back:
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
        self.env_kwargs = merged
        if self.verbose > 0:
            print(f"Hyperparameters from {self.config}" + (", with the command line's overrides" if cli or
                                                            self.custom_hyperparams else "")
                  + ("" if self.verbose > 1 else " (--verbose 2 lists them)"))
            if self.verbose > 1:
                pprint.pprint(saved)
        return hyperparams, saved

    @staticmethod
    def _preprocess_schedules(hyperparams: dict[str, Any]) -> dict[str, Any]:
        """rl-zoo3's schedule preprocessing (``lin_<x>`` strings, constants), also for the critic's β.

        PyYAML reads ``1e-4`` (no dot) as a string: any value that is a number written as a string becomes
        that number, and a schedule string other than ``lin_<number>`` is refused by name (rl-zoo3 would
        fail with "not enough values to unpack")."""
        hyperparams = {key: _number_or_itself(value) for key, value in hyperparams.items()}
        for key in ("learning_rate", "clip_range", "clip_range_vf", "critic_learning_rate"):
            value = hyperparams.get(key)
            if isinstance(value, str) and not LINEAR_SCHEDULE.fullmatch(value):
                raise ValueError(f"{key}={value!r} is invalid: a number or 'lin_<number>' (a linear schedule)")
        hyperparams = ExperimentManager._preprocess_schedules(hyperparams)
        value = hyperparams.get("critic_learning_rate")
        if isinstance(value, str):
            kind, _, initial = value.partition("_")
            try:
                hyperparams["critic_learning_rate"] = SimpleLinearSchedule(float(initial))
            except ValueError:
                kind = ""
            if kind != "lin":
                raise ValueError(f"critic_learning_rate={value!r} is invalid: a number or 'lin_<number>'")
        return hyperparams

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True
                   ) -> dict[str, Any]:
        """rl-zoo3's trial loading, with a clear error for a trial the study does not have."""
        try:
            return super().load_trial(storage, study_name, trial_id, convert)
        except (IndexError, KeyError) as error:
            raise ValueError(f"--trial-id {trial_id}: study {study_name!r} in {storage} has no such trial") from error

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]):
        """rl-zoo3's preprocessing, then every key checked against the algorithm's constructor (a typo such as
        ``lerning_rate`` is named with the allowed keys before any work starts). rl-zoo3's wrapper keys
        (``_UNSUPPORTED_WRAPPING``) are refused by name: :meth:`create_envs` builds the team's vec env, which
        they would not reach, and the policy reads the observation's fields by position and value."""
        for key, reason in _UNSUPPORTED_WRAPPING.items():
            if hyperparams.get(key) not in (None, False, 0, {}, ""):
                raise ValueError(f"{key}={hyperparams[key]!r} is not supported: {reason}; allowed is leaving it out")
        if "ParallelTrainCallback" in str(hyperparams.get("callback", "")):
            raise ValueError(f"callback={hyperparams['callback']!r} is not supported: rl-zoo3's "
                             "ParallelTrainCallback trains an off-policy algorithm's replay buffer in a second "
                             "process, and the plugin's algorithms are on-policy; allowed are other SB3 callbacks")
        if isinstance(hyperparams.get("policy_kwargs"), str):
            policy_kwargs_from_string(hyperparams["policy_kwargs"])  # a clear error before rl-zoo3's eval
        # The YAML's callbacks are built once, here, with rl-zoo3's own reader, so that a bad entry is one line
        # (in rl-zoo3's preprocessing it is a traceback); rl-zoo3 gets the hyperparameters without the key
        callback_spec, callbacks = hyperparams.pop("callback", None), []
        if callback_spec is not None:
            try:
                callbacks = get_callback_list({"callback": callback_spec})
            except (ImportError, AttributeError, TypeError, AssertionError) as error:
                raise ValueError(f"callback={callback_spec!r} could not be built ({first_line(error)}); "
                                 "a callback is a class path, or {class path: {argument: value}} for its "
                                 "arguments") from None
        processed, env_wrapper, zoo_callbacks, vec_env_wrapper = super()._preprocess_hyperparams(hyperparams)
        if callback_spec is not None:
            self.specified_callbacks = callback_spec  # what rl-zoo3 keeps of the key (its Optuna trials read it)
        for key, flag in SET_BY_TRAIN_FLAGS.items():
            if key in processed:
                raise ValueError(f"{key}={processed[key]!r} is not a hyperparameter here: train.py's {flag} sets it; "
                                 "allowed is leaving it out of the YAML and --hyperparams")
        allowed = hyperparameter_names(ALGOS[self.algo]) - set(SET_BY_TRAIN_FLAGS)
        unknown = sorted(set(processed) - allowed)
        if unknown:
            raise ValueError(f"unknown hyperparameter(s) {unknown} for --algo {self.algo}: allowed are "
                             f"{sorted(allowed | {'n_envs', 'n_timesteps', 'env_kwargs'})}")
        return processed, env_wrapper, zoo_callbacks + callbacks, vec_env_wrapper

    @property
    def n_uavs(self) -> int:
        return envs.make_config(**self.env_kwargs).n_uavs

    # ------------------------------------------------------------ training
    def learn(self, model) -> None:
        """rl-zoo3's ``learn`` with SIGTERM handled like Ctrl-C (the model is then saved) and, for ``-i``,
        the run's counters continued (``reset_num_timesteps=False``: timesteps, ε and schedules go on)."""
        continuing = bool(self.trained_agent)
        self.target_timesteps = (model.num_timesteps if continuing else 0) + self.n_timesteps
        self.interrupted = False
        learn = functools.partial(type(model).learn, model, **({"reset_num_timesteps": False} if continuing else {}))

        def learn_noting_interrupts(*args, **kwargs):
            # rl-zoo3's learn swallows KeyboardInterrupt to save the model: note it here, so that a run a
            # callback ended early (StopTrainingOnMaxEpisodes, ...) is not reported as interrupted
            try:
                return learn(*args, **kwargs)
            except KeyboardInterrupt:
                self.interrupted = True
                raise

        previous_handler = sigterm_as_interrupt()
        model.learn = learn_noting_interrupts
        try:
            super().learn(model)
        finally:
            if previous_handler is not None:
                signal.signal(signal.SIGTERM, previous_handler)
            model.__dict__.pop("learn", None)

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env):
        """rl-zoo3's ``-i`` load, safe unless ``--trust-model`` (``sb3_murppo.common.model_files.model_file``)."""
        return super()._load_pretrained_agent({**hyperparams, "trust": self.trust_model}, env)

    # --------------------------------------------------------------- envs
    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False):
        env_kwargs = self.eval_env_kwargs if eval_env else self.env_kwargs
        venv = envs.make_vec_env(n_envs=n_envs, seed=self.seed + (1_000 if eval_env else 0), monitor=False,
                                 backend=self.vec_env_backend, world_device=self.world_device, **env_kwargs)
        log_dir = None if eval_env or no_log else self.save_path
        filename = None if log_dir is None else os.path.join(log_dir, "monitor.csv")
        if filename is not None:
            os.makedirs(log_dir, exist_ok=True)
        return envs.SlotVecMonitor(venv, filename=filename)

    def _eval_env(self) -> envs.RadiationSearchEnv:
        return envs.RadiationSearchEnv(**self.eval_env_kwargs)

    def create_callbacks(self) -> None:
        per_step = self.n_envs * self.n_uavs  # SB3 timesteps per vec-env step
        if self.show_progress:
            self.callbacks.append(ProgressBarCallback())
        if self.verbose == 1:  # one line per log interval; --verbose 2 keeps SB3's full tables
            self.callbacks.append(CompactLogCallback(self.n_timesteps))
        if self.save_freq > 0:
            self.save_freq = max(self.save_freq // per_step, 1)
            self.callbacks.append(CheckpointCallback(save_freq=self.save_freq, save_path=self.save_path,
                                                     name_prefix="rl_model", verbose=1))
        if self.eval_freq > 0 and not self.optimize_hyperparameters:
            self.eval_freq = max(self.eval_freq // per_step, 1)
            if self.verbose > 0:
                print("Creating test environment")
            self.callbacks.append(TeamEvalCallback(self._eval_env(), eval_freq=self.eval_freq,
                                                   n_eval_episodes=self.n_eval_episodes,
                                                   best_model_save_path=self.save_path, log_path=self.save_path,
                                                   deterministic=True, verbose=self.verbose))

    # ------------------------------------------------------------- Optuna
    def _create_sampler(self, sampler_method: str) -> optuna.samplers.BaseSampler:
        """rl-zoo3's sampler, seeded with this worker's ``sampler_seed`` instead of the training ``--seed``.

        Workers of one study that share ``--seed`` would otherwise draw the same parameters (TPE's start-up
        trials and the random sampler are seeded draws) and spend the study's trials on duplicates.
        """
        seed, self.seed = self.seed, self.sampler_seed
        try:
            sampler = super()._create_sampler(sampler_method)
        finally:
            self.seed = seed
        if self.verbose > 0:
            print(f"Sampler seed: {self.sampler_seed} (this worker's; --sampler-seed fixes it)")
        return sampler

    def objective(self, trial: optuna.Trial) -> float:
        """rl-zoo3's objective with the team evaluation: maximize the evaluation localization rate.

        Intermediate evaluations (``--n-evaluations``, ``--eval-episodes`` each) feed the pruner; the value
        of a trial that ran to the end is the final model's mean greedy localization rate over
        ``objective_batches`` batches of ``--eval-episodes`` episodes, each batch on its own episode seeds,
        so that one lucky batch does not pick the winner. The batch rates, the sampler seed and the worker
        are stored as the trial's user attributes.
        """
        trial.set_user_attr("sampler_seed", self.sampler_seed)
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        kwargs = self._hyperparams.copy()
        kwargs.update(SAMPLERS[self.algo](trial, self.n_actions, self.n_envs, {}))
        env = self.create_envs(self.n_envs, no_log=True)
        model = ALGOS[self.algo](env=env, tensorboard_log=None, seed=None, verbose=0, device=self.device, **kwargs)
        per_step = self.n_envs * self.n_uavs
        eval_freq = max(int(self.n_timesteps / self.n_evaluations) // per_step, 1)
        callback = TeamTrialEvalCallback(self._eval_env(), trial, eval_freq=eval_freq,
                                         n_eval_episodes=self.n_eval_episodes)
        try:
            model.learn(self.n_timesteps, callback=callback)
        except (AssertionError, ValueError) as error:
            print(error)
            raise optuna.exceptions.TrialPruned() from error
        finally:
            env.close()
        if callback.is_pruned:
            raise optuna.exceptions.TrialPruned()
        eval_env = self._eval_env()
        metrics = evaluate_team(eval_env, model_policy(model, eval_env, deterministic=True),
                                self.n_eval_episodes * self.objective_batches, seed=callback.eval_seed)
        rates = [e["localization_rate"] for e in metrics["episodes"]]
        batches = [float(np.mean(rates[b * self.n_eval_episodes:(b + 1) * self.n_eval_episodes]))
                   for b in range(self.objective_batches)]
        trial.set_user_attr("objective_batch_rates", batches)
        return float(np.mean(batches))


__all__ = ["OBJECTIVE_BATCHES", "SAMPLERS", "CheckedStoreDict", "TeamExperimentManager", "hyperparams_path", "register",
           "worker_sampler_seed"]
