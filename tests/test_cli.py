"""train.py and enjoy.py as a user runs them, in subprocesses (rl-zoo3's tests/test_train.py style).

The two regression runs guard learning in CI; their thresholds were measured with the
commands in docs/development.md ("CI regression runs") on several seeds, so that a machine whose trained bits
differ still clears them.
"""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every test here runs the command lines in real processes

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"}


def run(script: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / script), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=ENV)


def run_ok(script: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    result = run(script, *args, timeout=timeout)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def enjoy_json(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / f"metrics_{len(list(tmp_path.glob('metrics_*')))}.json"
    run_ok("enjoy.py", "--no-render", "--json", str(out), *args)
    return json.loads(out.read_text())


# ------------------------------------------------------------ regression runs
def test_regression_murppo_learns_on_easy(tmp_path):
    """A learning guard: the trained team against its own untrained policy on the same episodes.

    Two train.py runs with the same seed and budget (easy, 200 episodes, the learned configuration with 4
    copies and minibatches of 100): one learns, one has its learning rates at 0, so its networks stay the
    untrained ones. Greedy actions (enjoy.py's default) on the same 20 episodes. A broken update cannot pass:
    with learning disabled the two policies are the same and the margin is exactly 0. Measured on the 2-core
    AVX-512 machine: trained 0.934, 0.917, 0.502, 0.915, 0.917 on seeds 0-4, learning disabled 0.061, 0.045,
    0.000 on seeds 0-2 (docs/development.md, "CI regression runs"); asserted margin 0.3. The archived
    from-scratch configuration this test trained before cleared it on seed 0 only (0.932 against 0.371;
    seeds 1 and 2: margins 0.15 and 0.11).
    """
    common = ("--algo", "murppo", "--scenario", "easy", "-n", "60000", "--seed", "0", "--eval-freq", "-1",
              "--verbose", "0", "-conf", str(ROOT / "hyperparams" / "learned" / "murppo.yml"),
              "-params", "n_envs:4", "batch_size:100")
    run_ok("train.py", *common, "-f", str(tmp_path / "trained"))
    run_ok("train.py", *common, "learning_rate:0.0", "critic_learning_rate:0.0", "-f", str(tmp_path / "frozen"))
    scores = {name: enjoy_json(tmp_path, "--algo", "murppo", "-f", str(tmp_path / name), "--n-episodes", "20",
                               "--seed", "100")["localization_rate"] for name in ("trained", "frozen")}
    assert scores["trained"] > scores["frozen"] + 0.3, scores


def test_regression_mappo_beats_random_on_easy(tmp_path):
    """MAPPO's learning guard: its learned configuration (4 copies) trained on easy for 200 episodes against the
    random policy on the same 20 episodes, greedy. An untrained MAPPO scores as random does (learning rates at 0:
    0.000-0.010 on seeds 0-2), so a broken update cannot pass. Measured on the 2-core AVX-512 machine, seeds 0-2:
    trained 0.772, 0.667, 0.585 (seeds 3, 4: 0.864, 0.579); random 0.0015 (docs/development.md, "CI regression
    runs"); asserted margin 0.3.
    The paper's configuration learns too little in 200 episodes for a guard: 0.017-0.167 over seeds 0-3 there,
    and its trained bits (so its score) differ from machine to machine.
    """
    run_ok("train.py", "--algo", "mappo", "--scenario", "easy", "-n", "60000", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--verbose", "0", "-conf", str(ROOT / "hyperparams" / "learned" / "mappo.yml"))
    learned = enjoy_json(tmp_path, "--algo", "mappo", "-f", str(tmp_path), "--n-episodes", "20", "--seed", "100")
    random = enjoy_json(tmp_path, "--algo", "random", "--scenario", "easy", "--n-episodes", "20", "--seed", "100")
    assert learned["localization_rate"] > random["localization_rate"] + 0.3, (learned["localization_rate"],
                                                                              random["localization_rate"])


# ------------------------------------------------------------------- train.py
@pytest.mark.parametrize("algo", ["murppo", "ippo", "mappo", "maa2c"])
def test_train_layout_and_eval(algo, tmp_path):
    run_ok("train.py", "--algo", algo, "--scenario", "easy", "-n", "1800", "--seed", "1", "-f", str(tmp_path),
           "--eval-freq", "1200", "--eval-episodes", "1", "--save-freq", "1200", "--verbose", "0",
           "--env-kwargs", "max_steps:50")
    run_dir = tmp_path / algo / "RadiationSearch-v0_1"
    assert (run_dir / "RadiationSearch-v0.zip").is_file()
    assert (run_dir / "best_model.zip").is_file()
    assert (run_dir / "evaluations.npz").is_file()
    assert list(run_dir.glob("rl_model_*_steps.zip"))
    config = (run_dir / "RadiationSearch-v0" / "config.yml").read_text()
    assert "scenario: easy" in config and "max_steps: 50" in config
    assert (run_dir / "RadiationSearch-v0" / "args.yml").is_file()


def test_train_continue_with_i(tmp_path):
    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "1200", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--verbose", "0")
    first = tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip"
    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "-i", str(first), "--verbose", "0")
    assert (tmp_path / "murppo" / "RadiationSearch-v0_2" / "RadiationSearch-v0.zip").is_file()
    assert first.is_file()


def test_optimize_two_tiny_trials(tmp_path):
    result = run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "1200", "--seed", "0", "-f",
                    str(tmp_path), "-optimize", "--n-trials", "2", "--n-evaluations", "1", "--eval-episodes", "1",
                    "--n-startup-trials", "1", "--verbose", "1", "--env-kwargs", "max_steps:20")
    assert "Number of finished trials:  2" in result.stdout  # rl-zoo3 prints two spaces
    assert list((tmp_path / "murppo").glob("report_*.csv"))


def test_two_workers_share_one_journal_study(tmp_path):
    """Two ``train.py -optimize`` workers with the same ``--seed`` on one journal file: four distinct trials,
    two sampler seeds, and each value the mean of its objective batches."""
    import optuna

    journal = str(tmp_path / "study.log")
    command = ["--algo", "murppo", "--scenario", "easy", "-n", "1200", "--seed", "0", "-optimize", "--n-trials",
               "2", "--n-evaluations", "1", "--eval-episodes", "2", "--sampler", "random", "--verbose", "1",
               "--env-kwargs", "max_steps:20", "--storage", journal, "--study-name", "shared"]
    workers = [subprocess.Popen([sys.executable, str(ROOT / "train.py"), *command, "-f", str(tmp_path / f"w{i}")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=ENV)
               for i in range(2)]
    for worker in workers:
        out, err = worker.communicate(timeout=600)
        assert worker.returncode == 0, out[-2000:] + err[-2000:]
    study = optuna.load_study(study_name="shared", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(journal)))
    trials = study.trials
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 4  # no trial drawn twice
    assert len({t.user_attrs["sampler_seed"] for t in trials}) == 2  # one sampler seed per worker
    assert len({t.user_attrs["worker"] for t in trials}) == 2
    for t in trials:
        batches = t.user_attrs["objective_batch_rates"]
        assert len(batches) == 3 and t.value == pytest.approx(sum(batches) / 3)


def test_train_progress_and_tensorboard(tmp_path):
    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--progress", "-tb", str(tmp_path / "tb"), "--verbose", "0")
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))


