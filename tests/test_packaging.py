"""The package installed from its wheel, away from the source tree, finds its configs and trains."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_ships_configs_and_trains_outside_the_source_tree(tmp_path):
    # pip builds in the tree it is given (build/, *.egg-info): build a copy, so the checkout stays clean
    source = tmp_path / "source"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "venv", "build", "dist", "logs", "docs", "*.egg-info", "__pycache__", ".*_cache"))
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist),
                    str(source)], check=True, cwd=tmp_path)
    wheel = next(dist.glob("sb3_murppo-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for algo in ("murppo", "ippo", "mappo", "maa2c"):
        assert f"sb3_murppo/hyperparams/{algo}.yml" in names
    assert "sb3_murppo/hyperparams/learned/murppo.yml" in names
    assert "sb3_murppo/hyperparams/archive/murppo-executed.yml" in names
    # A fresh virtual environment: the wheel installed into it, the heavy dependencies (torch, SB3, ...)
    # borrowed from this interpreter's site-packages through a .pth line (a .pth file inside a path
    # added that way is not run, so this environment's editable install of the source tree stays out).
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    ask = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    site = Path(subprocess.check_output([str(python), "-c", ask], text=True).strip())
    (site / "borrowed.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # --ignore-installed: pip must not uninstall this environment's own (editable) copy first
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--ignore-installed",
                    "--prefix", str(venv),
                    str(wheel)], check=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = subprocess.check_output([str(python), "-c", "import sb3_murppo, envs; print(sb3_murppo.__file__)"],
                                    text=True, cwd=work, env=env).strip()
    assert where.startswith(str(venv)), where
    script = venv / "bin" / "sb3-murppo"
    assert script.is_file()
    result = subprocess.run([str(python), str(script), "train", "--algo", "murppo", "-n", "1200", "--eval-freq", "-1",
                             "--seed", "0", "-f", str(work / "logs"), "--env-kwargs", "max_steps:20", "--verbose", "0"],
                            cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert (work / "logs" / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip").is_file()
    config = (work / "logs" / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0" / "config.yml").read_text()
    assert "critic_learning_rate" in config  # the shipped hyperparams/murppo.yml was read


CONFIGS = sorted(path for folder in ("", "learned/", "archive/") for path in ROOT.glob(f"hyperparams/{folder}*.yml"))


@pytest.mark.parametrize("path", CONFIGS, ids=[str(p.relative_to(ROOT / "hyperparams")) for p in CONFIGS])
def test_every_shipped_config_builds_its_algorithm(path):
    """Each YAML names only its algorithm's constructor arguments and valid env fields, and the model builds."""
    import yaml
    from torch import nn

    import envs
    from sb3_murppo import ALGOS
    from sb3_murppo.zoo import constructor_arguments

    algo = path.stem.split("-")[0]
    with open(path) as f:
        params = dict(yaml.safe_load(f)["RadiationSearch-v0"])
    env_kwargs = params.pop("env_kwargs", {})
    params.pop("n_timesteps"), params.pop("n_envs")
    assert set(params) <= constructor_arguments(ALGOS[algo]) - {"self", "env"}
    params["policy_kwargs"] = eval(params.get("policy_kwargs", "dict()"), {"nn": nn, "dict": dict})
    params.pop("warm_start", None)  # cloning runs hundreds of sweep episodes: tested in test_murppo
    config = envs.make_config(**env_kwargs)
    model = ALGOS[algo](env=envs.make_vec_env(n_envs=1, seed=0, **{**env_kwargs, "max_steps": 20}), seed=0,
                        **params)
    assert model.n_uavs == config.n_uavs


def test_the_archive_holds_the_superseded_runs_and_learned_only_the_current_ones():
    from sb3_murppo.scripts.compare import learned_runs
    from sb3_murppo.zoo import algorithm_hyperparams

    assert set(learned_runs()) == {"murppo-learned", "murppo-bearing", "ippo-learned", "mappo-learned", "maa2c-learned"}
    archived = learned_runs(archived=True)
    assert archived == {name: ("murppo", f"archive/{name}")
                        for name in ("murppo-executed", "murppo-scratch", "murppo-warm")}
    # murppo-executed is the paper's setting with the actor loss before docs/model.md §9.4, nothing else
    executed = algorithm_hyperparams(archived["murppo-executed"][1])
    assert executed.pop("actor_samples") == "executed"
    assert executed == algorithm_hyperparams("murppo")
