from sb3_murppo.murppo.murppo import MURPPO
from sb3_murppo.murppo.policies import DualBranchPolicy, MlpGruPolicy, MlpPolicy, RecurrentDualBranchPolicy

__all__ = ["MURPPO", "DualBranchPolicy", "MlpGruPolicy", "MlpPolicy", "RecurrentDualBranchPolicy"]
