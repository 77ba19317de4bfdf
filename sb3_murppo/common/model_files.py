"""Saving, loading and exporting the plugin's models: atomic saves, load checks with clear errors.

A model file is SB3's zip plus the team size ``n_uavs`` and the algorithm's name; :meth:`load` refuses,
in one line, a missing or corrupt file, another algorithm's model, and a team or observation mismatch
with the given env. Files saved before the team size had one name (``n_agents``) still load.
"""

from __future__ import annotations

import io
import pathlib
import zipfile
from typing import Any

from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import VecEnv

from sb3_murppo.common.files import atomic_write


def saved_team_size(data: dict[str, Any] | None) -> int | None:
    """The team size stored in a model file's data (``n_uavs``; ``n_agents`` in files of sb3-murppo <= 0.1.0)."""
    if not data:
        return None
    value = data.get("n_uavs", data.get("n_agents"))
    return None if value is None else int(value)


def saved_observation_kwargs(path: str | pathlib.Path) -> dict[str, Any]:
    """The env options that shaped the observations of the model saved at ``path`` (``scan_memory``), to
    build an env it can act in; {} for a file saved before they were recorded (the paper's observation)."""
    data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
    return dict((data or {}).get("observation_kwargs") or {})


def check_observation_shape(path, saved_shape, observation_kwargs: dict[str, Any] | None, env_shape,
                            env_observation_kwargs: dict[str, Any] | None = None) -> None:
    """A ``ValueError`` where a model's observations (``saved_shape``, trained with ``observation_kwargs``)
    do not match the env's: another shape, or (where both are known) another ``scan_memory`` decay, which
    has the same shape but other traces. One line naming the option that decides it."""
    trained = observation_kwargs or {"scan_memory": 0.0}
    if tuple(saved_shape) != tuple(env_shape):
        raise ValueError(f"{path} holds a model for observations of shape {tuple(saved_shape)} (trained with "
                         f"{trained}); the env's observations have shape {tuple(env_shape)}: make the env with "
                         "the model's scan_memory")
    if observation_kwargs and env_observation_kwargs is not None and observation_kwargs != env_observation_kwargs:
        raise ValueError(f"{path} holds a model trained with {observation_kwargs}; the env has "
                         f"{env_observation_kwargs}: make the env with the model's scan_memory")


class TeamModelFilesMixin:
    """``save``, ``load``, ``set_env`` and ``export_uav_policies`` of every algorithm (a base of MultiAgentMixin)."""

    n_uavs: int
    observation_kwargs: dict[str, Any] | None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_team_stats", "critic_lr_schedule"]

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, exclude=None, include=None) -> None:
        """SB3's ``save``, atomic for a path: written to a temporary file in the same folder, then moved
        over the target with ``os.replace``, so a failed save (a full disk) leaves the old file whole."""
        if not isinstance(path, (str, pathlib.Path)):
            return super().save(path, exclude=exclude, include=include)
        target = pathlib.Path(path)
        if target.suffix == "":
            target = target.with_suffix(".zip")  # SB3's own rule
        atomic_write(target, lambda partial: super(TeamModelFilesMixin, self).save(partial, exclude=exclude,
                                                                               include=include))

    def export_uav_policies(self, folder: str | pathlib.Path) -> list[pathlib.Path]:
        """One TorchScript file per UAV, ``obs (9,) → (move, scan)`` (17 floats with the scan memory), plus
        ``manifest.json``."""
        from sb3_murppo.common.export import export_uav_policies

        return export_uav_policies(self.policy, folder, self.n_uavs, observation_kwargs=self.observation_kwargs,
                                   metadata={"algorithm": type(self).__name__})

    def set_env(self, env, force_reset: bool = True) -> None:
        if getattr(env, "n_uavs", self.n_uavs) != self.n_uavs:
            raise ValueError(f"this {type(self).__name__} model is for a team of n_uavs={self.n_uavs} UAVs; "
                             f"the env has n_uavs={env.n_uavs}")
        super().set_env(env, force_reset=force_reset)

    @classmethod
    def load(cls, path: str | pathlib.Path | io.BufferedIOBase, env: VecEnv | None = None, **kwargs: Any):
        """SB3's ``load`` with clear errors for a missing or corrupt file and a team/observation mismatch."""
        if isinstance(path, (str, pathlib.Path)):
            candidate = pathlib.Path(path)
            if not candidate.exists() and candidate.with_suffix(".zip").exists():
                candidate = candidate.with_suffix(".zip")
            if not candidate.exists():
                raise FileNotFoundError(f"no {cls.__name__} model file at {path}")
            path = candidate
        try:
            data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
        except (ValueError, zipfile.BadZipFile, EOFError, KeyError, RuntimeError) as error:
            raise ValueError(f"{path} is not a readable {cls.__name__} model file (corrupt or not an SB3 "
                             f"zip): {error}") from error
        team_size = saved_team_size(data)
        if team_size is None:
            raise ValueError(f"{path} is not a {cls.__name__} model file of this plugin (no n_uavs saved)")
        saved_algorithm = data.get("algorithm")
        if saved_algorithm is not None and saved_algorithm != cls.__name__.lower():
            raise ValueError(f"{path} holds a {saved_algorithm.upper()} model; load it with "
                             f"{saved_algorithm.upper()}.load, not {cls.__name__}.load")
        saved_policy = data.get("policy_class")
        expected = cls.policy_aliases.get("MlpPolicy")
        if isinstance(saved_policy, type) and expected is not None and not issubclass(saved_policy, expected):
            saved = data.get("algorithm", saved_policy.__name__)
            raise ValueError(f"{path} holds a {saved} model ({saved_policy.__name__}); {cls.__name__}.load reads "
                             f"{expected.__name__} models: load it with the algorithm that saved it")
        if env is not None:
            env_agents = getattr(env, "n_uavs", team_size)
            if env_agents != team_size:
                raise ValueError(f"{path} holds a model for a team of n_uavs={team_size} UAVs; "
                                 f"the env has n_uavs={env_agents}")
            config = getattr(env, "config", None)
            check_observation_shape(path, data["observation_space"].shape, data.get("observation_kwargs"),
                                    env.observation_space.shape,
                                    None if config is None else config.observation_kwargs())
        if isinstance(path, io.BufferedIOBase):
            path.seek(0)
        if "n_uavs" not in data:  # saved before the team size had one name: n_agents, also in policy_kwargs
            policy_kwargs = {("n_uavs" if k == "n_agents" else k): v for k, v in data["policy_kwargs"].items()}
            kwargs = {**kwargs, "n_uavs": team_size,
                      "custom_objects": {**kwargs.get("custom_objects", {}), "policy_kwargs": policy_kwargs}}
        try:
            return super().load(path, env=env, **kwargs)
        except (zipfile.BadZipFile, EOFError, RuntimeError) as error:
            raise ValueError(f"{path} is not a readable {cls.__name__} model file (corrupt): {error}") from error
