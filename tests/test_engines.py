"""The task engines (``sb3_murppo.engines``): local pool and Ray give the same results, retry once, report
failures by name; ``sb3-murppo compare`` on Ray equals the local engine, keeps partial results and resumes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sb3_murppo.engines import Task, check_engine, run_tasks
from sb3_murppo.scripts import compare as compare_script

ROOT = Path(__file__).resolve().parent.parent
TRAIN_ONE = compare_script.train_one  # before any test replaces it
# A tiny comparison: two algorithms, two seeds, two training and two evaluation episodes.
TINY_COMPARE = ["--seeds", "2", "--episodes", "2", "--eval-episodes", "2", "--workers", "2", "--scenario", "easy",
                "--algos", "murppo", "mappo"]


def square(x: int) -> int:
    return x * x


def fail_always(marker: str) -> None:
    """Raises on every attempt; each attempt leaves a line in ``marker``."""
    with open(marker, "a") as f:
        f.write("attempt\n")
    raise RuntimeError("the emitter is on fire")


def die_once(marker: str) -> str:
    """The first attempt kills its worker process (a lost task); the retry succeeds."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return "survived"


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance started by the test; the engine uses it and leaves it running."""
    ray = pytest.importorskip("ray", reason='the ray engine needs pip install "sb3-murppo[distributed]"')
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def outcomes(tasks, engine):
    return {o.task.name: o for o in run_tasks(tasks, engine=engine, workers=2, progress=False)}


@pytest.mark.parametrize("engine", ["local", pytest.param("ray", marks=pytest.mark.slow)])
def test_engines_run_retry_and_report_by_name(engine, tmp_path, request):
    if engine == "ray":
        request.getfixturevalue("local_ray")
    tasks = [Task(f"square {x}", square, (x,)) for x in range(4)]
    tasks.append(Task("doomed", fail_always, (str(tmp_path / "doomed"),)))
    done = outcomes(tasks, engine)
    assert {name: o.result for name, o in done.items() if name.startswith("square")} == {
        f"square {x}": x * x for x in range(4)}
    # a task that raises: tried twice (one retry), then reported by name with its error, the others unharmed
    assert not done["doomed"].ok and "RuntimeError: the emitter is on fire" in done["doomed"].error
    assert (tmp_path / "doomed").read_text().count("attempt") == 2
    # a task whose worker died is run again and succeeds (alone: a dead worker breaks the local pool)
    done = outcomes([Task("lost once", die_once, (str(tmp_path / "lost"),))], engine)
    assert done["lost once"].ok and done["lost once"].result == "survived"


def test_an_engine_session_starts_ray_once_for_several_batches(monkeypatch):
    """compare's training runs and its final evaluation share one Ray instance: started on entering the session,
    used (not started again, not shut down) by the batches inside, shut down on leaving it."""
    ray = pytest.importorskip("ray", reason='the ray engine needs pip install "sb3-murppo[distributed]"')
    from sb3_murppo import engines

    state = {"up": False, "inits": 0, "shutdowns": 0}

    def init(*args, **kwargs):
        state.update(up=True, inits=state["inits"] + 1)

    def shutdown():
        state.update(up=False, shutdowns=state["shutdowns"] + 1)

    monkeypatch.setattr(ray, "is_initialized", lambda: state["up"])
    monkeypatch.setattr(ray, "init", init)
    monkeypatch.setattr(ray, "shutdown", shutdown)
    with engines.engine_session("ray", workers=2):
        assert state == {"up": True, "inits": 1, "shutdowns": 0}
        assert engines._start_ray(2, None) is False  # what each batch's run_tasks does inside the session
    assert state == {"up": False, "inits": 1, "shutdowns": 1}
    with engines.engine_session("local", workers=2):  # the local pool needs no session
        pass
    assert state["inits"] == 1


def test_engine_arguments_are_checked():
    with pytest.raises(ValueError, match="--engine 'dask': allowed values are local, ray"):
        check_engine("dask")
    with pytest.raises(ValueError, match="--num-gpus: only the ray engine"):
        check_engine("local", num_gpus=1)
    with pytest.raises(ValueError, match="--num-gpus -1"):
        check_engine("ray", num_gpus=-1)


@pytest.mark.parametrize("message, reason", [
    ("Failed to connect to Ray cluster at 10.255.255.1:6379", "(Failed to connect to Ray cluster at"),
    ("", "(ConnectionError)"),  # an error without a message: named by its type
])
def test_a_ray_cluster_that_cannot_be_joined_is_one_line_and_leaves_no_folder(message, reason, tmp_path, monkeypatch,
                                                                              capsys):
    ray = pytest.importorskip("ray", reason='the ray engine needs pip install "sb3-murppo[distributed]"')
    from sb3_murppo.scripts import cli

    def refuse(*args, **kwargs):  # what ray.init says where nothing listens (after its connect timeout)
        raise ConnectionError(message)

    monkeypatch.setattr(ray, "init", refuse)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    for command in (["evaluate", "sweep", "--grid", "smoke", "--episodes", "1"],
                    ["compare", *TINY_COMPARE]):
        out = tmp_path / command[0] / "results" / "out"  # two folders above it missing too
        assert cli.main([*command, "--engine", "ray", "--address", "10.255.255.1:6379", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert "--address 10.255.255.1:6379: could not join a Ray cluster there" in err[-1], err
        assert reason in err[-1], err
        assert not (tmp_path / command[0]).exists()


def compare(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sb3_murppo", "compare", *args], capture_output=True,
                          text=True, timeout=600, cwd=ROOT)


def without_timings(results_md: str) -> str:
    """results.md less what depends on the machine's speed: the command line, the wall and train times."""
    lines = [line for line in results_md.splitlines() if not line.startswith("Command:")]
    lines = [re.sub(r"wall time [0-9.]+ min", "wall time", line) for line in lines]
    return "\n".join(line.rsplit("|", 2)[0] if line.startswith("| murppo") or line.startswith("| mappo") else line
                     for line in lines)