@pytest.mark.parametrize("args, message", [
    (["--algo", "dqn"], "invalid choice: 'dqn'"),
    (["--scenario", "medium"], "invalid choice: 'medium'"),
    (["--env-kwargs", "n_drones:4"], "n_drones"),
    (["--env-kwargs", "n_uavs:0"], "n_uavs"),
])
def test_train_errors(args, message, tmp_path):
    result = run("train.py", "-f", str(tmp_path), *args)
    assert result.returncode == 2
    assert message in result.stderr
    assert not (tmp_path / "murppo").exists()


# ------------------------------------------------------------------- enjoy.py
def test_enjoy_reference_policies(tmp_path):
    oracle = enjoy_json(tmp_path, "--algo", "oracle", "--scenario", "easy", "--n-episodes", "3")
    random = enjoy_json(tmp_path, "--algo", "random", "--scenario", "easy", "--n-episodes", "3")
    assert oracle["localization_rate"] > 0.9 > random["localization_rate"]
    for key in ("localization_rate_per_episode", "localization_error", "first_localization_step", "team_reward",
                "uav_rewards"):
        assert key in oracle
    assert len(oracle["localization_rate_per_episode"]) == 3 and set(oracle["uav_rewards"]) == {
        "uav_0", "uav_1", "uav_2"}


