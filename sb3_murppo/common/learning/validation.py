"""Argument checks and conversions shared by the algorithms' constructors (one place for each rule).

Each raises a one-line ``ValueError`` naming the argument and what is allowed, before any work starts.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import FloatSchedule
from stable_baselines3.common.vec_env import VecEnv

from envs.arrays import CPU_TAKES_NO_INDEX, cpu_with_index
from envs.contract import POSITIVE_INT_ALLOWED, check_positive_int, check_team_size, is_positive_int  # noqa: F401 (check_positive_int: re-exported)
from sb3_murppo.common.networks.policy_parts import refuse_misplaced_arguments


def as_schedule(value: float | Schedule, name: str) -> Schedule:
    """A number >= 0 or a callable of the remaining progress, as an SB3 schedule.

    rl-zoo3 style strings (``lin_<x>``) are read where YAML is read, by the rl-zoo integration
    (:meth:`sb3_murppo.zoo.TeamExperimentManager._preprocess_schedules`), not by the algorithms.
    """
    if callable(value):
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
        raise ValueError(f"{name}={value!r} is invalid: a number >= 0 or a schedule (a callable of the remaining "
                         "progress, e.g. stable_baselines3.common.utils.LinearSchedule; 'lin_<x>' strings are "
                         "for rl-zoo3 YAML files)")
    return FloatSchedule(float(value))


_RANGES: dict[str, tuple[float, float, bool, str]] = {
    # name: (low, high, low included, what is allowed); high is always included
    "learning_rate": (0.0, 1.0, True, "a learning rate in [0, 1], or a schedule of one"),
    "critic_learning_rate": (0.0, 1.0, True, "a learning rate in [0, 1], None (the actor's), or a schedule of one"),
    "gamma": (0.0, 1.0, True, "a discount in [0, 1]"),
    "gae_lambda": (0.0, 1.0, True, "in [0, 1] (0 = the paper's TD(0))"),
    "ent_coef": (0.0, math.inf, True, "a finite coefficient >= 0"),
    "vf_coef": (0.0, math.inf, True, "a finite coefficient >= 0"),
    "max_grad_norm": (0.0, math.inf, False, "a finite gradient norm > 0"),
    "clip_range": (0.0, 1.0, False, "a clip range in (0, 1], or a schedule of one"),
    "clip_range_vf": (0.0, math.inf, False, "None (no value clipping, the paper's), a finite clip range > 0 of the "
                      "value, or a schedule of one"),
    "exploration_initial_eps": (0.0, 1.0, True, "a probability in [0, 1]"),
    "exploration_final_eps": (0.0, 1.0, True, "a probability in [0, 1]"),
    "exploration_decay": (0.0, 1.0, False, "a factor in (0, 1]"),
    "rms_prop_eps": (0.0, math.inf, False, "a finite epsilon > 0 (RMSprop's)"),
}
_NONE_ALLOWED = ("critic_learning_rate", "clip_range_vf")
"""The hyperparameters whose ``None`` means a default (the actor's rate; no value clipping)."""
_SCHEDULES = ("learning_rate", "critic_learning_rate", "clip_range", "clip_range_vf")
"""The hyperparameters that may be schedules, and so rl-zoo3's ``lin_<x>`` strings (read by :func:`as_schedule`
or the rl-zoo integration); every other one must be a number."""


def check_hyperparameters(**values: Any) -> None:
    """Every named hyperparameter a finite number in its range (``_RANGES``); a schedule is checked at the
    start and the end of training (progress 1 and 0), where it may reach the range's low end. ``None``
    passes where it means a default (``_NONE_ALLOWED``); a string of a schedule (``_SCHEDULES``) is left to
    :func:`as_schedule`, which names it, and any other string is refused here."""
    for name, value in values.items():
        low, high, low_included, allowed = _RANGES[name]
        if value is None and name in _NONE_ALLOWED:
            continue
        if isinstance(value, str) and name in _SCHEDULES:
            as_schedule(value, name)  # refuses it by name: rl-zoo3's strings are read where YAML is read
        try:  # (value, whether the range's low end is allowed): a schedule may end on it (rl-zoo3's lin_<x>
            # decays to 0 at progress 0, which the last update never reaches)
            samples = [(value(1.0), low_included), (value(0.0), True)] if callable(value) else [(value, low_included)]
        except Exception as error:  # a schedule that cannot be evaluated
            raise ValueError(f"{name}={value!r} is invalid: {allowed} (calling it failed: {error})") from None
        for sample, low_allowed in samples:
            number = isinstance(sample, (int, float, np.integer, np.floating)) and not isinstance(sample, bool)
            if not (number and math.isfinite(sample) and (low <= sample if low_allowed else low < sample)
                    and sample <= high):
                raise ValueError(f"{name}={value!r} is invalid: {allowed}")


def check_flags(**flags: Any) -> None:
    """Each named switch True or False (numpy's bool too): a string, a number or None would be taken by its
    truth value without a word."""
    for name, value in flags.items():
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name}={value!r} is invalid: True or False")


def check_batch_size(batch_size: Any, normalize_advantage: bool, unit: str) -> None:
    """A minibatch of ``batch_size`` ``unit``: an integer >= 1, >= 2 with ``normalize_advantage`` (SB3's PPO
    normalizes a minibatch's advantages by their spread, and asserts it)."""
    smallest = 2 if normalize_advantage else 1
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < smallest:
        raise ValueError(f"batch_size={batch_size!r} is invalid: an integer >= {smallest} ({unit}"
                         + (", with normalize_advantage=True)" if normalize_advantage else ")"))


