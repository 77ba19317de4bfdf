"""Saving, loading and exporting the plugin's models: atomic saves, safe loads, clear errors.

A model file is SB3's zip plus the team size ``n_uavs`` and the algorithm's name. :class:`ModelFile` reads
one without unpickling anything: SB3 writes every value that JSON cannot hold as a cloudpickle payload,
and unpickling a payload runs whatever code it names. So :meth:`ModelFilesMixin.load` rebuilds each
such value (the spaces, the schedules, the policy's keyword arguments, the classes) from the plain
attributes SB3 writes beside it, and hands them to SB3's ``load`` as ``custom_objects``: SB3 then
unpickles nothing, and it reads the weights with ``torch.load(weights_only=True)``. A file with a value
that cannot be rebuilt that way is refused, naming ``trust=True``. :meth:`load` also refuses, in one line,
a missing or corrupt file, another algorithm's model, and a team or observation mismatch with the given
env. Files saved before the team size had one name (``n_agents``) still load.
"""

from __future__ import annotations

import contextlib
import io
import json
import pathlib
import re
import zipfile
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from envs.config import message_line
from sb3_murppo.common.files import atomic_write

# The modules that held the plugin's saved classes in files of sb3-murppo <= 0.1.0, before sb3_murppo.common
# was grouped by feature: such files still load (safely, or with trust).
FORMER_MODULES = {"sb3_murppo.common.team_policies": "sb3_murppo.common.centralized.policies",
                  "sb3_murppo.common.buffers": "sb3_murppo.common.learning.buffers"}
SAVED_CLASSES = ("policy_class", "rollout_buffer_class")

TRUST_HINT = "load it with trust=True (the command lines' --trust-model) only if you trust where it came from"


class UnsafeModelFile(ValueError):
    """A model file holds a value that only unpickling (which can run code) would read."""


def recorded_scenario(value: Any) -> str | None:
    """A model file's or an export manifest's ``training_scenario`` where it names a preset; None otherwise (a file
    saved before it was recorded, or a preset this version does not have)."""
    from envs.config import SCENARIOS

    return value if value in SCENARIOS else None


