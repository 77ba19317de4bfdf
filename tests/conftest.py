"""Helpers shared by the test modules: the tiny radiation-search config and the identity-env scorer."""

from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
from pathlib import Path

# hypothesis keeps its example database and a cache of source constants in ./.hypothesis by default: the
# tests write only into temporary folders
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY", tempfile.mkdtemp(prefix="sb3-murppo-hypothesis-"))

import numpy as np
import torch as th
from hypothesis import settings

# Hypothesis profiles for the tests that take their example count from the profile (the others set their own):
# "default" for every run, "audit" for a longer search of the same properties
# (``python -m pytest tests/test_env_properties.py --hypothesis-profile audit``, docs/development.md).
settings.register_profile("default", max_examples=5, deadline=None, database=None)
settings.register_profile("audit", max_examples=120, deadline=None, database=None)
settings.load_profile("default")

# One torch thread, as every command of the package runs by default (--num-threads 1): torch's intra-op
# threads split a batched product by its batch, so the bit-for-bit tests (a UAV's update whatever the team
# size, a stacked seed and its lone run) hold with one thread; without this line they would hold only after
# an earlier test in the same process had set it.
th.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent

# A short, obstacle-free episode: fast enough for smoke tests of every algorithm.
TINY_ENV = {"scenario": "easy", "max_steps": 20, "track_sensing_table": False}


def evaluate_identity(model, env, steps: int = 30) -> float:
    """Fraction of greedy actions equal to the identity env's targets over ``steps`` vec-env steps."""
    obs = env.reset()
    correct = []
    for _ in range(steps):
        actions, _ = model.predict(obs, deterministic=True)
        target = env.unwrapped.targets(obs)
        correct.append(np.mean(actions == target))
        obs, _, _, _ = env.step(actions)
    return float(np.mean(correct))


def load_script(name: str):
    """A command line as a module (its ``main`` reads ``sys.argv`` or takes ``argv``): a subcommand or an
    experiment of the package, or else a script of ``benchmarks/`` (no package: loaded from its file)."""
    for package in ("sb3_murppo.scripts", "sb3_murppo.experiments"):
        if importlib.util.find_spec(f"{package}.{name}") is not None:
            return importlib.import_module(f"{package}.{name}")
    spec = importlib.util.spec_from_file_location(f"script_{name}", ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
