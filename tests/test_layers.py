"""The layers import one way (docs/development.md, "Layers"):
envs (world) → envs/vec_env.py (SB3 view) → sb3_murppo/common → sb3_murppo/<algo> → sb3_murppo/evaluation →
sb3_murppo/zoo.py → sb3_murppo/scripts (the commands) → sb3_murppo/experiments and benchmarks. Checked on the
source, every import statement (also those inside functions)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ALGORITHM_PACKAGES = ("sb3_murppo.murppo", "sb3_murppo.ippo", "sb3_murppo.mappo", "sb3_murppo.maa2c")
SCRIPTS = ("sb3_murppo.scripts", "sb3_murppo.experiments", "benchmarks", "train", "enjoy")
ABOVE_ALGORITHMS = ("sb3_murppo.evaluation", "sb3_murppo.zoo", "sb3_murppo.zoo_arguments", "rl_zoo3", *SCRIPTS)


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def offending(paths, forbidden: tuple[str, ...]) -> dict[str, list[str]]:
    found = {}
    for path in paths:
        bad = sorted(name for name in imported_modules(path)
                     if any(name == f or name.startswith(f + ".") for f in forbidden))
        if bad:
            found[str(path.relative_to(ROOT))] = bad
    return found


def test_the_world_imports_no_rl_framework():
    world = [p for p in (ROOT / "envs").glob("*.py") if p.name not in ("vec_env.py", "__init__.py")]
    assert offending(world, ("stable_baselines3", "supersuit", "sb3_murppo", "rl_zoo3")) == {}
    # torch is an array library of the world's, through envs/arrays.py only
    assert offending([p for p in world if p.name != "arrays.py"], ("torch",)) == {}
    # the package's __init__ reaches the SB3 view lazily only
    assert offending([ROOT / "envs" / "__init__.py"], ("stable_baselines3", "supersuit", "torch")) == {}


def test_a_numpy_world_never_imports_torch():
    code = ("import sys, numpy as np, envs\n"
            "env = envs.parallel_env(scenario='hard', max_steps=5)\n"
            "env.reset(seed=0)\n"
            "env.step({a: np.array([1, 1]) for a in env.agents})\n"
            "assert 'torch' not in sys.modules, 'torch was imported'\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)


def test_common_parts_know_no_algorithm_and_no_rl_zoo():
    common = list((ROOT / "sb3_murppo" / "common").rglob("*.py"))
    assert offending(common, (*ALGORITHM_PACKAGES, *ABOVE_ALGORITHMS, "sb3_murppo.engines")) == {}


def test_algorithms_import_nothing_above_them():
    algorithms = [p for name in ALGORITHM_PACKAGES for p in (ROOT / name.replace(".", "/")).glob("*.py")]
    assert algorithms
    assert offending(algorithms, ABOVE_ALGORITHMS) == {}


@pytest.mark.parametrize("module", ["sb3_murppo/zoo.py", "sb3_murppo/zoo_arguments.py",
                                    "sb3_murppo/evaluation/protocol.py", "sb3_murppo/engines.py"])
def test_integration_layers_import_no_scripts(module):
    assert offending([ROOT / module], SCRIPTS) == {}


def test_commands_import_no_experiment_and_no_benchmark():
    commands = list((ROOT / "sb3_murppo" / "scripts").glob("*.py"))
    assert offending(commands, ("sb3_murppo.experiments", "benchmarks")) == {}


def test_no_script_edits_the_import_path():
    """benchmarks/ and the experiments import the installed package; none inserts a checkout into sys.path."""
    scripts = [*ROOT.glob("benchmarks/*.py"), *ROOT.glob("sb3_murppo/**/*.py"), ROOT / "train.py", ROOT / "enjoy.py"]
    assert [str(p.relative_to(ROOT)) for p in scripts if "sys.path.insert" in p.read_text()] == []


def test_import_envs_loads_no_rl_framework():
    code = ("import sys, envs; env = envs.RadiationSearchEnv(); env.reset(seed=0); "
            "print(sorted(m for m in ('stable_baselines3', 'supersuit', 'torch', 'sb3_murppo') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "[]"
