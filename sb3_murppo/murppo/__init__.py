from sb3_murppo.murppo.murppo import MURPPO
from sb3_murppo.murppo.policies import DualBranchPolicy, MlpPolicy

__all__ = ["MURPPO", "DualBranchPolicy", "MlpPolicy"]