def test_enjoy_records_a_gif_and_an_mp4(tmp_path):
    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--verbose", "0")
    gif = tmp_path / "replay.gif"
    result = run_ok("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "1", "--record", str(gif),
                    "--env-kwargs", "max_steps:10")
    assert f"Recorded 1 episode, 11 frames, to {gif}" in result.stdout
    import imageio.v3 as iio

    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == 11 and frames.shape[-1] in (3, 4)
    # all episodes scored, only --record-episodes of them (default 1) rendered
    result = run_ok("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "4", "--record", str(gif),
                    "--record-episodes", "2", "--env-kwargs", "max_steps:10")
    assert iio.imread(gif, index=None).shape[0] == 22 and "over 4 episodes" in result.stdout
    assert f"Recorded 2 episodes, 22 frames, to {gif}" in result.stdout
    result = run("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "2", "--record", str(gif),
                 "--record-episodes", "3")
    assert result.returncode == 2 and "--record-episodes 3: an integer from 1 to --n-episodes (2)" in result.stderr
    video = tmp_path / "replay.mp4"  # ffmpeg picks its format by the name's suffix
    run_ok("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "1", "--record", str(video),
           "--env-kwargs", "max_steps:10")
    assert iio.imread(video, index=None).shape[0] == 11
    assert [path.name for path in tmp_path.iterdir() if path.name.startswith(".")] == []  # no partial file left


def test_training_prints_one_line_per_log_interval(tmp_path):
    """--verbose 1 (the default): compact lines, no SB3 table; --verbose 2: SB3's tables and the full dump."""
    args = ("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "1800", "--seed", "0", "-f", str(tmp_path),
            "--eval-freq", "-1", "--no-progress", "--env-kwargs", "max_steps:20")
    compact = run_ok(*args).stdout
    lines = [line for line in compact.splitlines() if line.startswith("timesteps ")]
    assert len(lines) >= 2 and all("training rate" in line and "steps/s" in line for line in lines), compact
    assert "| rollout/" not in compact and "OrderedDict" not in compact
    assert "scenario': 'easy'" in compact  # the merged env options, not the YAML's scenario
    verbose = run_ok(*args, "--verbose", "2").stdout
    assert "| rollout/" in verbose and "timesteps 1," not in verbose


def test_the_training_summary_counts_one_episode_in_the_singular(tmp_path, capsys):
    from tests.conftest import load_script

    train = load_script("train")
    assert train.main(["-f", str(tmp_path), "--verbose", "0", "-n", "60", "--seed", "0", "--eval-freq", "-1",
                       "--eval-episodes", "1", "--env-kwargs", "max_steps:20"]) == 0
    out = capsys.readouterr().out
    assert "(fraction of steps, 1 episode, ε = 0, greedy actions" in out, out
    training = next(line for line in out.splitlines() if line.startswith("Training localization rate"))
    assert re.search(r"mean of the last (1 training episode|[0-9]+ training episodes),", training), training


def test_enjoy_missing_and_corrupt_model(tmp_path):
    result = run("enjoy.py", "--algo", "murppo", "-f", str(tmp_path / "nothing"), "--no-render")
    assert result.returncode == 2 and "no trained murppo model found" in result.stderr
    run_dir = tmp_path / "murppo" / "RadiationSearch-v0_1"
    run_dir.mkdir(parents=True)
    (run_dir / "RadiationSearch-v0.zip").write_bytes(b"not a model")
    result = run("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--no-render")
    assert result.returncode == 2 and "not a readable MURPPO model file" in result.stderr
    assert (run_dir / "RadiationSearch-v0.zip").read_bytes() == b"not a model"  # nothing saved is lost