@pytest.mark.slow
def test_compare_on_ray_equals_local_and_resumes(local_ray, tmp_path):
    """Same seeds, same numbers: every CSV and figure byte for byte, results.md but for its timings."""
    local = tmp_path / "local"
    result = compare(*TINY_COMPARE, "--out", str(local))
    assert result.returncode == 0, result.stderr[-3000:]
    on_ray = tmp_path / "ray"
    assert compare_script.main([*TINY_COMPARE, "--out", str(on_ray), "--engine", "ray"]) == 0
    for name in ("curves.csv", "kl.csv", "final_eval.csv", "figure6_rewards.png", "figure7_localization_rate.png",
                 "figure8_kl.png", "figure5_snapshot.png"):
        assert (local / name).read_bytes() == (on_ray / name).read_bytes(), name
    assert without_timings((local / "results.md").read_text()) == without_timings((on_ray / "results.md").read_text())

    # rerunning with the same --out trains nothing and writes the same results
    models = {p.name: p.stat().st_mtime_ns for p in (on_ray / "models").glob("*.zip")}
    assert len(models) == 4
    final_eval = (on_ray / "final_eval.csv").read_bytes()
    assert compare_script.main([*TINY_COMPARE, "--out", str(on_ray), "--engine", "ray", "--no-plots"]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in (on_ray / "models").glob("*.zip")} == models
    assert (on_ray / "final_eval.csv").read_bytes() == final_eval


def train_or_fail(run, algo, overrides, seed, *rest):
    """compare.py's training task, failing for MAPPO seed 1 while ``FAIL_MARKER`` exists."""
    if algo == "mappo" and seed == 1 and os.path.exists(os.environ["FAIL_MARKER"]):
        raise RuntimeError("node lost its disk")
    return TRAIN_ONE(run, algo, overrides, seed, *rest)


@pytest.mark.slow
def test_compare_keeps_partial_results_and_trains_only_the_missing_run(tmp_path, monkeypatch, capsys):
    marker = tmp_path / "fail"
    marker.touch()
    monkeypatch.setenv("FAIL_MARKER", str(marker))
    monkeypatch.setattr(compare_script, "train_one", train_or_fail)
    out = tmp_path / "out"
    assert compare_script.main([*TINY_COMPARE, "--out", str(out), "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert "train mappo seed 1 failed after a retry: RuntimeError: node lost its disk" in err
    results = (out / "results.md").read_text()
    assert "- train mappo seed 1: RuntimeError: node lost its disk" in results
    assert sorted(p.name for p in (out / "runs").glob("*.json")) == [
        "mappo_seed0.json", "murppo_seed0.json", "murppo_seed1.json"]
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "models").glob("*.zip")}

    marker.unlink()  # the cause is gone: the rerun trains the missing run only
    assert compare_script.main([*TINY_COMPARE, "--out", str(out), "--no-plots"]) == 0
    assert "Reusing 3 finished runs" in capsys.readouterr().out
    now = {p.name: p.stat().st_mtime_ns for p in (out / "models").glob("*.zip")}
    assert {name: now[name] for name in kept} == kept and "mappo_seed1.zip" in now
    assert "Missing" not in (out / "results.md").read_text()

    # the same --out with other settings is refused before any work, naming what changed
    with pytest.raises(SystemExit):
        compare_script.main([*TINY_COMPARE[:3], "3", *TINY_COMPARE[4:], "--out", str(out)])
    assert "trained with other settings (episodes)" in capsys.readouterr().err


