"""The radiation-search environment (docs/model.md §1-8): ParallelEnv, SB3 vector views, reference policies."""

from envs.config import SCENARIOS, RadiationSearchConfig, make_config
from envs.contract import OBS_NAMES
from envs.radiation_search import RadiationSearchEnv, env, parallel_env, raw_env
from envs.vec_env import RadiationSearchVecEnv, make_vec_env

ENV_ID = "RadiationSearch-v0"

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
