from sb3_murppo.ippo.ippo import IPPO
from sb3_murppo.murppo.policies import DualBranchPolicy, MlpPolicy

__all__ = ["IPPO", "DualBranchPolicy", "MlpPolicy"]
