"""Bad input gets one clear line naming the bad value, before any work starts, and changes no file.

Table-driven: every case is (where, input, text the message must contain). Command-line cases run
``train.py``'s and ``enjoy.py``'s ``main`` in-process (the same code as the scripts; an uncaught
exception would be a traceback and fails the test), a few also as real subprocesses; library
cases must raise ``ValueError`` (or ``TypeError``) with a one-line message. A folder holding a
saved run is checksummed before and after each case: nothing in it may change, and no run folder
may be added.
"""

from __future__ import annotations

import dataclasses
import hashlib
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO

import envs
from envs.world import World
from sb3_murppo import MAA2C, MAPPO, MURPPO
from sb3_murppo.scripts import enjoy, train
from tests.conftest import TINY_ENV

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    """logs/murppo/RadiationSearch-v0_1 with a model, plus a MAPPO file, a corrupt file and a plain file."""
    logs = tmp_path_factory.mktemp("bad_inputs") / "logs"
    assert train.main(["--algo", "murppo", "--scenario", "easy", "-n", "120", "--seed", "0", "-f", str(logs),
                       "--eval-freq", "-1", "--verbose", "0", "--env-kwargs", "max_steps:20"]) == 0
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    MAPPO("MlpPolicy", venv, n_steps=20, batch_size=20).save(logs / "mappo.zip")
    (logs / "corrupt.zip").write_bytes(b"not a zip at all")
    (logs / "plain.txt").write_text("a file, not a folder")
    MURPPO.load(model_path(logs)).export_uav_policies(logs / "exported")
    PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=16, batch_size=16).save(logs / "sb3_ppo.zip")  # SB3's own
    (logs / "five_uavs").mkdir()  # an earlier export of a team of 5: its files stay as they are
    for agent in range(5):
        (logs / "five_uavs" / f"uav_{agent}.pt").write_bytes(b"a file of another export")
    for name, text in BAD_YAML.items():
        (logs / f"{name}.yml").write_text(text)
    return logs


BAD_YAML = {  # -conf files that rl-zoo3 alone would answer with a traceback or take silently
    "bad_syntax": "default:\n  policy: [MlpPolicy\n",
    "empty": "",
    "top_list": "- policy\n- MlpPolicy\n",
    "other_env": "RadiationSearch-v1:\n  policy: MlpPolicy\n  n_timesteps: 600\n",
    "scalar_section": "default: 3\n",
    "cnn_policy": "default:\n  policy: CnnPolicy\n  n_timesteps: 600\n",
    "env_list": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  env_kwargs: [1, 2]\n",
    "no_policy": "default:\n  n_timesteps: 600\n",
    "no_steps": "default:\n  policy: MlpPolicy\n",
    "negative_steps": "default:\n  policy: MlpPolicy\n  n_timesteps: -5\n",
    "word_rate": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  learning_rate: fast\n",
    "huge_rate": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  learning_rate: 1000.0\n",
    "bad_schedule": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  learning_rate: lin_abc\n",
    "no_copies": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  n_envs: 0\n",
    "no_emitter": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  env_kwargs:\n    n_sources: 0\n",
    "zero_layer": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  policy_kwargs: \"dict(net_arch=[0])\"\n",
    "normalize": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  normalize: true\n",
    "frame_stack": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  frame_stack: 4\n",
    "env_wrapper": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  env_wrapper: gymnasium.wrappers.TimeLimit\n",
    "parallel_callback": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n"
                         "  callback: rl_zoo3.callbacks.ParallelTrainCallback\n",
    "callback_missing_argument": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n"
                                 "  callback: stable_baselines3.common.callbacks.StopTrainingOnMaxEpisodes\n",
    "callback_unknown": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  callback: no_such_module.Callback\n",
    "seed_in_yaml": "default:\n  policy: MlpPolicy\n  n_timesteps: 600\n  seed: 5\n",  # a TypeError traceback
}


