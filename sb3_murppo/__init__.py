"""sb3-murppo: MURPPO (Chen et al., Drones 2025, 9(3), 216) and its baselines as a Stable-Baselines3 plugin."""

from sb3_murppo.ippo import IPPO
from sb3_murppo.maa2c import MAA2C
from sb3_murppo.mappo import MAPPO
from sb3_murppo.murppo import MURPPO, DualBranchPolicy, RecurrentDualBranchPolicy

__version__ = "0.1.0"

ALGOS = {"murppo": MURPPO, "ippo": IPPO, "mappo": MAPPO, "maa2c": MAA2C}

__all__ = ["ALGOS", "IPPO", "MAA2C", "MAPPO", "MURPPO", "DualBranchPolicy", "RecurrentDualBranchPolicy", "__version__"]
