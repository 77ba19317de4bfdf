"""Model files read without unpickling: SB3's pickled values rebuilt from their plain attributes, payloads
refused (docs/development.md, "Security"; README "Security")."""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch as th

import envs
from envs.config import observation_defaults
from sb3_murppo import ALGOS, MAPPO, MURPPO
from sb3_murppo.common.model_files.model_file import ModelFile, UnsafeModelFile
from sb3_murppo.evaluation import protocol
from tests.conftest import ROOT, TINY_ENV

COMMITTED = [ROOT / "docs/results" / path for path in (
    "paper-memory/models/murppo-learned_seed0.zip", "paper-ippo-learned/models/ippo-learned_seed0.zip",
    "paper-mappo-learned/models/mappo-learned_seed0.zip", "paper-maa2c-learned/models/maa2c-learned_seed0.zip")]


class Payload:
    """Unpickling this creates ``marker``: what a malicious file would do instead."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def rewrite(source: Path, target: Path, **entries: bytes) -> Path:
    """A copy of the zip ``source`` with some entries replaced."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for name in old.namelist():
            new.writestr(name, entries.get(name.replace(".", "_"), old.read(name)))
    return target


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("models")
    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    model = MURPPO("MlpPolicy", venv, n_steps=20, batch_size=40, n_epochs=1, seed=0,
                   learning_rate=lambda progress: 3e-4 * progress)  # a schedule SB3 can only pickle
    model.learn(120)
    model.save(folder / "murppo.zip")
    mappo = MAPPO("MlpPolicy", venv, n_steps=20, batch_size=40, n_epochs=1, seed=0)
    mappo.save(folder / "mappo.zip")
    return folder


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: p.parent.parent.name)
def test_committed_models_load_without_unpickling_and_act_as_before(path):
    algorithm = ALGOS[protocol.saved_algorithm(str(path))]
    safe, trusted = algorithm.load(path), algorithm.load(path, trust=True)
    obs = np.random.default_rng(0).random((safe.n_uavs * 5, safe.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(safe.predict(obs, deterministic=True)[0], trusted.predict(obs, deterministic=True)[0])
    for (name, a), b in zip(safe.policy.state_dict().items(), trusted.policy.state_dict().values()):
        assert th.equal(a, b), name
    assert safe.lr_schedule(0.3) == trusted.lr_schedule(0.3)
    assert safe.observation_space == trusted.observation_space and safe.action_space == trusted.action_space


def test_files_naming_former_modules_read_as_the_current_ones():
    """The committed MAPPO file names its policy by the module of sb3-murppo <= 0.1.0; it loads (the test
    above) because the reader maps the former module to the current one."""
    from sb3_murppo.common.centralized.policies import SharedActorCentralCriticPolicy

    model_file = ModelFile(COMMITTED[2])
    assert model_file.raw["policy_class"]["__module__"] == "sb3_murppo.common.team_policies"
    assert model_file.class_module("policy_class") == SharedActorCentralCriticPolicy.__module__
    assert model_file.class_objects(MAPPO)["policy_class"] is SharedActorCentralCriticPolicy


def test_a_pickled_value_in_data_is_never_run(saved, tmp_path):
    marker = tmp_path / "ran"
    payload = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    data = json.loads(zipfile.ZipFile(saved / "mappo.zip").read("data"))
    # a payload in a value the reader rebuilds from its attributes: the payload is ignored
    tampered = {**data, "clip_range": {**data["clip_range"], ":serialized:": payload}}
    quiet = rewrite(saved / "mappo.zip", tmp_path / "quiet.zip", data=json.dumps(tampered).encode())
    assert MAPPO.load(quiet).clip_range(1.0) == 0.2 and not marker.exists()
    # a payload under a key no rule rebuilds: refused, naming trust=True
    data["innocent_looking"] = {":type:": "<class 'builtins.object'>",
                                ":serialized:": payload}
    loud = rewrite(saved / "mappo.zip", tmp_path / "loud.zip", data=json.dumps(data).encode())
    with pytest.raises(UnsafeModelFile, match="innocent_looking.*trust=True") as error:
        MAPPO.load(loud)
    assert "\n" not in str(error.value) and not marker.exists()
    MAPPO.load(loud, trust=True)  # the payload is real: trusting the file runs it
    assert marker.exists()


def test_a_schedule_saved_as_a_function_needs_trust(saved):
    """A lambda learning rate exists only as pickled code: no rule rebuilds it."""
    with pytest.raises(UnsafeModelFile, match="learning_rate"):
        MURPPO.load(saved / "murppo.zip")
    assert MURPPO.load(saved / "murppo.zip", trust=True).learning_rate(1.0) == pytest.approx(3e-4)


@pytest.mark.parametrize("entry", ["policy.pth", "pytorch_variables.pth"])
def test_a_pickled_object_among_the_weights_is_refused(saved, tmp_path, entry):
    marker = tmp_path / "ran"
    buffer = io.BytesIO()
    th.save({"weight": Payload(marker)}, buffer)
    bad = rewrite(saved / "mappo.zip", tmp_path / "bad.zip", **{entry.replace(".", "_"): buffer.getvalue()})
    with pytest.raises(UnsafeModelFile, match="weights hold more than tensors"):
        MAPPO.load(bad, trust=True)  # torch refuses it whatever the data's trust
    assert not marker.exists()


def test_damaged_files_get_one_line_naming_the_file(saved, tmp_path):
    whole = (saved / "mappo.zip").read_bytes()
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(whole[: len(whole) // 2])
    no_data = rewrite(saved / "mappo.zip", tmp_path / "no_data.zip")
    with zipfile.ZipFile(no_data, "w") as archive:
        archive.writestr("policy.pth", b"")
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"not a zip at all")
    for path, expected in ((truncated, "is not a readable MAPPO model file"), (no_data, "no .data. entry"),
                           (garbage, "corrupt or not an SB3 zip")):
        with pytest.raises(ValueError, match=expected) as error:
            MAPPO.load(path)
        assert str(path) in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(FileNotFoundError, match="no MAPPO model file"):
        MAPPO.load(tmp_path / "missing.zip")


def test_the_reader_gives_what_the_commands_need_without_loading(saved):
    model_file = ModelFile(saved / "murppo.zip")
    assert model_file.algorithm == "murppo" and model_file.team_size == 3
    assert model_file.observation_shape == (9,)
    assert model_file.observation_kwargs == observation_defaults()
    assert model_file.num_timesteps >= 120
    assert protocol.saved_team_size(str(saved / "mappo.zip")) == 3
    assert protocol.saved_algorithm(str(saved / "mappo.zip")) == "mappo"


def test_rl_zoo_and_sb3_schedules_are_rebuilt_exactly(tmp_path):
    from rl_zoo3.utils import SimpleLinearSchedule
    from stable_baselines3.common.utils import LinearSchedule

    venv = envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV)
    model = MURPPO("MlpPolicy", venv, n_steps=20, batch_size=40, n_epochs=1, seed=0,
                   learning_rate=SimpleLinearSchedule(3e-4), critic_learning_rate=SimpleLinearSchedule(5e-4),
                   clip_range=LinearSchedule(0.3, 0.1, 0.5))
    model.save(tmp_path / "scheduled.zip")
    safe, trusted = MURPPO.load(tmp_path / "scheduled.zip"), MURPPO.load(tmp_path / "scheduled.zip", trust=True)
    for progress in (1.0, 0.7, 0.31, 0.0):
        assert safe.lr_schedule(progress) == trusted.lr_schedule(progress)
        assert safe.clip_range(progress) == trusted.clip_range(progress)
        assert safe.learning_rate(progress) == trusted.learning_rate(progress)
        assert safe.critic_learning_rate(progress) == trusted.critic_learning_rate(progress)


def test_a_run_config_is_read_without_building_python_objects(tmp_path):
    from sb3_murppo.common.model_files.model_file import read_run_config

    config = tmp_path / "config.yml"
    config.write_text("!!python/object/apply:collections.OrderedDict\n- - - env_kwargs\n    - scenario: easy\n"
                      "  - - n_envs\n    - 4\n")
    assert read_run_config(config) == {"env_kwargs": {"scenario": "easy"}, "n_envs": 4}
    config.write_text("!!python/object/apply:collections.OrderedDict\n- - - env_kwargs\n    - patrol_zone: "
                      "!!python/tuple [0, 0, 10, 10]\n")
    assert read_run_config(config) == {"env_kwargs": {"patrol_zone": (0, 0, 10, 10)}}
    marker = tmp_path / "ran"
    config.write_text(f"!!python/object/apply:pathlib.Path.touch\n- !!python/object/apply:pathlib.Path ['{marker}']\n")
    with pytest.raises(ValueError, match="not a readable run config"):
        read_run_config(config)
    assert not marker.exists()


def test_negative_counters_are_refused(saved, tmp_path):
    data = json.loads(zipfile.ZipFile(saved / "mappo.zip").read("data"))
    data["num_timesteps"] = -999
    edited = rewrite(saved / "mappo.zip", tmp_path / "edited.zip", data=json.dumps(data).encode())
    with pytest.raises(ValueError, match="num_timesteps=-999 is invalid"):
        MAPPO.load(edited)


def test_a_file_saved_before_n_sectors_plays_as_an_eight_sector_model(tmp_path, capsys):
    """The committed learned MURPPO records only scan_memory: it loads, checks and replays as n_sectors = 8."""
    import shutil

    from sb3_murppo.common.model_files.model_file import check_observation_shape
    from sb3_murppo.scripts import enjoy

    path = COMMITTED[0]
    assert ModelFile(path).raw["observation_kwargs"] == {"scan_memory": 0.97}
    assert ModelFile(path).observation_kwargs == {**observation_defaults(), "scan_memory": 0.97}
    venv = envs.make_vec_env(n_envs=1, seed=0, scan_memory=0.97)
    model = MURPPO.load(path, env=venv)
    assert model.observation_kwargs == {**observation_defaults(), "scan_memory": 0.97}
    check_observation_shape(path, (17,), {"scan_memory": 0.97}, (17,), venv.config.observation_kwargs())
    with pytest.raises(ValueError, match="n_sectors"):
        check_observation_shape(path, (25,), {"scan_memory": 0.97}, (25,), {"scan_memory": 0.97, "n_sectors": 16})
    run = tmp_path / "logs" / "murppo" / "RadiationSearch-v0_1"
    run.mkdir(parents=True)
    shutil.copy(path, run / "RadiationSearch-v0.zip")
    assert enjoy.main(["--algo", "murppo", "-f", str(tmp_path / "logs"), "--n-episodes", "2", "--no-render"]) == 0
    assert "murppo: mean localization rate" in capsys.readouterr().out


def test_a_model_file_records_the_scenario_it_trained_on(tmp_path):
    """``training_scenario`` is saved with the model (``enjoy.py --model`` replays on it); a committed file saved
    before it was recorded reads None, and a continued run records the scenario it continued on."""
    model = MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, scenario="hard", max_steps=20), n_steps=20,
                   batch_size=20)
    model.save(tmp_path / "hard.zip")
    assert ModelFile(tmp_path / "hard.zip").scenario == "hard"
    assert MURPPO.load(tmp_path / "hard.zip").training_scenario == "hard"
    continued = MURPPO.load(tmp_path / "hard.zip", env=envs.make_vec_env(n_envs=1, seed=0, scenario="easy",
                                                                          max_steps=20))
    continued.save(tmp_path / "easy.zip")
    assert ModelFile(tmp_path / "easy.zip").scenario == "easy"
    assert ModelFile(COMMITTED[0]).scenario is None
