from sb3_murppo.common.centralized.policies import SharedActorCentralCriticPolicy
from sb3_murppo.mappo.mappo import MAPPO

MlpPolicy = SharedActorCentralCriticPolicy

__all__ = ["MAPPO", "MlpPolicy", "SharedActorCentralCriticPolicy"]