@pytest.mark.slow
def test_compare_rejects_engine_flags_before_any_work(tmp_path):
    out = tmp_path / "never"
    for args, message in ((["--engine", "spark"], "invalid choice: 'spark'"),
                          (["--address", "auto"], "--address: only the ray engine"),
                          (["--num-gpus", "1"], "--num-gpus: only the ray engine"),
                          (["--n-uavs", "0"], "--n-uavs 0: allowed is an integer >= 3"),
                          (["--params", "lerning_rate:0.1"], "--params ['lerning_rate']: not a hyperparameter")):
        result = compare(*TINY_COMPARE, "--out", str(out), *args)
        assert result.returncode == 2 and message in result.stderr.strip().splitlines()[-1]
    assert not out.exists()


@pytest.mark.slow
def test_ray_engine_without_ray_says_how_to_install_it(tmp_path):
    """With Ray missing (hidden from the import system here), --engine ray names the extra to install."""
    hide_ray = ("import sys; sys.modules['ray'] = None; from sb3_murppo.scripts.cli import main; "
                "sys.exit(main(sys.argv[1:]))")
    result = subprocess.run([sys.executable, "-c", hide_ray, "compare", *TINY_COMPARE,
                             "--engine", "ray", "--out", str(tmp_path / "never")], capture_output=True, text=True,
                            timeout=300, cwd=ROOT)
    assert result.returncode == 2
    assert 'pip install "sb3-murppo[distributed]"' in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "never").exists()


@pytest.mark.slow
@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_evaluate_stops_within_seconds_and_leaves_no_worker(tmp_path, signal_name):
    import signal
    import time

    out = tmp_path / f"stopped-{signal_name}"
    process = subprocess.Popen([sys.executable, "-m", "sb3_murppo", "evaluate", "random", "sweep",
                                "--grid", "presets", "--episodes", "400", "--workers", "2", "--out", str(out)],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               # a shell's background job ignores SIGINT, and its children inherit that
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(6)  # the workers are busy with their first tasks by now
    sent = time.perf_counter()
    process.send_signal(getattr(signal, signal_name))
    _, err = process.communicate(timeout=30)
    assert time.perf_counter() - sent < 5.0, err[-2000:]
    assert process.returncode == 130 and "interrupted" in err and "Traceback" not in err, err[-2000:]
    time.sleep(0.5)
    left = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
    assert left == [], f"workers left running: {left}"


@pytest.mark.parametrize("spelling", [["--episodes", "2"], ["--episodes=2"], ["--epis", "2"]])
def test_compare_episodes_given_in_any_spelling_shorten_the_learned_runs(spelling, tmp_path, monkeypatch, capsys):
    """A learned configuration trains its own length unless ``--episodes`` is given, in whichever spelling
    argparse takes (``--episodes=2`` was taken for the flag's absence)."""
    planned = []

    def plan_only(tasks, **_):
        planned.extend(tasks)
        yield from ()  # a generator, as run_tasks is: none of the tasks runs

    monkeypatch.setattr("sb3_murppo.engines.run_tasks", plan_only)  # compare imports it when it runs
    compare_script.main(["--learned", "--runs", "murppo-learned", "--seeds", "1", *spelling, "--out",
                         str(tmp_path / "out"), "--no-plots"])
    (task,) = planned
    assert task.name == "train murppo-learned seed 0" and task.args[5] == 2  # train_one's episodes


def test_compare_refuses_a_run_named_twice(tmp_path, capsys):
    for flags, message in ((["--algos", "murppo", "ippo", "murppo"], "--algos murppo ippo murppo: murppo given "
                                                                     "more than once; give each once"),
                           (["--learned", "--runs", "murppo-learned", "murppo-learned"], "--runs murppo-learned "
                                                                                        "murppo-learned: murppo")):
        with pytest.raises(SystemExit):
            compare_script.main([*flags, "--out", str(tmp_path / "never")])
        assert message in capsys.readouterr().err
    assert not (tmp_path / "never").exists()
