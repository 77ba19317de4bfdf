"""The radiation-search environment (docs/model.md §1-8): ParallelEnv, SB3 vector views, reference policies."""

from envs.config import SCENARIOS, RadiationSearchConfig, make_config
from envs.contract import OBS_NAMES
from envs.radiation_search import RadiationSearchEnv, env, parallel_env, raw_env

ENV_ID = "RadiationSearch-v0"
_SB3_VIEW = ("BACKENDS", "BatchedVecEnv", "RadiationSearchVecEnv", "make_vec_env")


def __getattr__(name: str):
    """The SB3 vector view is imported on first use: the plain PettingZoo env needs neither SB3 nor SuperSuit."""
    if name in _SB3_VIEW:
        from envs import vec_env

        return getattr(vec_env, name)
    raise AttributeError(f"module 'envs' has no attribute {name!r}")

__all__ = [
    "ENV_ID",
    "OBS_NAMES",
    "SCENARIOS",
    "RadiationSearchConfig",
    "RadiationSearchEnv",
    "RadiationSearchVecEnv",
    "env",
    "make_config",
    "make_vec_env",
    "parallel_env",
    "raw_env",
]