class ModelFile:
    """A model zip, opened once and read without unpickling: its JSON ``data`` and its file names.

    :param path: the ``.zip`` (a path without the suffix finds ``path.zip``, as SB3's ``load`` does).
    :raises FileNotFoundError: no such file.
    :raises ValueError: not a readable SB3 zip (one line naming the file and what is wrong).
    """

    def __init__(self, path: str | pathlib.Path | io.BufferedIOBase, what: str = "model file"):
        if isinstance(path, io.IOBase):  # SB3's load also takes file objects: read it, leave it where it was
            start = path.tell()
            source, self.path = io.BytesIO(path.read()), pathlib.Path("<file object>")
            path.seek(start)
        else:
            candidate = pathlib.Path(path)
            if not candidate.exists() and candidate.with_suffix(".zip").exists():
                candidate = candidate.with_suffix(".zip")
            if not candidate.is_file():
                raise FileNotFoundError(f"no {what} at {path}")
            source = self.path = candidate
        try:
            with zipfile.ZipFile(source) as archive:
                self.raw: dict[str, Any] = json.loads(archive.read("data"))
        except KeyError:
            raise ValueError(f"{self.path} is not a readable {what}: the zip has no 'data' entry") from None
        except (zipfile.BadZipFile, EOFError, OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ValueError(f"{self.path} is not a readable {what} (corrupt or not an SB3 zip): "
                             f"{type(error).__name__}: {error}") from None
        if not isinstance(self.raw, dict):
            raise ValueError(f"{self.path} is not a readable {what}: its 'data' is not a JSON object")

    def plain(self, key: str, default: Any = None) -> Any:
        """A value JSON holds as it is; ``default`` for a missing or pickled one."""
        value = self.raw.get(key, default)
        return default if _pickled(value) else value

    @property
    def algorithm(self) -> str | None:
        """The name of the algorithm that saved the file (files saved before it was recorded: None)."""
        return self.plain("algorithm")

    @property
    def team_size(self) -> int | None:
        """``n_uavs`` (``n_agents`` in files of sb3-murppo <= 0.1.0); None for a file of another library."""
        value = self.plain("n_uavs", self.plain("n_agents"))
        return None if value is None else int(value)

    @property
    def scenario(self) -> str | None:
        """The preset of the env the model last trained on (files saved before it was recorded: None)."""
        return recorded_scenario(self.plain("training_scenario"))

    @property
    def observation_kwargs(self) -> dict[str, Any]:
        """The env options that shaped the observations and actions (``scan_memory``, ``n_sectors``; a field the
        file does not record has its default, which it had when the file was saved); {} before any was recorded."""
        from envs.config import complete_observation_kwargs

        return complete_observation_kwargs(self.plain("observation_kwargs"))

    @property
    def observation_shape(self) -> tuple[int, ...] | None:
        space = self.raw.get("observation_space")
        return tuple(space["_shape"]) if isinstance(space, dict) and "_shape" in space else None

    @property
    def num_timesteps(self) -> int:
        return int(self.plain("num_timesteps", 0) or 0)

    def class_module(self, key: str) -> str | None:
        """The module of a class saved under ``key`` (``policy_class``, ``rollout_buffer_class``), by its
        current name (:data:`FORMER_MODULES`)."""
        value = self.raw.get(key)
        return _current_module(value) if isinstance(value, dict) else None

    def class_objects(self, algorithm: type) -> dict[str, Any]:
        """The plugin's own saved classes (:data:`SAVED_CLASSES`) that this reader recognises, rebuilt without
        unpickling: also given to a trusted load, so that a file naming a class by a former module loads."""
        objects = {}
        for key in SAVED_CLASSES:
            value = self.raw.get(key)
            if _pickled(value):
                with contextlib.suppress(KeyError, ValueError, TypeError):
                    objects[key] = _rebuild(key, value, algorithm)
        return objects

    def safe_objects(self, algorithm: type) -> dict[str, Any]:
        """Every pickled value of the file rebuilt from its plain attributes, for SB3's ``custom_objects``.

        :raises UnsafeModelFile: a value this reader cannot rebuild (naming it and ``trust=True``).
        """
        objects: dict[str, Any] = {}
        for key, value in self.raw.items():
            if not _pickled(value):
                continue
            try:
                objects[key] = _rebuild(key, value, algorithm)
            except (KeyError, ValueError, TypeError) as error:
                raise UnsafeModelFile(f"{self.path}: its {key!r} ({value.get(':type:')}) can only be read by "
                                      f"unpickling, which can run code ({error}); {TRUST_HINT}") from None
        return objects


_METHOD = re.compile(r"^<function (\w+)\.\w+ at ")


def _saved_class_name(value: dict[str, Any]) -> str | None:
    """A saved class's name: SB3 writes its own attributes beside the payload, its methods as
    ``<function Name.method at 0x...>``."""
    for attribute in value.values():
        match = _METHOD.match(attribute) if isinstance(attribute, str) else None
        if match:
            return match.group(1)
    return None


def _current_module(value: dict[str, Any]) -> str | None:
    module = value.get("__module__")
    return FORMER_MODULES.get(module, module)


def _pickled(value: Any) -> bool:
    return isinstance(value, dict) and ":serialized:" in value


_CLASS = re.compile(r"^<class '([\w.]+)'>$")
_SCHEDULE = re.compile(r"^(\w+)\(([^()]*)\)$")


def _class_path(text: Any) -> str:
    match = _CLASS.match(str(text))
    if not match:
        raise ValueError(f"{text!r} is not a class")
    return match.group(1)


def _array(text: Any, dtype) -> np.ndarray:
    """numpy's ``str`` of a 1-d array (``[0. 1. inf]``) or of a scalar, back to an array."""
    if isinstance(text, (int, float)):
        return np.asarray(text, dtype=dtype)
    body = str(text).strip()
    if body.startswith("["):
        body = body.strip("[]")
        return np.array([float(v) for v in body.replace(",", " ").split()], dtype=dtype)
    return np.asarray(float(body), dtype=dtype)


class ProgressTimes:
    """``progress_remaining × initial_value``: rl-zoo3's ``lin_<x>`` schedule (``SimpleLinearSchedule``),
    rebuilt here without importing rl-zoo3 (the common layer does not)."""

    def __init__(self, initial_value: float):
        self.initial_value = float(initial_value)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial_value

    def __repr__(self) -> str:
        return f"SimpleLinearSchedule(initial_value={self.initial_value})"


def _schedule(text: Any):
    """A schedule from its ``repr``: SB3's ``ConstantSchedule`` / ``LinearSchedule``, rl-zoo3's ``lin_<x>``."""
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

    match = _SCHEDULE.match(str(text).strip())
    if not match:
        raise ValueError(f"{text!r} is not a known schedule")
    name, arguments = match.groups()
    values = {k.strip(): float(v) for k, v in (part.split("=") for part in arguments.split(",") if part.strip())}
    if name == "ConstantSchedule":
        return FloatSchedule(ConstantSchedule(values["val"]))
    if name == "LinearSchedule":
        return FloatSchedule(LinearSchedule(values["start"], values["end"], values["end_fraction"]))
    if name == "SimpleLinearSchedule":
        return FloatSchedule(ProgressTimes(values["initial_value"]))
    raise ValueError(f"{name} is not a known schedule")


def _allowed_class(path: str):
    """A class a policy's keyword arguments may name: torch's activations and optimizers."""
    import torch as th

    module, _, name = path.rpartition(".")
    if module.startswith("torch.nn.modules.") and isinstance(getattr(th.nn, name, None), type):
        return getattr(th.nn, name)
    if module.startswith("torch.optim.") and isinstance(getattr(th.optim, name, None), type):
        return getattr(th.optim, name)
    raise ValueError(f"{path} is not an activation or optimizer class of torch")


_CLASS_VALUED_KWARGS = ("activation_fn", "optimizer_class")
_SCHEDULE_KEYS = ("lr_schedule", "clip_range", "clip_range_vf", "learning_rate", "critic_learning_rate")


def _rebuild(key: str, value: dict[str, Any], algorithm: type) -> Any:
    from gymnasium import spaces

    kind = _class_path(value[":type:"])
    if key == "observation_space" and kind == "gymnasium.spaces.box.Box":
        dtype = np.dtype(value["dtype"])
        return spaces.Box(_array(value["low"], dtype), _array(value["high"], dtype), tuple(value["_shape"]), dtype)
    if key == "action_space" and kind == "gymnasium.spaces.multi_discrete.MultiDiscrete":
        start = value.get("start")
        return spaces.MultiDiscrete(_array(value["nvec"], np.int64), dtype=np.dtype(value["dtype"]),
                                    start=None if start is None else _array(start, np.int64))
    if key in _SCHEDULE_KEYS:
        from stable_baselines3.common.utils import ConstantSchedule, LinearSchedule

        if kind == "stable_baselines3.common.utils.FloatSchedule":
            return _schedule(value["value_schedule"])
        if kind == "stable_baselines3.common.utils.ConstantSchedule":
            return ConstantSchedule(float(value["val"]))
        if kind == "stable_baselines3.common.utils.LinearSchedule":
            return LinearSchedule(float(value["start"]), float(value["end"]), float(value["end_fraction"]))
        if kind == "rl_zoo3.utils.SimpleLinearSchedule":
            return ProgressTimes(float(value["initial_value"]))
    if key == "policy_kwargs" and kind in ("dict", "builtins.dict"):
        kwargs = {k: v for k, v in value.items() if not k.startswith(":")}
        for name in _CLASS_VALUED_KWARGS:
            if name in kwargs:
                kwargs[name] = _allowed_class(_class_path(kwargs[name]))
        if any(isinstance(v, str) and _CLASS.match(v) for v in kwargs.values()):
            raise ValueError("its policy_kwargs name a class this reader does not rebuild")
        return kwargs
    if key == "policy_class":
        module, name = _current_module(value), _saved_class_name(value)
        for candidate in dict.fromkeys(algorithm.policy_aliases.values()):
            if candidate.__module__ == module and candidate.__name__ == name:
                return candidate
        raise ValueError(f"a policy class {name} of {value.get('__module__')}, not one of "
                         f"{sorted({c.__name__ for c in algorithm.policy_aliases.values()})}")
    if key == "rollout_buffer_class":
        from sb3_murppo.common.learning.buffers import DualBranchRolloutBuffer

        module = _current_module(value)
        if module == DualBranchRolloutBuffer.__module__:
            return DualBranchRolloutBuffer
        if module == "stable_baselines3.common.buffers":
            return None  # SB3's own RolloutBuffer, which the algorithm picks when given None
        raise ValueError(f"a buffer class of {module}")
    if key == "return_rms" and kind == "stable_baselines3.common.running_mean_std.RunningMeanStd":
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        stats = RunningMeanStd(shape=())
        stats.mean, stats.var = _array(value["mean"], np.float64), _array(value["var"], np.float64)
        stats.count = float(value["count"])
        return stats
    if key in ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer"):
        return None  # the state of an interrupted rollout: SB3 starts afresh on the next learn
    raise ValueError(f"no rule rebuilds a {kind}")


class RunConfigError(ValueError):
    """A run folder's ``config.yml`` that :func:`read_run_config` cannot read."""


def read_run_config(path: str | pathlib.Path) -> dict[str, Any]:
    """A run folder's ``config.yml`` (rl-zoo3 writes it as a ``!!python/object/apply:collections.OrderedDict``),
    read with YAML's safe loader: the OrderedDict tag becomes a dict and the ``!!python/tuple`` tag (PyYAML's
    dump of a tuple, e.g. ``--env-kwargs patrol_zone:(50,50,350,550)``) a tuple; any other Python tag is
    refused with a :class:`RunConfigError` (PyYAML's unsafe loader would build whatever object a tag names)."""
    import yaml

    class RunConfigLoader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        pairs = loader.construct_sequence(node.value[0], deep=True) if node.value else []
        return {key: value for key, value in pairs}

    def plain_tuple(loader: yaml.SafeLoader, node: yaml.Node) -> tuple:
        return tuple(loader.construct_sequence(node, deep=True))

    RunConfigLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    RunConfigLoader.add_constructor("tag:yaml.org,2002:python/tuple", plain_tuple)
    try:
        data = yaml.load(pathlib.Path(path).read_text(), Loader=RunConfigLoader)
    except yaml.YAMLError as error:
        problem = message_line(error)
        raise RunConfigError(f"{path} is not a readable run config ({problem}); a run folder's config.yml "
                             "holds rl-zoo3's hyperparameters and env_kwargs") from None
    if data is not None and not isinstance(data, dict):
        raise RunConfigError(f"{path} is not a readable run config: not a mapping of hyperparameters")
    return dict(data or {})


def saved_observation_kwargs(path: str | pathlib.Path) -> dict[str, Any]:
    """The env options that shaped the observations of the model saved at ``path`` (``scan_memory``), to
    build an env it can act in; {} for a file saved before they were recorded (the paper's observation)."""
    return ModelFile(path).observation_kwargs


def check_observation_shape(path, saved_shape, observation_kwargs: dict[str, Any] | None, env_shape,
                            env_observation_kwargs: dict[str, Any] | None = None) -> None:
    """A ``ValueError`` where a model's observations (``saved_shape``, trained with ``observation_kwargs``)
    do not match the env's: another shape, or (where both are known) another ``scan_memory`` decay or
    ``n_sectors``, which can have the same shape. One line naming the options that decide it."""
    from envs.config import complete_observation_kwargs, observation_defaults

    observation_kwargs = complete_observation_kwargs(observation_kwargs)
    trained = observation_kwargs or observation_defaults()
    if tuple(saved_shape) != tuple(env_shape):
        raise ValueError(f"{path} holds a model for observations of shape {tuple(saved_shape)} (trained with "
                         f"{trained}); the env's observations have shape {tuple(env_shape)}: make the env with "
                         "the model's scan_memory, n_sectors and n_sources")
    if observation_kwargs and env_observation_kwargs is not None and observation_kwargs != env_observation_kwargs:
        raise ValueError(f"{path} holds a model trained with {observation_kwargs}; the env has "
                         f"{env_observation_kwargs}: make the env with the model's scan_memory, n_sectors and "
                         "n_sources")


class ModelFilesMixin:
    """``save``, ``load``, ``set_env`` and ``export_uav_policies`` of every algorithm (a base of MultiAgentMixin)."""

    n_uavs: int
    observation_kwargs: dict[str, Any] | None

    def _excluded_save_params(self) -> list[str]:
        # "learn": an instance attribute only where a caller wraps the method while it runs (sb3_murppo.zoo's
        # manager does, and a checkpoint is saved from inside it); it is never the model's state
        return [*super()._excluded_save_params(), "_team_stats", "critic_lr_schedule", "learn"]

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, exclude=None, include=None) -> None:
        """SB3's ``save``, atomic for a path: written to a temporary file in the same folder, then moved
        over the target with ``os.replace``, so a failed save (a full disk) leaves the old file whole."""
        if not isinstance(path, (str, pathlib.Path)):
            return super().save(path, exclude=exclude, include=include)
        target = pathlib.Path(path)
        if target.suffix == "":
            target = target.with_suffix(".zip")  # SB3's own rule
        atomic_write(target, lambda partial: super(ModelFilesMixin, self).save(partial, exclude=exclude,
                                                                               include=include))

    def export_uav_policies(self, folder: str | pathlib.Path, env_kwargs: dict[str, Any] | None = None
                            ) -> list[pathlib.Path]:
        """One TorchScript file per UAV, ``obs (9,) → (move, scan)`` (17 floats with the scan memory), plus
        ``manifest.json``. ``env_kwargs``, the options of the env the files were checked on (``enjoy.py
        --export`` gives its replay's), go into the manifest, so that the folder's replay builds that env."""
        from sb3_murppo.common.model_files.export import export_uav_policies

        trained_on = {"training_scenario": self.training_scenario} if self.training_scenario else {}
        checked_on = {"env_kwargs": dict(env_kwargs)} if env_kwargs is not None else {}
        return export_uav_policies(self.policy, folder, self.n_uavs, observation_kwargs=self.observation_kwargs,
                                   metadata={"algorithm": type(self).__name__, **trained_on, **checked_on})

    def set_env(self, env, force_reset: bool = True) -> None:
        if getattr(env, "n_uavs", self.n_uavs) != self.n_uavs:
            raise ValueError(f"this {type(self).__name__} model is for a team of n_uavs={self.n_uavs} UAVs; "
                             f"the env has n_uavs={env.n_uavs}")
        super().set_env(env, force_reset=force_reset)

    @classmethod
    def load(cls, path: str | pathlib.Path | io.BufferedIOBase, env: VecEnv | None = None, trust: bool = False,
             **kwargs: Any):
        """SB3's ``load``, without unpickling anything unless ``trust`` (see the module docstring), and with
        clear errors for a missing, corrupt or unsafe file and a team/observation mismatch.

        :param trust: let SB3 unpickle the values this module cannot rebuild (files of other libraries,
            custom classes). Unpickling runs the code a file names: only for files you trust.
        """
        model_file = ModelFile(path, f"{cls.__name__} model file")
        if not isinstance(path, io.IOBase):
            path = model_file.path
        team_size = model_file.team_size
        if team_size is None:
            raise ValueError(f"{path} is not a {cls.__name__} model file of this plugin (no n_uavs saved)")
        saved_algorithm = model_file.algorithm
        if saved_algorithm is not None and saved_algorithm != cls.__name__.lower():
            raise ValueError(f"{path} holds a {saved_algorithm.upper()} model; load it with "
                             f"{saved_algorithm.upper()}.load, not {cls.__name__}.load")
        expected = cls.policy_aliases.get("MlpPolicy")
        saved_module = model_file.class_module("policy_class")
        if expected is not None and saved_module is not None and saved_module != expected.__module__ and (
                saved_module.startswith("sb3_murppo.")):
            saved = saved_algorithm or saved_module
            raise ValueError(f"{path} holds a {saved} model (a policy of {saved_module}); {cls.__name__}.load "
                             f"reads {expected.__name__} models: load it with the algorithm that saved it")
        if env is not None:
            env_agents = getattr(env, "n_uavs", team_size)
            if env_agents != team_size:
                raise ValueError(f"{path} holds a model for a team of n_uavs={team_size} UAVs; "
                                 f"the env has n_uavs={env_agents}")
            config = getattr(env, "config", None)
            check_observation_shape(path, model_file.observation_shape, model_file.observation_kwargs or None,
                                    env.observation_space.shape,
                                    None if config is None else config.observation_kwargs())
        for counter in ("num_timesteps", "_n_updates", "_episode_num"):
            value = model_file.plain(counter, 0)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{path}: {counter}={value!r} is invalid: a count >= 0 (the file was edited or "
                                 "damaged)")
        custom_objects = dict(kwargs.pop("custom_objects", None) or {})
        rebuilt = model_file.class_objects(cls) if trust else model_file.safe_objects(cls)
        custom_objects = {**rebuilt, **custom_objects}
        if "recurrent_actor" in (model_file.raw.get("policy_kwargs") or {}):
            custom_objects = _recurrent_policy_class(custom_objects, model_file, cls)
        if "n_uavs" not in model_file.raw:  # saved before the team size had one name: n_agents, also in policy_kwargs
            policy_kwargs = custom_objects.get("policy_kwargs") or _policy_kwargs_of(model_file)
            policy_kwargs = {("n_uavs" if k == "n_agents" else k): v for k, v in policy_kwargs.items()}
            kwargs = {**kwargs, "n_uavs": team_size}
            custom_objects["policy_kwargs"] = policy_kwargs
        try:
            model = super().load(path, env=env, custom_objects=custom_objects, **kwargs)
            model.observation_kwargs = model_file.observation_kwargs or None  # every field, defaults filled in
            return model
        except (zipfile.BadZipFile, EOFError, RuntimeError, KeyError) as error:
            raise ValueError(f"{path} is not a readable {cls.__name__} model file (corrupt): "
                             f"{type(error).__name__}: {error}") from error
        except Exception as error:  # torch's refusal of pickled weights, for one
            if "weights_only" in str(error) or "Unpickler" in type(error).__name__:
                raise UnsafeModelFile(f"{path}: its weights hold more than tensors (a pickled object, which "
                                      f"torch.load(weights_only=True) refuses)") from None
            raise


