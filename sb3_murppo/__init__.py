"""sb3-murppo: MURPPO (Chen et al., Drones 2025, 9(3), 216) and its baselines as a Stable-Baselines3 plugin.

The algorithms are imported when first named (``from sb3_murppo import MURPPO``, PEP 562), not when a
submodule is: ``sb3-murppo --help`` and ``sb3-murppo plot`` then start without torch's 1.5 s import.
"""

from __future__ import annotations

import importlib
from typing import Any

import envs  # noqa: F401  (registers RadiationSearch-v0 with Gymnasium, whose make() explains the env's API)

__version__ = "0.1.0"

_EXPORTS = {
    "IPPO": "sb3_murppo.ippo",
    "MAA2C": "sb3_murppo.maa2c",
    "MAPPO": "sb3_murppo.mappo",
    "MURPPO": "sb3_murppo.murppo",
    "DualBranchPolicy": "sb3_murppo.murppo",
    "RecurrentDualBranchPolicy": "sb3_murppo.murppo",
}
"""Each public name and the subpackage that defines it."""

ALGO_NAMES = {"murppo": "MURPPO", "ippo": "IPPO", "mappo": "MAPPO", "maa2c": "MAA2C"}
"""rl-zoo3's ``--algo`` names and their classes' names (``ALGOS`` maps the names to the classes)."""

__all__ = ["ALGOS", *_EXPORTS, "__version__"]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name == "ALGOS":
        value = {algo: __getattr__(class_name) for algo, class_name in ALGO_NAMES.items()}
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # imported once: later lookups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