def checksums(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def model_path(logs: Path) -> str:
    return str(logs / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip")


# (script, arguments, text that the one-line error must contain); "{logs}" is the saved run's log folder
CLI_CASES = [
    ("train", ["-n", "0"], "-n/--n-timesteps 0"),
    ("train", ["-n", "-5"], "-n/--n-timesteps -5"),
    ("train", ["--eval-freq", "0"], "--eval-freq 0"),
    ("train", ["--save-freq", "-3"], "--save-freq -3"),
    ("train", ["--eval-episodes", "0"], "--eval-episodes 0"),
    ("train", ["-i", "/missing/model.zip"], "/missing/model.zip"),
    ("train", ["-i", "{logs}/plain.txt"], "plain.txt"),
    ("train", ["-conf", "/missing/conf.yml"], "/missing/conf.yml"),
    ("train", ["--n-trials", "0", "-optimize"], "--n-trials 0"),
    ("train", ["--objective-batches", "0", "-optimize"], "--objective-batches 0"),
    ("train", ["--storage", "{logs}/study.log", "-optimize"], "needs --study-name"),
    ("train", ["--sampler-seed", "-1", "-optimize"], "--sampler-seed -1"),
    ("train", ["--env-kwargs", "n_uavs:abc"], "n_uavs:abc"),
    ("train", ["--env-kwargs", "n_uavs"], "n_uavs"),
    ("train", ["--env-kwargs", "n_uavs:0"], "n_uavs=0"),
    ("train", ["--env-kwargs", "obstacle_density:2.0"], "obstacle_density=2.0"),
    ("train", ["--env-kwargs", "bogus_field:1"], "bogus_field"),
    ("train", ["--env-kwargs", "scenario:'moon'"], "moon"),
    ("train", ["--env-kwargs", "approach_shaping:-1.0"], "approach_shaping=-1.0"),
    ("train", ["--world-device", "tpu"], "--world-device tpu: not a torch device"),
    ("train", ["--world-device", "cpu:3"], "--world-device cpu:3: the CPU takes no index"),
    ("train", ["--world-device", "cpu", "--vec-env", "supersuit"], "only with --vec-env batched"),
    ("train", ["-params", "lerning_rate:0.1"], "lerning_rate"),
    ("train", ["-params", "policy_kwargs:'dict(net_arch=[64'"], "policy_kwargs"),
    ("train", ["-params", "n_epochs:0"], "n_epochs=0"),
    ("train", ["-params", "clip_range:-1"], "clip_range=-1"),
    ("train", ["-params", "batch_size:0"], "batch_size=0"),
    ("train", ["-params", "gamma:1.5"], "gamma=1.5"),
    ("train", ["-params", "actor_samples:'mine'"], "actor_samples='mine'"),
    ("train", ["-params", "warm_start:dict(teachr='sweep')"], "teachr"),
    ("train", ["-params", "critic_learning_rate:'fast'"], "critic_learning_rate='fast'"),
    ("train", ["--scenario", "moon"], "moon"),
    ("train", ["--algo", "dqn"], "dqn"),
    ("train", ["--sampler", "skopt"], "skopt"),
    ("train", ["--scenario", "easy", "--eval-env-kwargs", "n_uavs:5"], "n_uavs:5"),
    ("train", ["--eval-env-kwargs", "max_steps:0"], "max_steps=0"),
    ("train", ["-conf", "{logs}/bad_syntax.yml"], "bad_syntax.yml:3: not valid YAML"),
    ("train", ["-conf", "{logs}/empty.yml"], "got an empty file"),
    ("train", ["-conf", "{logs}/top_list.yml"], "got a list"),
    ("train", ["-conf", "{logs}/other_env.yml"], "got the sections ['RadiationSearch-v1']"),
    ("train", ["-conf", "{logs}/scalar_section.yml"], "section of hyperparameters, got 'default': 3"),
    ("train", ["-conf", "{logs}/cnn_policy.yml"], "policy='CnnPolicy' is unknown for MURPPO: allowed are"),
    ("train", ["-conf", "{logs}/env_list.yml"], "env_kwargs must be a mapping"),
    ("train", ["-conf", "{logs}/no_policy.yml"], "no 'policy'"),
    ("train", ["-conf", "{logs}/no_steps.yml"], "no 'n_timesteps'"),
    ("train", ["-conf", "{logs}/negative_steps.yml"], "n_timesteps=-5"),
    ("train", ["-conf", "{logs}/word_rate.yml"], "learning_rate='fast'"),
    ("train", ["-conf", "{logs}/huge_rate.yml"], "a learning rate in [0, 1]"),
    ("train", ["-conf", "{logs}/bad_schedule.yml"], "learning_rate='lin_abc'"),
    ("train", ["-params", "learning_rate:1000.0"], "a learning rate in [0, 1]"),
    ("train", ["-params", "max_grad_norm:float('inf')"], "max_grad_norm=inf"),
    ("train", ["-params", "ent_coef:-1.0"], "ent_coef=-1.0"),
    ("train", ["-params", "vf_coef:float('nan')"], "vf_coef=nan"),
    ("train", ["--env-kwargs", "approach_shaping:float('inf')"], "approach_shaping=inf"),
    ("train", ["--env-kwargs", "transmit_power_dbm:float('nan')"], "transmit_power_dbm=nan"),
    ("train", ["--env-kwargs", "r_perception:float('nan')"], "r_perception=nan"),
    ("train", ["--env-kwargs", "d_max:1e7"], "the map's diagonal"),
    ("train", ["--env-kwargs", "p_collision:0.5"], "p_collision=0.5"),
    ("train", ["--env-kwargs", "speed:float('inf')"], "speed=inf"),
    ("train", ["-f", "{logs}/plain.txt"], "a file is in the way"),
    ("train", ["-f", "{logs}/plain.txt/runs"], "a file is in the way"),
    ("train", ["-tb", "{logs}/plain.txt"], "a file is in the way"),
    ("train", ["--log-interval", "0"], "--log-interval 0"),
    ("train", ["--device", "bogus"], "--device bogus"),
    ("train", ["--device", "cpu:3"], "--device cpu:3: allowed are auto, cpu, cuda, cuda:<index> (the CPU takes no"),
    ("train", ["--num-threads", "0"], "--num-threads 0"),
    ("train", ["-i", "{logs}/corrupt.zip"], "corrupt.zip"),
    ("train", ["--algo", "ippo", "-i", "{logs}/murppo/RadiationSearch-v0_1/RadiationSearch-v0.zip"],
     "RadiationSearch-v0.zip: a MURPPO model; continue it with --algo murppo (--algo ippo trains IPPO models)"),
    # audit round 3: inputs the earlier rounds did not name
    ("train", ["--env-kwargs", "n_sources:0"], "n_sources=0"),
    ("train", ["--env-kwargs", "n_sources:2", "source_powers_dbm:[20]"], "source_powers_dbm=(20,)"),
    ("train", ["--env-kwargs", "source_frequencies_hz:[1e9]"], "heard beyond d_max"),
    ("train", ["--env-kwargs", "key_areas:[[0,0,10]]"], "key_areas=[[0, 0, 10]]"),
    ("train", ["--env-kwargs", "block_size:[2.5,8]"], "block_size=[2.5, 8]"),
    ("train", ["--env-kwargs", "track_sensing_table:'no'"], "track_sensing_table='no'"),
    ("train", ["--env-kwargs", "map_width:100000", "map_height:100000"], "map_width=100000"),
    ("train", ["--scenario", "multi", "--env-kwargs", "n_sources:4"], "None or 4 (n_sources)"),
    ("train", ["-params", "policy_kwargs:'dict(band_hold=(3,3))'"], "band_hold=(3, 3)"),
    ("train", ["-params", "policy_kwargs:'dict(net_arch=[-1])'"], "net_arch="),
    ("train", ["-conf", "{logs}/no_copies.yml"], "n_envs=0"),
    ("train", ["-params", "n_envs:0"], "-params n_envs=0 is invalid: an integer >= 1 (copies of the env)"),
    ("train", ["-conf", "{logs}/no_emitter.yml"], "n_sources=0"),
    ("train", ["-conf", "{logs}/zero_layer.yml"], "net_arch="),
    ("train", ["--seed", "-3"], "--seed -3"),
    ("train", ["--eval-env-kwargs", "n_sources:3"], "--eval-env-kwargs n_sources:3"),
    ("train", ["--eval-env-kwargs", "n_sectors:16"], "--eval-env-kwargs n_sectors:16"),
    # audit round 4
    ("train", ["--env-kwargs", "safe_distance:1e9"], "at most 424.3 m here"),
    ("train", ["-conf", "{logs}/normalize.yml"], "normalize=True is not supported"),
    ("train", ["-conf", "{logs}/frame_stack.yml"], "frame_stack=4 is not supported"),
    ("train", ["-conf", "{logs}/env_wrapper.yml"], "env_wrapper='gymnasium.wrappers.TimeLimit' is not supported"),
    ("train", ["-conf", "{logs}/parallel_callback.yml"], "the plugin's algorithms are on-policy"),
    ("train", ["-f", "/proc/no-such-folder"], "-f/--log-folder /proc/no-such-folder: cannot write there"),
    ("train", ["-conf", "{logs}/callback_missing_argument.yml"],
     "callback='stable_baselines3.common.callbacks.StopTrainingOnMaxEpisodes' could not be built (TypeError: "),
    ("train", ["-conf", "{logs}/callback_unknown.yml"],
     "callback='no_such_module.Callback' could not be built (ModuleNotFoundError: "),
    ("train", ["-params", "clip_range:lin_0.0"], "clip_range=SimpleLinearSchedule(initial_value=0.0)"),
    ("train", ["-params", "ent_coef:lin_0.01"], "ent_coef='lin_0.01'"),
    # the constructor arguments that train.py passes from its own flags (twice: a TypeError traceback)
    ("train", ["-conf", "{logs}/seed_in_yaml.yml"], "seed=5 is not a hyperparameter here: train.py's --seed sets it"),
    ("train", ["-params", "device:'cpu'"], "device='cpu' is not a hyperparameter here: train.py's --device sets it"),
    ("train", ["-params", "verbose:2"], "verbose=2 is not a hyperparameter here: train.py's --verbose sets it"),
    ("train", ["-params", "tensorboard_log:'tb'"], "tensorboard_log='tb' is not a hyperparameter here: train.py's "
     "-tb/--tensorboard-log sets it; allowed is leaving it out of the YAML and --hyperparams"),
    ("train", ["--trial-id", "3"], "--trial-id 3: needs --storage and --study-name"),
    ("train", ["-optimize", "--storage", "bogus://x", "--study-name", "s"], "--storage bogus://x: a journal file"),
    ("train", ["-optimize", "--storage", "{logs}", "--study-name", "s"], "Could not parse SQLAlchemy URL"),
    ("train", ["-optimize", "--storage", "{logs}/plain.txt/s.log", "--study-name", "s"], "whose folder can hold it"),
    ("train", ["--env-kwargs", "safe_distance:400.0"], "could not place n_uavs=3 UAVs"),
    ("train", ["--env-kwargs", "n_uavs:3", "n_uavs:4"], "n_uavs is given twice"),
    ("train", ["-params", "clip_range_vf:-1.0"], "clip_range_vf=-1.0"),
    ("train", ["-params", "ent_coef:'auto'"], "ent_coef='auto'"),
    ("train", ["--seed", "4294967296"], "--seed 4294967296"),
    ("train", ["-optimize", "--n-jobs", "0"], "--n-jobs 0"),
    # audit round 5: a policy argument no policy takes came as the policy's TypeError, after the run folder
    ("train", ["-params", "policy_kwargs:'dict(foo=1)'"],
     "policy_kwargs foo=1 is invalid: DualBranchPolicy takes no argument 'foo'; allowed are ['activation_fn', "),
    ("train", ["--algo", "mappo", "-params", "policy_kwargs:'dict(memory_size=8)'"],
     "SharedActorCentralCriticPolicy takes no argument 'memory_size'"),
    ("train", ["-params", "policy_kwargs:'dict(use_sde=False)'"], "the algorithm sets use_sde itself"),
    ("train", ["--env-kwargs", "n_uavs:4", "scenario:hard"], "a string is quoted: scenario:\"'hard'\""),
    ("train", ["-optimize", "--n-evaluations", "0"], "--n-evaluations 0"),
    ("train", ["-optimize", "--n-startup-trials", "-1"], "--n-startup-trials -1"),
    ("train", ["-optimize", "--max-total-trials", "0"], "--max-total-trials 0"),
    ("train", ["--n-trials", "3"], "--n-trials: it sets up the Optuna search, which runs only with -optimize"),
    ("train", ["--sampler", "random"], "--sampler: it sets up the Optuna search"),
    ("train", ["--optim-plots"], "--optim-plots: it sets up the Optuna search"),
    ("train", ["--storage", "{logs}/s.log", "--study-name", "s"], "--storage: it sets up the Optuna search, which runs "
     "only with -optimize; add -optimize, or drop it (--storage and --study-name also serve --trial-id)"),
    ("enjoy", ["--algo", "murppo", "-f", "{logs}", "--device", "bogus"], "--device bogus"),
    ("enjoy", ["--algo", "murppo", "-f", "{logs}", "--device", "cpu:0"], "--device cpu:0: allowed are auto"),
    ("enjoy", ["--algo", "murppo", "-f", "{logs}", "--load-checkpoint", "7"], "it has no checkpoints"),
    ("enjoy", ["--algo", "murppo", "-f", "{logs}", "--load-best"], "has no best_model.zip"),
    ("enjoy", ["--algo", "sweep", "--env-kwargs", "safe_distance:400.0"], "could not place n_uavs=3 UAVs"),
    ("enjoy", ["--algo", "bayes", "--env-kwargs", "n_sources:9"], "n_sources=9"),
    ("enjoy", ["--algo", "sweep", "--seed", "-1"], "--seed -1"),
    ("enjoy", ["--algo", "sweep", "--stochastic"], "--stochastic: --algo sweep is a reference policy"),
    ("enjoy", ["--algo", "oracle", "--load-best"], "--load-best: --algo oracle is a reference policy"),
    ("enjoy", ["--algo", "random", "--exp-id", "2"], "--exp-id: --algo random is a reference policy"),
    ("enjoy", ["--exp-id", "-3"], "--exp-id -3: 0 (the latest run), a run number >= 1, or -1"),
    ("enjoy", ["--algo", "oracle", "--n-episodes", "-2"], "--n-episodes -2"),
    ("enjoy", ["--n-episodes", "0"], "--n-episodes 0"),
    ("enjoy", ["--deterministic", "--stochastic"], "--deterministic and --stochastic"),
    ("enjoy", ["--load-best", "--load-checkpoint", "7"], "--load-best and --load-checkpoint: each picks the model"),
    ("enjoy", ["--load-checkpoint", "7", "--load-last-checkpoint"], "--load-checkpoint and --load-last-checkpoint"),
    ("enjoy", ["--algo", "sweep", "--record-episodes", "2", "--n-episodes", "3"], "--record-episodes: it counts"),
    ("enjoy", ["--algo", "sweep", "--record-episodes=1"], "--record-episodes: it counts"),  # its default, written
    # a key:value flag given twice: the second list would replace the first
    ("train", ["--env-kwargs", "n_uavs:5", "--env-kwargs", "max_steps:20"], "--env-kwargs is given twice, and the "
     "second would replace the first; give all its key:value pairs after one --env-kwargs"),
    ("train", ["-params", "n_epochs:2", "--hyperparams", "gamma:0.5"], "--hyperparams is given twice"),
    ("enjoy", ["--algo", "sweep", "--env-kwargs", "max_steps:20", "--env-kwargs", "n_uavs:4"], "--env-kwargs is "
     "given twice"),
    ("enjoy", ["--algo", "sweep", "--record", "replay.avi"], "replay.avi"),
    ("enjoy", ["--algo", "sweep", "--record", "{logs}/plain.txt/replay.gif"], "plain.txt"),
    ("enjoy", ["--algo", "sweep", "--json", "{logs}/plain.txt/metrics.json"], "plain.txt"),
    ("enjoy", ["--algo", "ippo", "-f", "{logs}"], "no trained ippo model"),
    ("enjoy", ["--algo", "sweep", "--env-kwargs", "n_uavs:0"], "n_uavs=0"),
    ("enjoy", ["--algo", "murppo", "-f", "{logs}", "--env-kwargs", "n_uavs:5"], "n_uavs=3"),
    ("enjoy", ["--algo", "sweep", "--scenario", "moon"], "moon"),
    ("enjoy", ["--algo", "sweep", "--export", "{logs}/deploy"], "--export: --algo sweep is a reference policy"),
    ("enjoy", ["--algo", "murppo", "--stochastic", "--export", "{logs}/deploy"],
     "--export and --stochastic: the exported files act greedily"),
    ("enjoy", ["--algo", "murppo", "--export", "{logs}/plain.txt"], "plain.txt: a file; give a folder"),
    # --model names the file: the harness adds no "-f {logs}" to these
    ("enjoy", ["--model", "{logs}/mappo.zip", "--algo", "murppo"], "mappo.zip: a MAPPO model; give "
     "--algo mappo (or leave --algo out: the file names its algorithm)"),
    ("enjoy", ["--model", "{logs}/nothing.zip"], "nothing.zip: no such file (a model .zip"),
    ("enjoy", ["--model", "{logs}/five_uavs"], "five_uavs: a folder without manifest.json; give a "
     "model .zip file or a folder of exported files"),
    ("enjoy", ["--model", "{logs}/exported", "--stochastic"], "exported and --stochastic: exported "
     "files act greedily; drop --stochastic"),
    ("enjoy", ["--model", "{logs}/exported", "--export", "{logs}/again"], "exported and --export: the "
     "folder holds exported files already"),
    ("enjoy", ["--model", "{logs}/exported", "--env-kwargs", "n_uavs:4"], "exported: files for a team "
     "of n_uavs=3 UAVs; the env has n_uavs=4"),
    ("enjoy", ["--model", "{logs}/corrupt.zip"], "corrupt.zip: not a readable model file"),
    ("enjoy", ["--model", "{logs}/sb3_ppo.zip"], "sb3_ppo.zip: cannot tell which algorithm saved it; "
     "allowed are"),
    ("enjoy", ["--model", "{logs}/mappo.zip", "--load-best"], "--model and --load-best: --model names"),
    ("enjoy", ["-f", "{logs}", "--model", "{logs}/mappo.zip"], "--model and --folder: --model names the model file"),
    # the run lookup's flags in every spelling, their default values too
    ("enjoy", ["-f", "logs", "--model", "{logs}/mappo.zip"], "--model and --folder: --model names the model file"),
    ("enjoy", ["-flogs", "--model", "{logs}/mappo.zip"], "--model and --folder: --model names the model file"),
    ("enjoy", ["--folder=logs", "--model", "{logs}/mappo.zip"], "--model and --folder: --model names the model"),
    ("enjoy", ["--model", "{logs}/mappo.zip", "--exp-id", "0"], "--model and --exp-id: --model names the model"),
    ("enjoy", ["--algo", "sweep", "--model", "{logs}/mappo.zip"], "--model: --algo sweep is a reference"),
    ("enjoy", ["--algo", "murppo", "--export", "{logs}/five_uavs"], "five_uavs holds uav_3.pt and uav_4.pt, which a "
     "team of 3 does not write (uav_0.pt..uav_2.pt): left there they would pass for part of this export"),
]


@pytest.mark.parametrize("script, arguments, expected", CLI_CASES, ids=[" ".join(c[1]) for c in CLI_CASES])
def test_cli_refuses_bad_input(script, arguments, expected, saved_run, capsys):
    logs = saved_run
    before = checksums(logs)
    arguments = [a.replace("{logs}", str(logs)) for a in arguments]
    main = {"train": train.main, "enjoy": enjoy.main}[script]
    defaults = ["-f", str(logs), "--verbose", "0"] if script == "train" else ["--no-render"]
    if script == "enjoy" and "-f" not in arguments and "--model" not in arguments:
        defaults += ["-f", str(logs)]
    assert_refused(main, [*defaults, *arguments], expected, capsys)
    assert checksums(logs) == before  # nothing saved was touched, no run folder added


REFUSED_WITH_NEW_FOLDERS = [  # every output flag names a folder that does not exist yet, two levels deep
    ("train", ["-f", "{new}/a/logs", "-tb", "{new}/b/tb", "--env-kwargs", "n_uavs:0"], "n_uavs=0 is invalid"),
    ("train", ["-f", "{new}/a/logs", "-tb", "{new}/b/tb", "--scenario", "easy", "-n", "100", "--hyperparams",
               "gamma:2"], "gamma=2 is invalid"),  # refused after the checks, by the model's own
    ("enjoy", ["--record", "{new}/r/x.gif", "--json", "{new}/j/x.json", "--model", "{new}/missing.zip"],
     "missing.zip: no such file"),
    ("enjoy", ["--export", "{new}/e/exported", "-f", "{new}/no_logs"], "no trained murppo model found"),
]


@pytest.mark.parametrize("script, arguments, expected", REFUSED_WITH_NEW_FOLDERS,
                         ids=[" ".join(c[1]) for c in REFUSED_WITH_NEW_FOLDERS])
def test_a_refused_command_leaves_no_output_folder(script, arguments, expected, tmp_path, capsys):
    new = tmp_path / "new"
    main = {"train": train.main, "enjoy": enjoy.main}[script]
    extra = ["--verbose", "0"] if script == "train" else ["--no-render"]
    assert_refused(main, [a.replace("{new}", str(new)) for a in arguments] + extra, expected, capsys)
    assert not new.exists()


def test_the_write_check_leaves_no_folder_and_the_writers_make_them(tmp_path):
    from sb3_murppo.common.files import atomic_write, check_writable, ensure_writable

    folder = tmp_path / "a" / "b" / "c"
    assert check_writable(folder) == folder and not (tmp_path / "a").exists()
    (tmp_path / "file").write_text("in the way")
    with pytest.raises(OSError):
        check_writable(tmp_path / "file" / "sub")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    atomic_write(folder / "x.json", lambda partial: partial.write_text("{}"))  # the writer makes the folders
    assert (folder / "x.json").read_text() == "{}"
    assert ensure_writable(tmp_path / "kept") == tmp_path / "kept" and (tmp_path / "kept").is_dir()


def assert_refused(main, arguments: list[str], expected: str, capsys) -> None:
    """``main(arguments)`` exits non-zero with ``expected`` in its last stderr line and no traceback."""
    try:
        code = main(arguments)
    except SystemExit as exit_:  # argparse's usage errors
        code = exit_.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code not in (0, None), (code, err)
    assert err and expected in err[-1], err
    assert "Traceback" not in "\n".join(err)


def test_a_refused_eval_env_prints_its_error_without_the_eval_envs_warning(saved_run, tmp_path, capsys):
    """The evaluation env's team-size warning waits for the checks: a refused command shows only its error, and
    an accepted one still gets the warning."""
    from envs import config as config_module

    for kind in ("small team", "one beam for every emitter"):
        config_module._warned_team_sizes.discard(kind)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert_refused(train.main, ["-f", str(saved_run), "--verbose", "0", "--eval-env-kwargs", "n_sources:3"],
                       "--eval-env-kwargs n_sources:3", capsys)
    assert not [w for w in caught if "n_sources=3" in str(w.message)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert train.main(["-f", str(tmp_path), "--verbose", "0", "--scenario", "easy", "-n", "60", "--seed", "0",
                           "--eval-freq", "-1", "--env-kwargs", "max_steps:20",
                           "--eval-env-kwargs", "min_detecting:4"]) == 0
    assert [w for w in caught if "n_uavs=3 < 4" in str(w.message)]


@pytest.mark.slow
@pytest.mark.parametrize("arguments, expected", [
    (["train.py", "-n", "0"], "-n/--n-timesteps 0"),
    (["train.py", "--env-kwargs", "n_uavs:abc"], "n_uavs:abc"),
    (["enjoy.py", "--n-episodes", "0"], "--n-episodes 0"),
])
def test_cli_errors_in_a_real_process(arguments, expected, tmp_path):
    result = subprocess.run([sys.executable, str(ROOT / arguments[0]), *arguments[1:], "-f" if
                             arguments[0] == "train.py" else "--no-render", *([str(tmp_path)] if
                                                                            arguments[0] == "train.py" else [])],
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert expected in lines[-1] and "Traceback" not in result.stderr, result.stderr
    assert not list(tmp_path.iterdir())  # no run folder was made


def _env():
    return envs.RadiationSearchEnv(scenario="paper", track_sensing_table=False)


def _building_cell():
    env = _env()
    ys, xs = np.nonzero(env.obstacles)
    return float(xs[0]) + 0.5, float(ys[0]) + 0.5


def _reset(options):
    _env().reset(seed=0, options=options)


def _step(action):
    env = _env()
    env.reset(seed=0)
    env.step({agent: action for agent in env.agents})


def _tiny_model(policy="MlpPolicy", **kwargs):
    return MURPPO(policy, envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV), n_steps=20, batch_size=20, **kwargs)


def _stack(**kwargs):
    from sb3_murppo.common.learning.stacked_seeds import StackedSeeds

    return StackedSeeds(MURPPO, **{"seeds": [0, 1], "n_envs": 1, "env_kwargs": TINY_ENV, "n_steps": 20,
                                   "batch_size": 20, **kwargs})


def _episodes(**kwargs):
    from sb3_murppo.evaluation.episodes import model_episodes

    return model_episodes(_tiny_model(), envs.make_config(**TINY_ENV), **{"seeds": [1, 2], **kwargs})


def _evaluate_team(**kwargs):
    from sb3_murppo.evaluation.episodes import evaluate_team, model_policy

    env = envs.RadiationSearchEnv(**TINY_ENV)
    return evaluate_team(env, model_policy(_tiny_model(), env), 2, **kwargs)


LIBRARY_CASES = [
    ("vec env: world_device not a device", lambda: envs.make_vec_env(world_device="gpu0"), "world_device"),
    ("vec env: world_device the CPU with an index", lambda: envs.make_vec_env(world_device="cpu:0"),
     "world_device='cpu:0' is invalid: the CPU takes no index"),
    ("vec env: world_device with supersuit",
     lambda: envs.make_vec_env(world_device="cpu", backend="supersuit"), "world_device='cpu'"),
    ("vec env: world_device with a render mode",
     lambda: envs.make_vec_env(world_device="cpu", render_mode="rgb_array"), "render_mode='rgb_array'"),
    ("world: a sensing table on a torch device",
     lambda: World(envs.make_config(track_sensing_table=True), 2, device="cpu"), "track_sensing_table=True"),
    ("config built directly, key area off the map",
     lambda: envs.RadiationSearchConfig(key_areas=((900.0, 900.0, 1200.0, 1200.0),)), "key_areas"),
    ("config: n_uavs=0", lambda: envs.make_config(n_uavs=0), "n_uavs=0"),
    ("config: unknown scenario", lambda: envs.make_config(scenario="moon"), "moon"),
    ("config: unknown field", lambda: envs.make_config(speeed=2.0), "speeed"),
    ("config: shaping_gamma", lambda: envs.make_config(shaping_gamma=1.5), "shaping_gamma=1.5"),
    ("reset: misspelled option", lambda: _reset({"source_positon": (500.0, 500.0)}), "did you mean"),
    ("reset: source in a building", lambda: _reset({"source_position": _building_cell()}), "inside a building"),
    ("reset: UAV in a building", lambda: _reset({"uav_positions": [_building_cell(), (500.5, 500.5),
                                                                    (510.5, 510.5)]}), "uav_0"),
    ("reset: source off the map", lambda: _reset({"source_position": (-5.0, 10.0)}), "-5.0"),
    ("step: wrong action shape", lambda: _step(np.array([1, 2, 3])), "shape"),
    ("step: action out of range", lambda: _step(np.array([9, 0])), "(9, 0)"),
    ("env: render mode", lambda: envs.RadiationSearchEnv(render_mode="vr"), "'vr'"),
    ("vec env: n_envs=0", lambda: envs.make_vec_env(n_envs=0), "n_envs=0"),
    ("vec env: num_cpus=-1", lambda: envs.make_vec_env(n_envs=1, num_cpus=-1), "num_cpus=-1"),
    ("MURPPO: n_epochs=0", lambda: _tiny_model(n_epochs=0), "n_epochs=0"),
    ("MURPPO: actor_samples", lambda: _tiny_model(actor_samples="mine"), "actor_samples='mine'"),
    ("MURPPO: warm_start key", lambda: _tiny_model(warm_start={"teachr": "sweep"}), "teachr"),
    ("MURPPO: warm_start teacher", lambda: _tiny_model(warm_start={"teacher": "random"}), "'random'"),
    ("MURPPO: clip_range", lambda: _tiny_model(clip_range=0.0), "clip_range=0.0"),
    ("MURPPO: learning_rate string", lambda: _tiny_model(learning_rate="lin_1e-3"), "learning_rate='lin_1e-3'"),
    # audit round 3: inputs the earlier rounds did not name
    ("config: n_sources bool", lambda: envs.make_config(n_sources=True), "n_sources=True"),
    ("config: powers a string", lambda: envs.make_config(source_powers_dbm="20"), "source_powers_dbm='20'"),
    ("config: powers nested", lambda: envs.make_config(n_sources=2, source_powers_dbm=[[20.0], [20.0]]),
     "source_powers_dbm"),
    ("config: key area of 3 numbers", lambda: envs.make_config(key_areas=[[0, 0, 10]]), "key_areas"),
    ("config: no key areas", lambda: envs.make_config(key_areas=[]), "key_areas"),
    ("algorithm: policy not a name or class", lambda: MAPPO(42, envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)),
     "policy=42 is invalid: one of ['MlpPolicy'] or a policy class"),
    ("config: the preset's key area wider than the map", lambda: envs.make_config(map_width=186, map_height=252),
     "the 'paper' preset's key_areas: a 200 m square centred on the map; set key_areas yourself"),
    ("config: the preset's patrol zone wider than the map",
     lambda: envs.make_config(scenario="hard", map_width=350, map_height=350),
     "the 'hard' preset's patrol_zone: a 400 m square"),
    ("config: patrol zone a word", lambda: envs.make_config(patrol_zone="centre"), "patrol_zone='centre'"),
    ("config: a density the key areas leave no room for",
     lambda: envs.make_config(scenario="easy", map_width=200, map_height=200, obstacle_density=0.3),
     "obstacle_density=0.3 is invalid: a fraction in [0, 1) that leaves the key areas clear (no block lies in "
     "one): at most 0 here, where key_areas cover 1 of the map"),
    ("config: a density past the room the key areas leave",
     lambda: envs.make_config(key_areas=[(0, 0, 1000, 900)], obstacle_density=0.12),
     "obstacle_density=0.12 is invalid: a fraction in [0, 1) that leaves the key areas clear (no block lies in "
     "one): at most 0.1 here"),
    ("config: block_size a word", lambda: envs.make_config(block_size="big"), "block_size='big'"),
    ("config: block_size floats", lambda: envs.make_config(block_size=(2.5, 7.5)), "block_size"),
    ("config: obstacle_mask a number", lambda: envs.make_config(obstacle_mask=123), "obstacle_mask=123"),
    ("config: track_sensing_table a word", lambda: envs.make_config(track_sensing_table="yes"),
     "track_sensing_table='yes'"),
    ("config: a map too big to hold", lambda: envs.make_config(map_width=10**7, map_height=10**7), "map_width"),
    ("config: n_sectors 12", lambda: envs.make_config(n_sectors=12), "n_sectors=12"),
    # audit round 6: the library's entry points for stacks and evaluation
    ("stack: seeds a number", lambda: _stack(seeds=3), "seeds=3"),
    ("stack: env_kwargs a number", lambda: _stack(env_kwargs=5), "env_kwargs=5"),
    ("episodes: seeds a number", lambda: _episodes(seeds=5), "seeds=5"),
    ("episodes: a negative seed", lambda: _episodes(seeds=[1, -1]), "seeds[1]=-1"),
    ("episodes: a word for a seed", lambda: _episodes(seeds=["abc"]), "seeds[0]='abc'"),
    ("episodes: max_batch 0", lambda: _episodes(max_batch=0), "max_batch=0"),
    ("episodes: deterministic a word", lambda: _episodes(deterministic="yes"), "deterministic='yes'"),
    ("evaluate_team: seed a word", lambda: _evaluate_team(seed="abc"), "seed='abc'"),
    # audit round 4: the map's sides before the preset lays its areas out on them, and R(d)'s span
    ("config: map_width a word", lambda: envs.make_config(map_width="wide"), "map_width='wide'"),
    ("config: map_height None", lambda: envs.make_config(scenario="hard", map_height=None), "map_height=None"),
    ("config: a map narrower than its city blocks", lambda: envs.make_config(map_width=10),
     "min(map_width=10, map_height=1000) = 10"),
    ("config: reward_d_min past the key area's diagonal", lambda: envs.make_config(reward_d_min=300.0),
     "reward_d_min=300.0"),
    ("config: max_steps 1.5", lambda: envs.make_config(max_steps=1.5), "max_steps=1.5"),
    ("reset: uav_positions a word", lambda: _reset({"uav_positions": "abc"}), "uav_positions='abc'"),
    ("reset: uav points of 3", lambda: _reset({"uav_positions": [(1, 2, 3)] * 3}), "a point (x, y)"),
    ("reset: source a word", lambda: _reset({"source_position": "centre"}), "source_position='centre'"),
    ("reset: source_positions of one emitter flat",
     lambda: _reset({"source_positions": [500, 500]}), "source_positions"),
    ("reset: seed a word", lambda: envs.RadiationSearchEnv().reset(seed="abc"), "reset seed='abc'"),
    ("reset: seed negative", lambda: envs.RadiationSearchEnv().reset(seed=-1), "reset seed=-1"),
    ("vec env: seed a word", lambda: envs.make_vec_env(n_envs=1, seed="x"), "seed='x'"),
    ("bayes: approach negative", lambda: _bayes(approach_distance=-5.0), "approach_distance=-5.0"),
    ("bayes: cell_size nan", lambda: _bayes(cell_size=float("nan")), "cell_size=nan"),
    ("oracle: approach nan", lambda: _oracle(approach_distance=float("nan")), "approach_distance=nan"),
    ("sweep: arrive negative", lambda: _sweep(arrive_radius=-1.0), "arrive_radius=-1.0"),
    ("MURPPO: a negative layer", lambda: _tiny_model(policy_kwargs={"net_arch": [-4]}), "net_arch="),
    ("MURPPO: band_hold of two", lambda: _tiny_model(policy_kwargs={"band_hold": (3, 3)}), "band_hold=(3, 3)"),
    ("MURPPO: learn -10", lambda: _tiny_model().learn(-10), "total_timesteps=-10"),
    ("MURPPO: a policy argument no policy takes", lambda: _tiny_model(policy_kwargs={"hidden": 64}),
     "policy_kwargs hidden=64 is invalid: DualBranchPolicy takes no argument 'hidden'"),
    ("MURPPO: the action space in policy_kwargs", lambda: _tiny_model(policy_kwargs={"action_space": None}),
     "the algorithm sets action_space itself"),
    ("MAA2C: a policy argument no policy takes",
     lambda: MAA2C("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV), policy_kwargs={"gru": True}),
     "SharedActorCentralCriticPolicy takes no argument 'gru'"),
    # audit round 4
    ("MURPPO: ent_coef a word", lambda: _tiny_model(ent_coef="auto"), "ent_coef='auto'"),
    ("MURPPO: clip_range_vf 0", lambda: _tiny_model(clip_range_vf=0.0), "clip_range_vf=0.0"),
    ("MAA2C: n_steps 0", lambda: MAA2C("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV), n_steps=0),
     "n_steps=0"),
    ("MAPPO: a rollout past memory", lambda: MAPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV),
                                                   n_steps=10**13, batch_size=20),
     "n_steps=10000000000000 is invalid with 3 slots: the rollout buffer does not fit in memory"),
    ("config: safe_distance inf", lambda: envs.make_config(safe_distance=float("inf")), "safe_distance=inf"),
    ("config: safe_distance past the zone", lambda: envs.make_config(n_uavs=2, safe_distance=500.0),
     "at most 424.3 m here"),
]


def _reference(name: str, **kwargs):
    from envs.reference_policies import make_reference_policy

    return make_reference_policy(name, envs.RadiationSearchEnv(track_sensing_table=False), **kwargs)


def _bayes(**kwargs):
    return _reference("bayes", **kwargs)


def _oracle(**kwargs):
    return _reference("oracle", **kwargs)


def _sweep(**kwargs):
    return _reference("sweep", **kwargs)


# audit round 3: the other commands, in-process (sb3-murppo's main), each before any work starts
COMMAND_CASES = [
    (["evaluate", "sweep", "--episodes", "-1", "--out", "{tmp}/e"], "--episodes -1"),
    (["evaluate", "sweep", "--grid", "bogus", "--out", "{tmp}/e"], "'bogus'"),
    (["evaluate", "sweep", "--out", "{tmp}/plain.txt"], "--out {tmp}/plain.txt"),
    (["evaluate", "sweep", "--out", ""], "--out is required"),
    (["evaluate", "a=", "--out", "{tmp}/e"], "POLICY 'a=': no model path given"),
    (["evaluate", "{tmp}/plain.txt", "--out", "{tmp}/e"], "POLICY {tmp}/plain.txt"),
    (["evaluate", "--rescore", "{tmp}/shapeless"], "a mapping"),
    (["evaluate", "--rescore", "{tmp}/garbled"], "not a readable scores file"),
    (["evaluate", "--rescore", "{tmp}/nothing"], "--rescore {tmp}/nothing: no such scores file (a scores.json or "
     "scores.json.gz, or the sb3-murppo evaluate --out folder that holds one)"),
    (["evaluate", "--rescore", "{tmp}/e_folder"], "--rescore {tmp}/e_folder: no scores.json or scores.json.gz there"),
    (["evaluate", "--rescore", "{tmp}/nothing", "sweep"], "POLICY sweep: --rescore plays no episode"),
    (["evaluate", "sweep", "oracle", "sweep", "--out", "{tmp}/e"], "POLICY sweep oracle sweep: sweep given more "
     "than once; give each once"),
    (["evaluate", "--rescore", "{tmp}/nothing", "--grid", "full"], "--grid: --rescore plays no episode"),
    (["evaluate", "--rescore", "{tmp}/nothing", "--epis", "3"], "--episodes: --rescore plays no episode"),
    (["evaluate", "--rescore", "{tmp}/nothing", "--n-uavs", "4"], "--n-uavs: --rescore plays no episode"),
    (["compare", "--out", "{tmp}/plain.txt"], "--out {tmp}/plain.txt"),
    (["compare", "--n-uavs", "0", "--out", "{tmp}/c"], "--n-uavs 0"),
    (["compare", "--params", "tensorboard_log:'tb'", "--out", "{tmp}/c"], "--params ['tensorboard_log']: not a "
     "hyperparameter of murppo (run murppo) that compare leaves to you"),  # compare logs to its curves.csv
    (["compare", "--params", "policy:'a/b'", "--out", "{tmp}/c"], "--params policy=a/b: compare names each run's "
     "files by its overrides (<run>+policy=a/b), and a file name cannot hold '/'"),
    (["compare", "--n-uavs", "2", "--out", "{tmp}/c"], "--n-uavs 2: a team of fewer than 3 UAVs never localizes"),
    (["compare", "--seeds", "0", "--out", "{tmp}/c"], "--seeds 0: an integer >= 1"),
    (["compare", "--eval-episodes", "-2", "--out", "{tmp}/c"], "--eval-episodes -2: an integer >= 1"),
    (["compare", "--workers", "0", "--out", "{tmp}/c"], "--workers 0: an integer >= 1"),
    (["compare", "--params", "seed:3", "--out", "{tmp}/c"], "--params ['seed']: not a hyperparameter"),
    (["compare", "--params", "n_epochs:2", "--params", "gamma:0.5", "--out", "{tmp}/c"], "--params is given twice"),
    (["compare", "--algos", "murppo", "--algos", "ippo", "--out", "{tmp}/c"], "--algos is given twice"),
    (["plot", "{tmp}/nothing", "--add", "{tmp}/a", "{tmp}/a"], "--add {tmp}/a {tmp}/a: {tmp}/a given more than once"),
    (["compare", "--params", "_init_setup_model:0", "--out", "{tmp}/c"], "--params ['_init_setup_model']"),
    (["plot", "{tmp}/nothing"], "{tmp}/nothing"),
    (["plot", "{tmp}/nothing", "--window", "0"], "--window 0"),
    (["plot", "{tmp}/empty_curves"], "{tmp}/empty_curves/curves.csv holds no rows"),
    (["plot", "{tmp}/header_only"], "{tmp}/header_only/curves.csv holds no rows"),
    (["plot", "{tmp}/torn_row"], "{tmp}/torn_row/curves.csv line 3: seed='' is not a number"),
    (["plot", "{tmp}/foreign_table"], "{tmp}/foreign_table/curves.csv has no column(s) ['seed', 'episode',"),
    (["plot", "{tmp}/bad_kl"], "{tmp}/bad_kl/kl.csv line 2: approx_kl_uav_0='big' is not a number"),
    (["plot", "{tmp}/nothing", "--scenario", "moon"], "moon"),
    (["bogus"], "subcommand 'bogus'"),
]


@pytest.mark.parametrize("arguments, expected", COMMAND_CASES, ids=[" ".join(c[0]) for c in COMMAND_CASES])
def test_commands_refuse_bad_input(arguments, expected, tmp_path, capsys):
    from sb3_murppo.scripts import cli

    (tmp_path / "plain.txt").write_text("a file, not a folder")
    (tmp_path / "e_folder").mkdir()  # a folder without scores
    (tmp_path / "shapeless").mkdir()
    (tmp_path / "shapeless" / "scores.json").write_text('{"RadiationSearch-v0": 1}')
    (tmp_path / "garbled").mkdir()
    (tmp_path / "garbled" / "scores.json").write_text("not json")
    header = "run,algo,seed,episode,localization_rate,team_reward,reward_uav_0\n"
    row = "murppo,murppo,0,0,0.5,1.0,0.3\n"
    for name, curves, kl in (("empty_curves", "", None), ("header_only", header, None),
                             ("torn_row", header + row + "murppo,murppo,,1,0.5,1.0,0.3\n", None),
                             ("foreign_table", "run,score\nmurppo,3\n", None),
                             ("bad_kl", header + row, "run,algo,seed,update,timesteps,approx_kl_uav_0\n"
                                                      "murppo,murppo,0,0,100,big\n")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "curves.csv").write_text(curves)
        if kl is not None:
            (tmp_path / name / "kl.csv").write_text(kl)
    before = checksums(tmp_path)
    arguments = [a.replace("{tmp}", str(tmp_path)) for a in arguments]
    assert_refused(cli.main, arguments, expected.replace("{tmp}", str(tmp_path)), capsys)
    assert checksums(tmp_path) == before


@pytest.mark.parametrize("policies, expected", [
    (["a={model}", "a={mappo}"], "POLICY name 'a' is given to two policies"),
    (["oracle={model}"], "'oracle' is a reference policy's name"),
])
def test_evaluate_refuses_policies_that_share_a_name(policies, expected, saved_run, tmp_path, capsys):
    from sb3_murppo.scripts import cli

    paths = {"model": model_path(saved_run), "mappo": str(saved_run / "mappo.zip")}
    out = tmp_path / "never"
    assert_refused(cli.main, ["evaluate", *[p.format(**paths) for p in policies], "--out", str(out)], expected,
                   capsys)
    assert not out.exists()


EXPERIMENT_CASES = [  # the research commands of sb3_murppo.experiments, each before any training
    ("probe_learning", ["--algo", "bogus"], "--algo bogus: allowed are"),
    ("probe_learning", ["--episodes", "0"], "--episodes 0"),
    ("probe_learning", ["--eval", "0"], "--eval 0"),
    ("probe_learning", ["--config", "/missing/conf.yml"], "--config /missing/conf.yml: no such YAML file"),
    ("probe_learning", ["--params", "{'lerning_rate': 1}"], "unknown hyperparameter(s) ['lerning_rate']"),
    ("probe_learning", ["--params", "[1]"], "must be Python dict literals"),
    ("probe_learning", ["--env", "{'n_uavs': 0}"], "n_uavs=0"),
    ("probe_learning", ["--save", "{tmp}/plain.txt/model.zip"], "its folder cannot be written"),
    ("diagnose", ["sweep", "--seed", "-1"], "--seed -1"),
    # a list given twice, or a value twice in it: argparse would keep the second list, or repeat the work
    ("diagnose", ["sweep", "oracle", "sweep"], "POLICY sweep oracle sweep: sweep given more than once; give each "
     "once"),
    ("reference_rates", ["--policies", "sweep", "--policies", "oracle"], "--policies is given twice, and the second "
     "would replace the first; give all its values after one --policies"),
    ("reference_rates", ["--scenarios", "paper", "hard", "paper"], "--scenarios paper hard paper: paper given more "
     "than once"),
    ("reference_rates", ["--n-sectors", "8", "8"], "--n-sectors 8 8: 8 given more than once"),
]


@pytest.mark.parametrize("module, arguments, expected", EXPERIMENT_CASES,
                         ids=[f"{c[0]} {' '.join(c[1])}" for c in EXPERIMENT_CASES])
def test_experiment_commands_refuse_bad_input(module, arguments, expected, tmp_path, capsys):
    import importlib

    (tmp_path / "plain.txt").write_text("a file, not a folder")
    main = importlib.import_module(f"sb3_murppo.experiments.{module}").main
    assert_refused(main, [a.replace("{tmp}", str(tmp_path)) for a in arguments], expected, capsys)


@pytest.mark.parametrize("name, call, expected", LIBRARY_CASES, ids=[c[0] for c in LIBRARY_CASES])
def test_library_refuses_bad_input(name, call, expected):
    with pytest.raises((ValueError, TypeError)) as error:
        call()
    message = str(error.value)
    assert expected in message and "\n" not in message, message


def test_a_policy_subclass_of_a_users_own_takes_its_own_keywords():
    """A user's policy class that reads its own keyword out of ``**kwargs`` is not refused by the policy_kwargs
    check (no signature shows that keyword); one with an explicit signature is checked against it."""
    from sb3_murppo.murppo.policies import DualBranchPolicy

    class ReadsItsKeyword(DualBranchPolicy):
        def __init__(self, *args, **kwargs):
            self.width_note = kwargs.pop("width_note")
            super().__init__(*args, **kwargs)

    class NamesItsKeywords(DualBranchPolicy):
        def __init__(self, observation_space, action_space, lr_schedule, n_uavs=1, detection_hold=True,
                     use_sde=False, width_note=None):  # use_sde: SB3's algorithms pass it to every policy
            super().__init__(observation_space, action_space, lr_schedule, n_uavs=n_uavs,
                             detection_hold=detection_hold)

    model = _tiny_model(policy=ReadsItsKeyword, policy_kwargs={"width_note": "wide"})
    assert model.policy.width_note == "wide"
    _tiny_model(policy=NamesItsKeywords, policy_kwargs={"width_note": "wide"})
    with pytest.raises(ValueError, match="NamesItsKeywords takes no argument 'net_arch'; allowed are") as error:
        _tiny_model(policy=NamesItsKeywords, policy_kwargs={"net_arch": [8]})
    assert "\n" not in str(error.value)


def test_a_recurrent_buffer_past_memory_is_refused_by_its_fields(monkeypatch):
    """MURPPO's recurrent actor takes a second rollout buffer, with the GRU states, after SB3's: where only that
    one does not fit, the refusal names n_steps as for the first (numpy's MemoryError names a shape)."""
    from sb3_murppo.common.learning.buffers import DualBranchRolloutBuffer

    allocate = DualBranchRolloutBuffer.__init__

    def recurrent_past_memory(self, *args, memory_size: int = 0, **kwargs):
        if memory_size:
            raise MemoryError("Unable to allocate 9.00 TiB for an array with shape (10, 3, 64) and data type float32")
        allocate(self, *args, memory_size=memory_size, **kwargs)

    monkeypatch.setattr(DualBranchRolloutBuffer, "__init__", recurrent_past_memory)
    with pytest.raises(ValueError) as error:
        MURPPO("MlpGruPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV), n_steps=20, batch_size=20)
    assert str(error.value).startswith("n_steps=20 is invalid with 3 slots: the rollout buffer does not fit in "
                                       "memory (MemoryError: Unable to allocate 9.00 TiB")


def test_a_buffer_larger_than_the_memory_available_is_refused_before_any_step(monkeypatch):
    """Linux hands out a large allocation on first touch, so a rollout buffer past the machine's memory is
    allocated without a MemoryError and the process would be killed as the rollout fills it: it is weighed
    against the memory available first, and refused by the fields that size it."""
    from sb3_murppo.common.learning import multi_agent

    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    model = MURPPO("MlpPolicy", venv, n_steps=20, batch_size=20)  # fits
    needed = multi_agent.array_bytes(model.rollout_buffer)
    assert needed > 0
    monkeypatch.setattr(multi_agent, "available_memory_bytes", lambda: needed - 1)
    with pytest.raises(ValueError) as error:
        MURPPO("MlpPolicy", venv, n_steps=20, batch_size=20)
    message = str(error.value)
    assert message.startswith("n_steps=20 is invalid with 3 slots: the rollout buffer needs ") and (
        "GiB of memory this machine has available; allowed is a smaller n_steps or fewer copies (n_envs)") in message
    monkeypatch.setattr(multi_agent, "available_memory_bytes", lambda: None)  # unknown: no refusal on a guess
    MURPPO("MlpPolicy", venv, n_steps=20, batch_size=20)


def test_available_memory_is_read_from_the_system():
    from sb3_murppo.common.learning.multi_agent import available_memory_bytes

    available = available_memory_bytes()
    if sys.platform.startswith("linux"):  # /proc/meminfo: a number of bytes; elsewhere None (no check)
        assert isinstance(available, int) and available > 2**20
    else:
        assert available is None or available > 0


def test_bare_linear_schedules_on_the_command_line_train(tmp_path):
    """``-params learning_rate:lin_3e-4 clip_range:lin_0.2`` (unquoted, as the README writes it) are rl-zoo3's
    linear schedules; the clip range's may end at 0, where the last update never reaches."""
    logs = tmp_path / "logs"
    assert train.main(["--scenario", "easy", "-n", "120", "--seed", "0", "-f", str(logs), "--eval-freq", "-1",
                       "--verbose", "0", "--env-kwargs", "max_steps:20", "-params", "learning_rate:lin_3e-4",
                       "clip_range:lin_0.2"]) == 0
    model = MURPPO.load(logs / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip")
    assert model.clip_range(1.0) == pytest.approx(0.2) and model.clip_range(0.5) == pytest.approx(0.1)
    assert model.lr_schedule(1.0) == pytest.approx(3e-4) and model.lr_schedule(0.0) == 0.0


def test_gym_make_explains_how_to_build_the_env():
    """After a plain ``import sb3_murppo`` (no rl-zoo3 registration), in a fresh interpreter."""
    code = ("import sb3_murppo, gymnasium as gym\n"
            "try:\n    gym.make('RadiationSearch-v0')\nexcept ValueError as error:\n    print(error)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    message = out.stdout.strip()
    assert "multi-agent PettingZoo env" in message and "\n" not in message, message
    assert "envs.parallel_env" in message and "envs.make_vec_env" in message
    with pytest.raises(ValueError, match="envs.make_vec_env"):
        import gymnasium as gym

        gym.make(envs.ENV_ID)


def test_training_leaves_no_sb3_temp_folder(tmp_path, monkeypatch):
    """SB3's logger makes an empty ``tempdir/SB3-<time>`` folder per run that writes no log files; ours does not."""
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    _tiny_model().learn(40)
    assert not list(tmp_path.glob("SB3-*"))


def test_loading_and_exporting_refuse_what_does_not_fit(saved_run, tmp_path):
    logs = saved_run
    before = checksums(logs)
    with pytest.raises(ValueError, match="MAPPO model; load it with MAPPO.load"):
        MURPPO.load(logs / "mappo.zip")
    with pytest.raises(ValueError, match="corrupt"):
        MURPPO.load(logs / "corrupt.zip")
    model = MURPPO.load(model_path(logs))
    with pytest.raises(ValueError, match="plain.txt is a file"):
        model.export_uav_policies(logs / "plain.txt")
    with pytest.raises(ValueError, match="five_uavs holds uav_3.pt and uav_4.pt, which a team of 3 does not write"):
        model.export_uav_policies(logs / "five_uavs")
    assert checksums(logs) == before


def test_an_exported_file_refuses_observations_predict_refuses(saved_run, tmp_path):
    """The deployed TorchScript file checks what ``predict`` checks: the width, finiteness and the [0, 1] bounds."""
    import torch as th

    model = MURPPO.load(model_path(saved_run))
    actor = th.jit.load(str(model.export_uav_policies(tmp_path / "deploy")[0]))
    width = model.observation_space.shape[0]
    observation = th.full((width,), 0.5)
    assert actor(observation).shape == (2,) and actor(observation.expand(4, width)).shape == (4, 2)
    assert actor(th.zeros(width)).shape == actor(th.ones(width)).shape == (2,)  # the bounds themselves are inside
    for bad, expected in [(th.full((width - 1,), 0.5), rf"an observation of {width} floats.*got shape \[{width - 1}\]"),
                          (th.full((2, 3, width), 0.5), r"got shape \[2, 3, "),
                          (th.where(th.arange(width) == 2, 512.0, observation), r"bounds, \[0, 1\]"),
                          (th.where(th.arange(width) == 2, -0.25, observation), r"bounds, \[0, 1\]"),
                          (th.where(th.arange(width) == 2, float("nan"), observation), "a finite number")]:
        with pytest.raises(th.jit.Error, match=expected):
            actor(bad)


def test_a_failed_save_leaves_the_old_model_loadable(saved_run, tmp_path, monkeypatch):
    """A full disk simulated by a failing zip writer: the old file survives whole, and no partial file stays."""
    target = tmp_path / "model.zip"
    model = MURPPO.load(model_path(saved_run))
    model.save(target)
    before = target.read_bytes()

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("zipfile.ZipFile.writestr", full_disk)
    with pytest.raises(OSError, match="No space left"):
        model.save(target)
    monkeypatch.undo()
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["model.zip"]
    MURPPO.load(target)


def test_a_non_finite_update_stops_training_with_the_last_good_model(tmp_path, monkeypatch, capsys):
    """A NaN loss or gradient would leave NaN weights: the update is undone, training stops non-zero, and the
    model saved is the one from before that update (it still acts)."""
    from sb3_murppo.murppo.murppo import MURPPO as Algorithm

    update = Algorithm._update
    calls = []

    def poisoned(self):
        update(self)
        calls.append(1)
        if len(calls) == 2:  # the second update goes wrong
            with th.no_grad():
                next(iter(self.policy.parameters())).fill_(float("nan"))

    import torch as th

    monkeypatch.setattr(Algorithm, "_update", poisoned)
    code = train.main(["--algo", "murppo", "--scenario", "easy", "-n", "3600", "--seed", "0", "-f", str(tmp_path),
                       "--eval-freq", "-1", "--verbose", "0", "--env-kwargs", "max_steps:20", "-params", "n_steps:20"])
    err = capsys.readouterr().err
    assert code == 1 and "left non-finite parameters" in err and "that model is saved to" in err
    model = MURPPO.load(tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip")
    assert all(th.isfinite(p).all() for p in model.policy.parameters())
    assert len(calls) == 2  # it stopped at the broken update


def test_runs_started_together_claim_distinct_folders(tmp_path):
    from sb3_murppo.zoo import TeamExperimentManager

    args = train.build_parser().parse_args(["--algo", "murppo"])

    def manager():
        return TeamExperimentManager(args, "murppo", "RadiationSearch-v0", str(tmp_path), "", 600, -1, 1, -1, None,
                                     None, None, "", False, None, None, 1, None, 1, "tpe", "median", None, seed=0,
                                     verbose=0)

    first, second = manager(), manager()  # both built before either trains: rl-zoo3 alone gave both id 1
    assert first.save_path != second.save_path
    assert Path(first.save_path).is_dir() and Path(second.save_path).is_dir()


def test_a_yaml_callback_is_built_once_and_trains(tmp_path, monkeypatch):
    """The callback check builds the YAML's callbacks with rl-zoo3's reader and hands those to training: a
    constructor runs once (its side effects, a file or a connection it opens, with it)."""
    (tmp_path / "counted_callback.py").write_text(
        "from stable_baselines3.common.callbacks import BaseCallback\n"
        "BUILT = []\n"
        "class CountedCallback(BaseCallback):\n"
        "    def __init__(self, tag):\n"
        "        super().__init__()\n"
        "        BUILT.append(self)\n"
        "        self.tag = tag\n"
        "    def _on_step(self):\n"
        "        return True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    config = tmp_path / "counted.yml"
    config.write_text("default:\n  policy: MlpPolicy\n  n_timesteps: 240\n  n_steps: 20\n  batch_size: 60\n"
                      "  callback:\n"
                      "    - counted_callback.CountedCallback:\n        tag: once\n")
    code = train.main(["--algo", "murppo", "-conf", str(config), "--env-kwargs", "max_steps:20", "--seed", "0",
                       "-f", str(tmp_path / "logs"), "--eval-freq", "-1", "--verbose", "0"])
    import counted_callback

    assert code == 0 and len(counted_callback.BUILT) == 1
    assert counted_callback.BUILT[0].tag == "once" and counted_callback.BUILT[0].n_calls > 0


def test_a_signal_during_a_save_waits_for_the_save(tmp_path):
    import os
    import signal

    from sb3_murppo.common.files import atomic_write

    def write(partial: Path) -> None:
        partial.write_text("first half ")
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the save
        with open(partial, "a") as f:
            f.write("second half")

    with pytest.raises(KeyboardInterrupt, match="the save finished first"):
        atomic_write(tmp_path / "model.txt", write)
    assert (tmp_path / "model.txt").read_text() == "first half second half"
    assert not list(tmp_path.glob(".*partial*"))


def test_a_save_keeps_a_link_and_writes_a_pipe_in_place(tmp_path):
    import os
    import threading

    from sb3_murppo.common.files import atomic_write

    (tmp_path / "real.json").write_text("old")
    (tmp_path / "link.json").symlink_to("real.json")
    atomic_write(tmp_path / "link.json", lambda partial: partial.write_text("new"))
    assert (tmp_path / "link.json").is_symlink() and (tmp_path / "real.json").read_text() == "new"
    pipe = tmp_path / "pipe"  # as /dev/stdout in a shell pipeline: replacing it would leave a file there
    os.mkfifo(pipe)
    received = []
    reader = threading.Thread(target=lambda: received.append(pipe.read_text()))
    reader.start()
    atomic_write(pipe, lambda target: target.write_text("streamed"))
    reader.join(timeout=10)
    assert received == ["streamed"] and not pipe.is_file()
    assert sorted(path.name for path in tmp_path.iterdir()) == ["link.json", "pipe", "real.json"]


def test_enjoy_writes_its_json_to_a_pipe(saved_run, tmp_path):
    import json
    import os
    import threading

    pipe = tmp_path / "pipe"  # enjoy.py --json /dev/stdout | jq ...: the folder check looked at /proc/<pid>/fd
    os.mkfifo(pipe)
    received = []
    reader = threading.Thread(target=lambda: received.append(pipe.read_text()))
    reader.start()
    assert enjoy.main(["-f", str(saved_run), "--no-render", "--n-episodes", "1", "--json", str(pipe)]) == 0
    reader.join(timeout=10)
    assert json.loads(received[0])["algo"] == "murppo" and received[0].endswith("}\n") and not pipe.is_file()


def test_a_failed_final_save_keeps_the_run_folder(tmp_path, monkeypatch, capsys):
    import errno

    from sb3_murppo.zoo import TeamExperimentManager

    def full_disk(self, model):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(TeamExperimentManager, "save_trained_model", full_disk)
    code = train.main(["--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
                       "--eval-freq", "-1", "--verbose", "0", "--env-kwargs", "max_steps:20"])
    err = capsys.readouterr().err
    assert code == 1 and "No space left on device" in err and "is kept" in err
    assert (tmp_path / "murppo" / "RadiationSearch-v0_1" / "monitor.csv").is_file()


NUMERIC_FIELDS = [f.name for f in dataclasses.fields(envs.RadiationSearchConfig)
                  if f.type in ("float", "int", "float | None")]


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("name", NUMERIC_FIELDS)
def test_every_config_number_must_be_finite(name, value):
    """No field takes a non-finite value silently (a team that never detects, NaN rewards)."""
    with pytest.raises(ValueError) as error:
        envs.make_config(**{name: value})
    message = str(error.value)
    assert f"RadiationSearchConfig.{name}=" in message and "\n" not in message, message


@pytest.mark.parametrize("value", ["abc", True, None], ids=["word", "bool", "None"])
def test_a_config_number_of_another_type_is_refused_with_its_range(value):
    """A word, a switch or None for a number field is refused with the field's allowed range, the text its range
    check gives (envs.config.NUMBER_FIELDS_ALLOWED), not only "a number"."""
    from envs.config import NUMBER_FIELDS_ALLOWED

    assert set(NUMBER_FIELDS_ALLOWED) == set(NUMERIC_FIELDS)
    for name in NUMERIC_FIELDS:
        if value is None and name in ("beam_half_angle", "reward_d_max"):
            continue  # None is their default's stand-in
        with pytest.raises(ValueError) as error:
            envs.make_config(**{name: value})
        assert str(error.value) == f"RadiationSearchConfig.{name}={value!r} is invalid: {NUMBER_FIELDS_ALLOWED[name]}"


def test_numpy_scalars_are_config_values_like_pythons():
    """A sweep's numpy scalars (``np.int64`` from ``np.arange``, ``np.float32``, ``np.bool_``) give the config
    that the same Python values give, held as Python's types; a numpy float is still no integer."""
    numpy_values = {"max_steps": np.int64(40), "n_uavs": np.int32(4), "city_seed": np.uint8(3),
                    "d_max": np.float32(150.5), "track_sensing_table": np.bool_(False)}
    config = envs.make_config(**numpy_values)
    assert config == envs.make_config(**{name: value.item() for name, value in numpy_values.items()})
    assert all(type(getattr(config, name)) is type(value.item()) for name, value in numpy_values.items())
    with pytest.raises(ValueError, match=r"^RadiationSearchConfig.max_steps=5.0 is invalid: an integer >= 1$"):
        envs.make_config(max_steps=np.float64(5))


CONFIG_PROBE_VALUES = [0, -1, 1, 2, 0.5, -0.5, 10**9, float("nan"), float("inf"), float("-inf"), "abc", None, True,
                       (1, 2), [], {}]
"""Values of every kind and size, given to every config field in turn."""


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(envs.RadiationSearchConfig)
                                  if f.name != "extra"])
def test_every_config_field_refuses_by_name_or_steps_finite_episodes(name):
    """Each field, given each probe value, is refused in one line that names it, or makes an env whose
    episode steps with finite rewards, perception rewards in their range and observations inside the
    observation space (no TypeError from deep in the world, no silent overflow)."""
    refused = accepted = 0
    for value in CONFIG_PROBE_VALUES:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", RuntimeWarning)  # an overflow is not an answer
                warnings.filterwarnings("ignore", "n_uavs=", UserWarning)
                env = envs.RadiationSearchEnv(**{name: value})
                observations, _ = env.reset(seed=0)
                for agent in env.agents:
                    env.action_space(agent).seed(0)
                for _ in range(3):
                    actions = {agent: env.action_space(agent).sample() for agent in env.agents}
                    observations, rewards, _, _, infos = env.step(actions)
                    assert all(np.isfinite(reward) for reward in rewards.values()), (name, value, rewards)
                    # R(d̂) in [0, r_p] per emitter (docs/model.md §7.1), however far ranging reads
                    most = env.config.r_perception * env.config.n_sources
                    assert all(0.0 <= info["components"]["perception"] <= most for info in infos.values()), (
                        name, value, infos)
                    assert all(env.observation_space(agent).contains(obs) for agent, obs in observations.items()), (
                        name, value, observations)
                    if not env.agents:
                        break
            accepted += 1
        except ValueError as error:
            message = str(error)
            assert name in message and "\n" not in message, (name, value, message)
            refused += 1
    assert refused >= 1 and refused + accepted == len(CONFIG_PROBE_VALUES)


ALGORITHM_ARGUMENTS_LEFT_OUT = ("self", "policy", "env", "seed", "device", "tensorboard_log", "verbose",
                                "_init_setup_model")
"""Constructor arguments the audit below leaves to SB3 (device, logging) or to the test (the seed)."""


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["murppo", "ippo", "mappo", "maa2c"])
def test_every_algorithm_argument_refuses_by_name_or_trains(algo):
    """Each constructor argument, given each probe value, is refused in one line that names it, or makes a
    model that trains one update to finite parameters: no TypeError or assertion from SB3, no truth value
    taken from a string. (10⁹ rollout steps or epochs are left out: a real request whose cost is its size.)"""
    import inspect

    import torch as th

    from sb3_murppo import ALGOS

    algorithm = ALGOS[algo]
    signature = inspect.signature(algorithm.__init__)
    names = [name for name, parameter in signature.parameters.items()
             if name not in ALGORITHM_ARGUMENTS_LEFT_OUT and parameter.kind is not parameter.VAR_KEYWORD]
    base = {"n_steps": 10} if algo == "maa2c" else {"n_steps": 10, "batch_size": 10, "n_epochs": 1}
    refused = 0
    for name in names:
        for value in CONFIG_PROBE_VALUES:
            if name in ("n_steps", "n_epochs") and value == 10**9:
                continue
            env = envs.make_vec_env(n_envs=1, seed=0, **{**TINY_ENV, "max_steps": 10})
            try:
                model = algorithm("MlpPolicy", env, seed=0, **{**base, name: value})
            except ValueError as error:
                message = str(error)
                assert name in message and "\n" not in message, (name, value, message)
                refused += 1
                continue
            default = signature.parameters[name].default
            # a switch takes True or False only, and a number neither a word, a container nor None
            assert not isinstance(default, bool) or isinstance(value, bool), (name, value, "taken as a switch")
            none_allowed = "None" in str(signature.parameters[name].annotation)  # a default's stand-in
            assert isinstance(default, bool) or not isinstance(default, (int, float)) or not isinstance(
                value, (str, tuple, list, dict)) and (value is not None or none_allowed), (name, value,
                                                                                            "taken as a number")
            model.learn(20)
            assert all(th.isfinite(p).all() for p in model.policy.parameters()), (name, value)
    assert refused > len(names)


@pytest.mark.parametrize("flag", ["--num-threads 0", "--num-threads -2"])
@pytest.mark.parametrize("script", ["evaluate", "compare"])
def test_batch_commands_check_their_thread_count(script, flag, capsys):
    from tests.conftest import load_script

    arguments = ["random", "--out", "unused"] if script == "evaluate" else ["--out", "unused"]
    with pytest.raises(SystemExit) as done:
        load_script(script).main([*arguments, *flag.split()])
    assert done.value.code == 2 and flag in capsys.readouterr().err


@pytest.mark.parametrize("recurrent", [False, True], ids=["feedforward", "recurrent"])
def test_predict_refuses_a_non_finite_or_unscaled_observation(recurrent):
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV)
    kwargs = {"policy_kwargs": {"memory_size": 4}, "sequence_length": 10} if recurrent else {}
    for model in (MURPPO("MlpGruPolicy" if recurrent else "MlpPolicy", venv, n_steps=20, batch_size=20, **kwargs),
                  MAPPO("MlpPolicy", venv, n_steps=20, batch_size=20)):
        if recurrent and isinstance(model, MAPPO):
            continue
        obs = venv.reset()
        obs[1, 2] = np.nan
        with pytest.raises(ValueError, match=r"non-finite value at index \[1, 2\]"):
            model.predict(obs, deterministic=True)
        obs[1, 2] = 512.0  # a field left unscaled (metres)
        with pytest.raises(ValueError, match=r"holds 512 at index \[1, 2\], outside the observation space's \[0, 1\]"):
            model.predict(obs, deterministic=True)
        obs[1, 2] = -0.25
        with pytest.raises(ValueError, match=r"holds -0.25 at index \[1, 2\]"):
            model.predict(obs, deterministic=True)
        obs[1, 2] = 1.0  # the bound itself is inside
        model.predict(obs, deterministic=True)
        with pytest.raises(ValueError, match=r"holds 2 at index \[4\]"):
            model.predict(np.where(np.arange(obs.shape[1]) == 4, 2.0, obs[0]).astype(np.float32))
        obs[1, 2] = 0.5
        model.predict(obs, deterministic=True)  # finite and inside again: it acts


def test_an_experiment_stops_on_ctrl_c_with_one_line(capsys):
    from sb3_murppo.scripts.help import run_command

    def interrupted():
        raise KeyboardInterrupt

    assert run_command(interrupted, "reference_rates.py") == 130
    assert capsys.readouterr().err.strip() == "reference_rates.py: interrupted; nothing was written"
    assert run_command(lambda: None, "x") == 0


def test_sigterm_stops_an_optimization_with_its_report(tmp_path, capsys):
    """rl-zoo3 writes the study's report when the optimization is interrupted; SIGTERM now interrupts it too."""
    import os
    import signal

    class Manager:  # rl-zoo3's hyperparameters_optimization: trials, then the report, also after a Ctrl-C
        log_path = str(tmp_path)
        reported = False

        def hyperparameters_optimization(self):
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                raise AssertionError("SIGTERM did not interrupt the trials")
            except KeyboardInterrupt:
                pass
            self.reported = True

    class EarlyManager(Manager):  # interrupted before any trial finished: rl-zoo3 then reads a best trial
        def hyperparameters_optimization(self):
            super().hyperparameters_optimization()
            raise ValueError("No trials are completed yet.")

    previous = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    try:
        manager = Manager()
        assert train.optimize(manager) == 130 and manager.reported
        assert "the study's report of the finished trials" in capsys.readouterr().err
        assert train.optimize(EarlyManager()) == 130
        assert "before any trial finished" in capsys.readouterr().err
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])


def test_an_export_whose_manifest_cannot_be_written_writes_no_file(saved_run, tmp_path):
    """The manifest's text is made before any file: a numpy option is written as a number, an object JSON
    cannot hold is refused in one line with the folder left empty."""
    import json

    import numpy as np

    model = MURPPO.load(model_path(saved_run))
    model.export_uav_policies(tmp_path / "numpy", env_kwargs={"approach_shaping": np.float32(30.0)})
    assert json.loads((tmp_path / "numpy" / "manifest.json").read_text())["env_kwargs"] == {"approach_shaping": 30.0}
    with pytest.raises(ValueError, match="manifest.json cannot hold a value of type object"):
        model.export_uav_policies(tmp_path / "object", env_kwargs={"approach_shaping": object()})
    assert not (tmp_path / "object").exists()