def _recurrent_policy_class(custom_objects: dict[str, Any], model_file: ModelFile, cls: type) -> dict[str, Any]:
    """Files of sb3-murppo <= 0.1.0 chose the recurrent actor with ``policy_kwargs`` ``recurrent_actor=True``;
    it is now its own policy class, the algorithm's ``"MlpGruPolicy"``, which takes no such argument."""
    policy_kwargs = dict(custom_objects.get("policy_kwargs") or _policy_kwargs_of(model_file))
    recurrent = policy_kwargs.pop("recurrent_actor")
    if recurrent:
        if "MlpGruPolicy" not in cls.policy_aliases:
            raise ValueError(f"{model_file.path} holds a recurrent actor, which {cls.__name__} has no policy for")
        custom_objects = {**custom_objects, "policy_class": cls.policy_aliases["MlpGruPolicy"]}
    else:
        policy_kwargs.pop("memory_size", None)
    return {**custom_objects, "policy_kwargs": policy_kwargs}


def _policy_kwargs_of(model_file: ModelFile) -> dict[str, Any]:
    """The policy_kwargs as SB3 reads them: plain JSON as it is, a pickled value unpickled (reached only when
    loading with ``trust``: otherwise :meth:`ModelFile.safe_objects` rebuilt it)."""
    from stable_baselines3.common.save_util import json_to_data

    return dict(json_to_data(json.dumps({"policy_kwargs": model_file.raw["policy_kwargs"]}))["policy_kwargs"])
