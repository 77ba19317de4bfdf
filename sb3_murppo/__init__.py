"""sb3-murppo: MURPPO (Chen et al., Drones 2025, 9(3), 216) and its baselines as a Stable-Baselines3 plugin."""

from sb3_murppo.murppo import MURPPO, DualBranchPolicy

__version__ = "0.1.0"

__all__ = ["MURPPO", "DualBranchPolicy", "__version__"]