def test_enjoy_team_size_mismatch(tmp_path):
    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--verbose", "0")
    result = run("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--no-render", "--env-kwargs", "n_uavs:4")
    assert result.returncode == 2 and "n_uavs=3" in result.stderr and "n_uavs=4" in result.stderr


def test_enjoy_replays_a_scan_memory_model_and_refuses_an_env_without_it(tmp_path):
    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--verbose", "0", "--env-kwargs", "scan_memory:0.9",
           "--hyperparams", "policy_kwargs:dict(relative_scan=True, relative_move=True)")
    metrics = enjoy_json(tmp_path, "--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "2")
    assert metrics["n_episodes"] == 2
    result = run("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--no-render", "--env-kwargs", "scan_memory:0")
    assert result.returncode == 2 and "scan_memory" in result.stderr.strip().splitlines()[-1]


def test_enjoy_export_writes_the_per_uav_files_and_plays_the_episodes_with_them(tmp_path):
    """``enjoy.py --export DIR`` writes ``uav_<i>.pt`` and ``manifest.json`` and scores the episodes with those
    files alone: the same metrics as the model's own replay (in-process: the scripts' ``main``)."""
    from sb3_murppo.scripts import enjoy, train

    assert train.main(["--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
                       "--eval-freq", "-1", "--verbose", "0", "--env-kwargs", "scan_memory:0.9"]) == 0
    replay = ["--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "3", "--no-render", "--json"]
    assert enjoy.main([*replay, str(tmp_path / "model.json")]) == 0
    deploy = tmp_path / "deploy"
    assert enjoy.main([*replay, str(tmp_path / "exported.json"), "--export", str(deploy)]) == 0
    model, exported = (json.loads((tmp_path / name).read_text()) for name in ("model.json", "exported.json"))
    assert sorted(p.name for p in deploy.iterdir()) == ["manifest.json", "uav_0.pt", "uav_1.pt", "uav_2.pt"]
    assert exported.pop("exported") == str(deploy)
    assert exported == model
    assert json.loads((deploy / "manifest.json").read_text())["observation_size"] == 17  # the scan memory's
    # the same run's file given by path, outside its run folder: the file's own scenario (easy) and options, the
    # same episodes and metrics
    bare = tmp_path / "elsewhere" / "model.zip"
    bare.parent.mkdir()
    shutil.copy(tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip", bare)
    assert enjoy.main(["--model", str(bare), "--n-episodes", "3", "--no-render", "--json",
                       str(tmp_path / "bare.json")]) == 0
    played = json.loads((tmp_path / "bare.json").read_text())
    metrics = ("localization_rate", "team_reward", "n_episodes", "episodes")
    assert {key: played[key] for key in metrics} == {key: model[key] for key in metrics}
    # the export folder given by --model: its files alone, on the scenario the manifest records, the same metrics
    manifest = json.loads((deploy / "manifest.json").read_text())
    assert manifest["training_scenario"] == "easy" and manifest["env_kwargs"]["scan_memory"] == 0.9  # the replay's
    from sb3_murppo.evaluation import protocol  # the folder's env, as the evaluation and enjoy.py build it

    assert protocol.model_env_kwargs(str(deploy)) == {**manifest["env_kwargs"], **manifest["observation_kwargs"]}
    assert protocol.saved_scenario(str(deploy)) == "easy" == protocol.saved_scenario(str(bare))
    assert enjoy.main(["--model", str(deploy), "--n-episodes", "3", "--no-render", "--json",
                       str(tmp_path / "folder.json")]) == 0
    played = json.loads((tmp_path / "folder.json").read_text())
    assert played["mode"] == "greedy" and {key: played[key] for key in metrics} == {key: model[key] for key in metrics}


def test_enjoy_model_reads_the_algorithm_and_team_from_the_file(tmp_path, capsys):
    """``enjoy.py --model PATH`` without ``--algo``: a MAPPO file of a team of 4 plays as MAPPO with 4 UAVs."""
    import envs
    from sb3_murppo import MAPPO
    from sb3_murppo.scripts import enjoy
    from tests.conftest import TINY_ENV

    path = tmp_path / "mappo_four.zip"
    MAPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **{**TINY_ENV, "n_uavs": 4}), n_steps=20,
          batch_size=20).save(path)
    assert enjoy.main(["--model", str(path), "--n-episodes", "1", "--no-render", "--json", str(tmp_path / "m.json")]
                      ) == 0
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["algo"] == "mappo" and metrics["env_kwargs"]["n_uavs"] == 4
    assert metrics["env_kwargs"]["scenario"] == "easy"  # TINY_ENV's, recorded in the file
    printed = capsys.readouterr()
    assert "does not record its scenario" not in printed.err
    assert "over 1 episode; team reward" in printed.out and re.search(r"localized in [01] of 1 episode\b", printed.out)


def test_enjoy_replays_a_run_with_tuple_env_options_and_refuses_an_unreadable_config(tmp_path):
    # a tuple on the command line is dumped as !!python/tuple into the run's config.yml
    run_ok("train.py", "--algo", "murppo", "-n", "600", "--seed", "0", "-f", str(tmp_path), "--eval-freq", "-1",
           "--verbose", "0", "--env-kwargs", "scenario:'easy'", "map_width:400", "map_height:600",
           "key_areas:[[100,100,300,300]]", "patrol_zone:(50,50,350,550)", "scan_memory:0.9")
    config = tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0" / "config.yml"
    assert "!!python/tuple" in config.read_text()
    metrics = enjoy_json(tmp_path, "--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "1")
    assert metrics["env_kwargs"]["patrol_zone"] == [50, 50, 350, 550] and metrics["env_kwargs"]["map_width"] == 400
    config.write_text("!!python/object/apply:os.system ['true']\n")
    result = run("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--no-render")
    assert result.returncode == 2 and "not a readable run config" in result.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("trial, learning_rate, n_epochs", [(0, 3e-4, 4), (1, 5e-5, 10)])
def test_trial_id_retrains_a_stored_trial(trial, learning_rate, n_epochs, tmp_path):
    """``--trial-id N`` trains with trial N's parameters of a shared Optuna study (trial 0 included)."""
    import optuna

    from sb3_murppo import MURPPO

    journal = str(tmp_path / "study.log")
    study = optuna.create_study(storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(journal)), study_name="tuning", direction="maximize")
    distributions = {"learning_rate": optuna.distributions.FloatDistribution(1e-5, 1e-3, log=True),
                     "n_epochs": optuna.distributions.CategoricalDistribution([4, 10])}
    for params in ({"learning_rate": 3e-4, "n_epochs": 4}, {"learning_rate": 5e-5, "n_epochs": 10}):
        study.add_trial(optuna.trial.create_trial(params=params, distributions=distributions, value=0.5))
    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--verbose", "0", "--storage", journal, "--study-name", "tuning",
           "--trial-id", str(trial), "--env-kwargs", "max_steps:20")
    model = MURPPO.load(tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip")
    assert model.lr_schedule(1.0) == pytest.approx(learning_rate) and model.n_epochs == n_epochs
    result = run("train.py", "--algo", "murppo", "-f", str(tmp_path), "--storage", journal, "--study-name",
                 "tuning", "--trial-id", "7")
    assert result.returncode == 2 and "--trial-id 7" in result.stderr.strip().splitlines()[-1]


def test_a_callback_that_stops_training_is_a_finished_run_not_an_interrupted_one(tmp_path):
    """rl-zoo3's YAML callback with its arguments: StopTrainingOnMaxEpisodes ends the run early; train.py says so,
    saves the model and exits 0 (an interrupt exits 130)."""
    config = tmp_path / "stop.yml"
    config.write_text("default:\n  policy: MlpPolicy\n  n_timesteps: 60000\n  n_steps: 20\n  callback:\n"
                      "    - stable_baselines3.common.callbacks.StopTrainingOnMaxEpisodes:\n        max_episodes: 2\n")
    result = run_ok("train.py", "--algo", "murppo", "-conf", str(config), "--env-kwargs", "max_steps:20", "--seed",
                    "0", "-f", str(tmp_path), "--eval-freq", "-1", "--verbose", "0")
    assert "a callback stopped training." in result.stdout and "interrupted" not in result.stderr
    from sb3_murppo import MURPPO

    model = MURPPO.load(tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip")
    assert 0 < model.num_timesteps < 60000


def test_sigterm_saves_like_ctrl_c_and_exits_non_zero(tmp_path):
    process = subprocess.Popen([sys.executable, str(ROOT / "train.py"), "--algo", "murppo", "--scenario", "easy",
                                "-n", "30000000", "--seed", "0", "-f", str(tmp_path), "--eval-freq", "-1",
                                "--verbose", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               cwd=ROOT, env=ENV)
    for line in process.stdout:  # wait until training runs
        if "Log path" in line:
            break
    import signal
    import time

    time.sleep(3)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err[-2000:]
    model = tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip"
    assert f"saved to {model}" in err.strip().splitlines()[-1] and "interrupted at" in err
    assert model.is_file()


def test_continued_run_continues_its_counters_and_enjoy_skips_empty_runs(tmp_path):
    from sb3_murppo import MURPPO

    run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "1200", "--seed", "0", "-f", str(tmp_path),
           "--eval-freq", "-1", "--verbose", "0")
    first = tmp_path / "murppo" / "RadiationSearch-v0_1" / "RadiationSearch-v0.zip"
    before = MURPPO.load(first)
    result = run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "1200", "--seed", "0", "-f",
                    str(tmp_path), "--eval-freq", "-1", "-i", str(first), "--verbose", "0")
    assert "Finished" in result.stdout
    after = MURPPO.load(tmp_path / "murppo" / "RadiationSearch-v0_2" / "RadiationSearch-v0.zip")
    assert after.num_timesteps == before.num_timesteps + 1200  # -n counts extra timesteps
    assert after.exploration_rate < before.exploration_rate  # ε went on decaying
    (tmp_path / "murppo" / "RadiationSearch-v0_7").mkdir()  # a run folder without a model
    result = run_ok("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--n-episodes", "1", "--no-render")
    assert "RadiationSearch-v0_2" in result.stdout


def test_cuda_without_a_gpu_warns_and_trains_and_replays_on_cpu(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    result = run_ok("train.py", "--algo", "murppo", "--scenario", "easy", "-n", "600", "--seed", "0", "-f",
                    str(tmp_path), "--eval-freq", "-1", "--verbose", "0", "--device", "cuda")
    assert "train.py: warning: --device cuda: no CUDA GPU is available; running on the CPU" in result.stderr
    replay = run_ok("enjoy.py", "--algo", "murppo", "-f", str(tmp_path), "--no-render", "--n-episodes", "1",
                    "--device", "cuda")
    assert "enjoy.py: warning: --device cuda: no CUDA GPU is available; running on the CPU" in replay.stderr


def test_the_commands_help_and_plot_start_without_torch():
    """``sb3-murppo --help``, the subcommands' ``--help`` and ``sb3-murppo plot`` import neither torch nor
    an algorithm, SB3, rl-zoo3 or Optuna (the package's names are imported when first used), and ``from
    sb3_murppo import ALGOS`` still gives the four classes."""
    probe = ("import sys, contextlib, io\n"
             "from sb3_murppo.scripts import cli, plot\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             "    assert cli.main(['--help']) == 0\n"
             "    for command in ('train', 'enjoy', 'evaluate', 'compare', 'plot'):\n"
             "        try:\n"
             "            cli.main([command, '--help'])\n"
             "        except SystemExit as exit_:\n"
             "            assert exit_.code == 0, exit_.code\n"
             "heavy = [m for m in ('torch', 'stable_baselines3', 'rl_zoo3', 'optuna') if m in sys.modules]\n"
             "assert not heavy, f'{heavy} imported'\n"
             "from sb3_murppo import ALGOS, MURPPO\n"
             "assert ALGOS['murppo'] is MURPPO and sorted(ALGOS) == ['ippo', 'maa2c', 'mappo', 'murppo']\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=ROOT,
                            env=ENV)
    assert result.returncode == 0, result.stderr[-3000:]