def check_sb3_arguments(policy_kwargs: Any, stats_window_size: Any) -> None:
    """The constructor arguments SB3's algorithms take without a check: ``policy_kwargs`` None or a dict, and
    ``stats_window_size`` an integer >= 1 (0 would keep no episode, None every one)."""
    if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
        raise ValueError(f"policy_kwargs={policy_kwargs!r} is invalid: None or a dict of the policy's arguments")
    check_positive_int(stats_window_size, "stats_window_size")


POLICY_ARGUMENTS_SET_BY_THE_ALGORITHM = ("observation_space", "action_space", "lr_schedule", "use_sde")
"""The policy constructor's arguments that SB3's algorithms pass themselves (a ``policy_kwargs`` key of one of
them would be a second value for it)."""


_KNOWN_PACKAGES = ("sb3_murppo.", "stable_baselines3.")
"""The packages whose constructors hand their ``**kwargs`` on untouched (a user's class may take some out)."""


def policy_arguments(policy_class: type) -> set[str] | None:
    """The keyword arguments ``policy_class``'s constructor takes: its own and those its ``**kwargs`` hand on
    along the class's bases, up to the first constructor without ``**kwargs`` (SB3's ``ActorCriticPolicy``).
    None where that cannot be told: a class of another package takes ``**kwargs`` (it may read keys out of
    them, which no signature shows), or every constructor hands on any keyword."""
    names: set[str] = set()
    for cls in policy_class.__mro__:
        init = cls.__dict__.get("__init__")
        if init is None:
            continue
        parameters = inspect.signature(init).parameters.values()
        names |= {parameter.name for parameter in parameters if parameter.name != "self" and parameter.kind in (
            inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)}
        if not any(parameter.kind is inspect.Parameter.VAR_KEYWORD for parameter in parameters):
            return names
        if not cls.__module__.startswith(_KNOWN_PACKAGES):
            return None
    return None


def check_policy_arguments(policy_class: type, policy_kwargs: dict[str, Any]) -> None:
    """Every key of ``policy_kwargs`` an argument ``policy_class`` takes (:func:`policy_arguments`) and not one
    the algorithm passes itself: the policy's own ``TypeError`` comes as the model is built, after the run
    folder and the envs are made, and names neither ``policy_kwargs`` nor what is allowed."""
    taken = policy_arguments(policy_class)
    name = getattr(policy_class, "__name__", repr(policy_class))
    refuse_misplaced_arguments(policy_class, policy_kwargs)  # the policy's own pointer to where they belong
    for key in policy_kwargs:
        if key in POLICY_ARGUMENTS_SET_BY_THE_ALGORITHM:
            raise ValueError(f"policy_kwargs {key}={policy_kwargs[key]!r} is invalid: the algorithm sets {key} itself; "
                             "leave it out of policy_kwargs")
        if taken is not None and key not in taken:
            allowed = sorted(taken - set(POLICY_ARGUMENTS_SET_BY_THE_ALGORITHM))
            raise ValueError(f"policy_kwargs {key}={policy_kwargs[key]!r} is invalid: {name} takes no argument "
                             f"{key!r}; allowed are {allowed}")


def thread_count_error(num_threads: Any) -> str | None:
    """The one-line error of a command line's ``--num-threads`` (torch threads per process), or None."""
    if not is_positive_int(num_threads):
        return f"--num-threads {num_threads}: {POSITIVE_INT_ALLOWED}"
    return None


def torch_device_error(device: str, flag: str = "--device") -> str | None:
    """The one-line error of a command line's torch device for the networks (``auto`` or a name torch reads),
    or None."""
    if device == "auto":
        return None
    import torch as th

    allowed = "allowed are auto, cpu, cuda, cuda:<index>"
    try:
        resolved = th.device(device)
    except (RuntimeError, ValueError):
        return f"{flag} {device}: {allowed}"
    if cpu_with_index(resolved):
        return f"{flag} {device}: {allowed} ({CPU_TAKES_NO_INDEX})"
    return None


def infer_n_uavs(env: VecEnv | None, n_uavs: int | None) -> int | None:
    """m from the argument or the env's ``n_uavs`` attribute (``envs.make_vec_env`` sets it)."""
    found = getattr(env, "n_uavs", None) if env is not None else None
    if n_uavs is not None and found is not None and n_uavs != found:
        raise ValueError(f"n_uavs={n_uavs} does not match the env's team of n_uavs={found} UAVs")
    m = n_uavs if n_uavs is not None else found
    if env is not None and m is None:
        raise ValueError("cannot tell the team size: pass n_uavs= or use a per-agent vec env from "
                         "envs.make_vec_env (it has an n_uavs attribute)")
    if m is None:
        return None
    m = check_team_size(m)
    if env is not None and env.num_envs % m:
        raise ValueError(f"the env has {env.num_envs} slots, not whole copies of a team of n_uavs={m}: "
                         "slots must be ordered copy * m + agent")
    return m


def missing_cuda_warning(device: str, flag: str = "--device") -> str | None:
    """A command line's warning for a CUDA ``device`` on a machine without a CUDA GPU, where the run goes on on
    the CPU (SB3's ``get_device`` falls back to it without a word), or None."""
    import torch as th

    if device.startswith("cuda") and not th.cuda.is_available():
        return f"{flag} {device}: no CUDA GPU is available; running on the CPU"
    return None
