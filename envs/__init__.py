"""The radiation-search environment (docs/model.md §1-8): ParallelEnv, SB3 vector views, reference policies."""

from envs.config import SCENARIOS, RadiationSearchConfig, make_config
from envs.contract import OBS_NAMES
from envs.radiation_search import RadiationSearchEnv, env, parallel_env, raw_env

ENV_ID = "RadiationSearch-v0"
BACKENDS = ("batched", "supersuit")
"""The vector env backends of :func:`make_vec_env`: the batched world (default) and the SuperSuit reference.
Named here rather than in the SB3 view, so that a command's parser lists them without importing SB3."""


def refuse_gym_make(**kwargs):
    """What ``gym.make("RadiationSearch-v0")`` runs: one clear error, the env being a multi-agent one."""
    raise ValueError(f"{ENV_ID} is a multi-agent PettingZoo env, not a single-agent gymnasium one: build it "
                     "with envs.parallel_env(...) (PettingZoo) or envs.make_vec_env(...) (the per-UAV SB3 view)")


def _register_gym_id() -> None:
    """The id is registered on import, so ``gym.make`` explains instead of answering ``NameNotFound``
    (rl-zoo3's env-id checks need it registered too)."""
    import gymnasium

    if ENV_ID not in gymnasium.envs.registry:
        gymnasium.register(ENV_ID, entry_point="envs:refuse_gym_make")


_register_gym_id()
_SB3_VIEW = ("BatchedVecEnv", "RadiationSearchVecEnv", "SlotVecMonitor", "StackedSeedsVecEnv",
             "make_vec_env")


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
    "SlotVecMonitor",
    "StackedSeedsVecEnv",
    "env",
    "make_config",
    "make_vec_env",
    "parallel_env",
    "raw_env",
]
