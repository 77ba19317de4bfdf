from sb3_murppo.common.centralized.policies import SharedActorCentralCriticPolicy
from sb3_murppo.maa2c.maa2c import MAA2C

MlpPolicy = SharedActorCentralCriticPolicy

__all__ = ["MAA2C", "MlpPolicy"]
