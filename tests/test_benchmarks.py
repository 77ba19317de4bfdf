"""The experiment scripts end to end on tiny budgets, and the statistics by hand."""

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import envs
from sb3_murppo.evaluation.intervals import mean_confidence_interval, paired_difference

pytestmark = pytest.mark.slow  # every test here runs a benchmark script end to end

ROOT = Path(__file__).resolve().parent.parent


STEAL_LINE = re.compile(r"CPU steal during this run: [0-9.]+ % of the machine's time( \(the host ran other work.*\))?")


def assert_steal_line_last(stdout: str) -> None:
    """A benchmark's last line is its run's CPU steal (sb3_murppo.scripts.cpu_steal; Linux has /proc/stat)."""
    assert STEAL_LINE.fullmatch(stdout.strip().splitlines()[-1]), stdout[-500:]


def test_confidence_interval_by_hand():
    values = np.array([0.2, 0.4, 0.6])
    # mean 0.4; s = 0.2; sem = 0.2 / sqrt(3); t_{0.975, 2} = 4.302652729911275
    mean, half = mean_confidence_interval(values)
    assert mean == pytest.approx(0.4)
    assert half == pytest.approx(4.302652729911275 * 0.2 / math.sqrt(3))
    mean, half = mean_confidence_interval(np.array([1.0, 1.0]))
    assert mean == 1.0 and half == 0.0
    assert math.isnan(mean_confidence_interval(np.array([0.5]))[1])
    diff, half = paired_difference(np.array([0.5, 0.7]), np.array([0.4, 0.4]))
    # differences 0.1, 0.3: mean 0.2, s = 0.1414, t_{0.975, 1} = 12.706204736174707
    assert diff == pytest.approx(0.2) and half == pytest.approx(12.706204736174707 * 0.1414213562 / math.sqrt(2))


def test_an_interval_is_written_without_nan():
    from sb3_murppo.evaluation.intervals import format_interval

    assert format_interval(0.4, 0.05) == "0.400 ± 0.050"
    assert format_interval(0.2, math.nan, sign="+") == "+0.200"  # one value: no half-width
    assert format_interval(math.nan, math.nan) == "–"  # no value
    assert format_interval(12.25, 1.5, digits=1) == "12.2 ± 1.5"


def test_reference_rates_of_one_episode_print_no_interval(capsys):
    from sb3_murppo.experiments import reference_rates

    reference_rates.main(["--episodes", "1", "--scenarios", "easy", "--policies", "random", "oracle", "--markdown"])
    table = capsys.readouterr().out
    assert "| easy | 8 | oracle | 1.000 | 1/1 | 0.00 |" in table
    assert "| easy | 8 | random | 0.000 | 0/1 | – |" in table and "nan" not in table


def test_compare_table_of_one_seed_and_of_a_cell_without_a_scale(tmp_path):
    """One seed has no interval over seeds, and a cell whose oracle is no better than random has no normalized
    score: the table shows the value alone and a dash, never "nan"; a run whose training episodes never ended
    has a dash for its training rate."""
    from sb3_murppo.scripts import compare as compare_script

    def run(name: str, history: list[dict]) -> dict:
        return {"run": name, "algo": name, "seed": 0, "history": history, "kl": [], "n_uavs": 3,
                "train_seconds": 1.234, "model": f"{name}.zip", "episodes": 2, "exploration": "none"}

    def final(name: str, mode: str, rate: float, normalized) -> dict:
        return {"run": name, "seed": 0, "mode": mode, "localization_rate": rate, "normalized_score": normalized,
                "localization_error": None, "team_reward": -1.0}

    history = [{"episode": i, "localization_rate": 0.2, "team_reward": 1.0} for i in range(2)]
    results = [run("murppo", history), run("ippo", [])]
    finals = [final(name, mode, 0.25, 0.5) for name in ("murppo", "ippo") for mode in ("greedy", "sampled")]
    references = [{**final(name, "policy", 0.0, None), "rates": [0.0, 0.0]} for name in ("random", "sweep", "oracle")]
    compare_script.write_outputs(tmp_path, results, finals, references, "paper", seeds=1, eval_episodes=2,
                                 command="compare", elapsed=1.0)
    table = (tmp_path / "results.md").read_text()
    assert "nan" not in table
    assert "1 seed per run" in table and "One seed: its values, without an interval over seeds." in table
    assert "| murppo | none | 2 | 0.200 | 0.250 | 0.250 | 0.500 | 0.500 | – | 0.0 | 1.2 |" in table
    assert "| ippo | none | 2 | – | 0.250 |" in table
    assert "| oracle (reference policy; CI over episodes) | – | – | – | 0.000 ± 0.000 | – | – |" in table
    assert "| ippo | – | +0.000 |" in table  # paired: no training rate to pair; one seed, no interval
    # runs of 2 episodes: the rate is over those 2, not "the last 300"
    assert "training rate, last 2 episodes |" in table and "training rate over the last 2 episodes;" in table
    results[0]["episodes"] = 3000
    compare_script.write_outputs(tmp_path, results, finals, references, "paper", seeds=1, eval_episodes=2,
                                 command="compare", elapsed=1.0)
    assert "training rate, last 300 episodes |" in (tmp_path / "results.md").read_text()
    compare_script.write_outputs(tmp_path, results[:1], finals[:2], references, "paper", seeds=1, eval_episodes=2,
                                 command="compare", elapsed=1.0)
    assert "Paired by seed" not in (tmp_path / "results.md").read_text()  # MURPPO alone: nothing to pair it with


def test_compare_end_to_end(tmp_path):
    out = tmp_path / "cmp"
    # a team of 4, not the preset's 3: every table, curve and the snapshot follow --n-uavs
    result = subprocess.run([sys.executable, "-m", "sb3_murppo", "compare", "--seeds", "2", "--episodes", "4",
                             "--eval-episodes", "2", "--workers", "2", "--scenario", "easy", "--n-uavs", "4",
                             "--out", str(out)],
                            capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    for name in ("curves.csv", "kl.csv", "final_eval.csv", "results.md", "figure6_rewards.png",
                 "figure7_localization_rate.png", "figure8_kl.png", "figure5_snapshot.png"):
        assert (out / name).is_file(), name
    results = (out / "results.md").read_text()
    for run in ("murppo", "ippo", "mappo", "maa2c", "random", "sweep", "oracle"):
        assert f"| {run}" in results
    curves = (out / "curves.csv").read_text().splitlines()
    assert curves[0].startswith("run,algo,seed,episode,localization_rate,team_reward,reward_uav_0")
    assert "reward_uav_3" in curves[0] and "reward_uav_4" not in curves[0]
    assert len(curves) >= 1 + 4 * 2 * 4
    kl = (out / "kl.csv").read_text().splitlines()
    assert len(kl) > 1 and kl[0].startswith("run,algo,seed,update,timesteps,approx_kl_uav_0")
    # plot.py remakes the figures from the CSVs alone
    for png in out.glob("figure*.png"):
        png.unlink()
    result = subprocess.run([sys.executable, "-m", "sb3_murppo", "plot", str(out), "--scenario", "easy"],
                            capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    assert len(list(out.glob("figure*.png"))) == 4
    # --add draws another folder's runs into Figure 7; a run drawn twice is refused
    other = tmp_path / "other"
    other.mkdir()
    (other / "curves.csv").write_text("\n".join([curves[0]] + [line.replace("murppo,", "murppo-copy,", 1)
                                                              for line in curves[1:] if line.startswith("murppo,")]))
    plot = [sys.executable, "-m", "sb3_murppo", "plot", str(out), "--scenario", "easy"]
    snapshot = ["--snapshot", str(next(out.glob("**/murppo_seed0.zip"))), "--snapshot-mode", "greedy"]
    result = subprocess.run([*plot, "--add", str(other), *snapshot], capture_output=True, text=True, timeout=300,
                            cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    result = subprocess.run([*plot, "--add", str(out)], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 2 and "already drawn" in result.stderr.strip().splitlines()[-1]


def test_bench_train_end_to_end():
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_train.py"), "--teams", "3", "6",
                             "--iterations", "1", "--n-steps", "20", "--n-epochs", "1", "--repeats", "1"],
                            capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "a/b =" in result.stdout and "a/c =" in result.stdout
    assert result.stdout.count("(a) MURPPO") == 2
    assert_steal_line_last(result.stdout)


def benchmark(name: str, *arguments: str) -> subprocess.CompletedProcess:
    """``python benchmarks/<name>.py ARGUMENTS``, which must succeed; a timing benchmark (``bench_*``) ends with its
    run's CPU steal."""
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / f"{name}.py"), *arguments],
                            capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    if name.startswith("bench_"):
        assert_steal_line_last(result.stdout)
    return result


def test_bench_env_runs():
    result = benchmark("bench_env", "--steps", "600", "--episodes", "2", "--copies", "16", "--learn-episodes", "4")
    assert "ParallelEnv (1 copy)" in result.stdout
    for backend in ("batched", "supersuit"):
        assert f"make_vec_env(16, backend={backend})" in result.stdout
    hashes = {line.rsplit(" ", 1)[1] for line in result.stdout.splitlines() if line.startswith("learned MURPPO")}
    assert len(hashes) == 1  # both backends trained the same parameters
    assert "wall time batched / supersuit:" in result.stdout


def test_bench_env_steps_the_sensing_table_on():
    result = benchmark("bench_env", "--steps", "300", "--episodes", "1", "--copies", "8", "--learn-episodes", "0",
                       "--sensing-table")
    rows = {line[:42].strip(): float(line[42:56].replace(",", "")) for line in result.stdout.splitlines()
            if "sensing table on" in line[:42]}
    assert set(rows) == {"ParallelEnv (1 copy), sensing table on", "make_vec_env(8), sensing table on"}
    assert all(rate > 0 for rate in rows.values())


def test_bench_env_times_the_parts_of_a_step():
    """``--step-parts`` prints every part of the batched step with its time."""
    result = benchmark("bench_env", "--skip-rates", "--learn-episodes", "0", "--step-parts", "--copies", "8",
                       "--episodes", "1")
    parts = dict(re.findall(r"^\s+(\S.*?)\s+([0-9.]+) µs$", result.stdout, flags=re.M))
    assert {"move and safety rule (eqs. 4, 8-10)", "of which the trilateration (§4)", "resets",
            "the whole vec env step"} <= set(parts), result.stdout
    assert float(parts["the whole vec env step"]) >= float(parts["World.step, all of it"]) > 0


def test_bench_env_steps_a_torch_world():
    result = benchmark("bench_env", "--steps", "300", "--episodes", "1", "--copies", "4", "--learn-episodes", "0",
                       "--world-device", "cpu")
    for n_envs in (8, 4, 64):
        assert f"make_vec_env({n_envs}, world_device=None)" in result.stdout
        assert f"make_vec_env({n_envs}, world_device=cpu)" in result.stdout
        assert f"World({n_envs}, device=cpu).step alone" in result.stdout


def test_bench_env_with_the_collector_frozen():
    result = benchmark("bench_env", "--steps", "300", "--episodes", "1", "--copies", "4", "--learn-episodes", "0",
                       "--freeze-gc")
    assert "make_vec_env(4, backend=batched)" in result.stdout
    rows = [line.split() for line in result.stdout.splitlines() if line.startswith(("ParallelEnv", "make_vec_env"))]
    assert len(rows) == 5 and all(row[-1].isdigit() for row in rows)  # the collector's full passes in the row


@pytest.mark.parametrize("flag", ["--episodes", "--steps", "--copies"])
def test_bench_env_refuses_a_row_of_nothing(flag):
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_env.py"), flag, "0"],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2 and f"{flag} 0: an integer >= 1" in result.stderr


def test_bench_env_learned_row_alone():
    result = benchmark("bench_env", "--skip-rates", "--learn-backends", "batched", "--learn-episodes", "2")
    rows = result.stdout.strip().splitlines()
    assert len(rows) == 3 and rows[0].startswith("trilateration problems in the batched run: ")
    assert rows[1].startswith("learned MURPPO, 2 episodes, batched") and "% of it, parameters " in rows[1]


def test_bench_env_target_runs_rounds_of_both_trees_in_new_processes(tmp_path):
    # this checkout stands in for the first release's worktree: its bench_parallel names the sensing-table switch
    # otherwise, which the benchmark reads from the function's signature
    result = benchmark("bench_env_target", "--first-release", str(ROOT), "--rounds", "2", "--steps", "300",
                       "--episodes", "1", "--copies", "8")
    rounds = [line.split() for line in result.stdout.splitlines() if re.fullmatch(r" +[12] .*", line)]
    assert [row[0] for row in rounds] == ["1", "2"], result.stdout
    for _, scalar, batched, ratio, *_ in rounds:
        scalar_rate, batched_rate = (float(rate.replace(",", "")) for rate in (scalar, batched))
        assert scalar_rate > 0 and batched_rate > 0 and abs(float(ratio[:-1]) - batched_rate / scalar_rate) < 0.051
    assert re.search(r"median ratio: [0-9.]+ x; target: none set for this scenario and copy count\n", result.stdout)
    refused = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_env_target.py"), "--first-release",
                              str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert refused.returncode == 2 and f"--first-release {tmp_path} is invalid: a checkout with" in refused.stderr


def test_bench_eval_plays_both_loops_in_both_modes():
    result = benchmark("bench_eval", "--episodes", "2")
    rows = {line.split()[0]: line.split()[1:] for line in result.stdout.splitlines()[2:-1]}
    assert list(rows) == ["greedy", "sampled"], result.stdout
    for loop_ms, batched_ms, ratio, loop_rate, batched_rate in rows.values():
        assert float(loop_ms) > 0 and float(batched_ms) > 0 and ratio.endswith("x")
        assert 0 <= float(loop_rate) <= 1 and 0 <= float(batched_rate) <= 1
    assert rows["greedy"][3] == rows["greedy"][4]  # greedy, the two loops play the same episodes


def test_bench_stacked_runs_in_two_processes():
    result = benchmark("bench_stacked", "--seeds", "3", "--episodes", "4", "--processes", "2", "--cost-model",
                       "--phases", "--warm-lone")
    lines = result.stdout.strip().splitlines()
    assert lines[0].endswith("every run timed in a new process of its own")
    # the runs split into rollout and update with --phases: the lone run and the cost model's stack (the split's
    # two stacks share the machine, so theirs are not)
    assert [line.split(": rollout")[0] for line in lines if ": rollout " in line] == [
        "one seed alone", "a stack of 2 (the cost model's)"]
    assert "3 seeds stacked (2 + 1 in 2 processes)" in result.stdout
    assert "stacked seed 0 equals its lone run bit for bit: True" in lines
    assert any(re.fullmatch(r"one seed alone again in the same process: [0-9.]+ s \([0-9.]+ x its first run; "
                            r"against it the stacks take [0-9.]+ x\)", line) for line in lines), lines
    assert any(re.fullmatch(r"minor page faults while training \(fewest over repeats\): lone run [0-9]+, the stack "
                            r"of the slowest worker [0-9]+", line) for line in lines)
    assert "glibc's heap thresholds: raised (sb3_murppo.common.learning.heap)" in lines
    assert re.fullmatch(r"a stack of 2 alone: [0-9.]+ s; a seed added to a stack costs -?[0-9.]+ s, "
                        r"the rest of a run -?[0-9.]+ s", lines[-3]), lines[-3]
    assert re.fullmatch(r"at best, stacks of 2: -?[0-9.]+ x one seed; the 3 seeds spread evenly over 2 "
                        r"processes: -?[0-9.]+ x", lines[-2]), lines[-2]


def test_bench_stacked_splits_the_lone_run_and_the_stack_into_rollout_and_update():
    result = benchmark("bench_stacked", "--seeds", "2", "--episodes", "1", "--phases")
    phases = re.compile(r"(?P<run>.+): rollout (?P<rollout>[0-9.]+) s, update (?P<update>[0-9.]+) s "
                        r"\((?P<ratio>[0-9.]+) x the lone run's update\)")
    rows = {match["run"]: match for match in map(phases.fullmatch, result.stdout.splitlines()) if match}
    assert list(rows) == ["one seed alone", "a stack of 2"], result.stdout
    assert rows["one seed alone"]["ratio"] == "1.00"  # the lone run's update against itself
    assert all(float(row["rollout"]) > 0 and float(row["update"]) > 0 for row in rows.values())
    assert "one seed alone again" not in result.stdout  # only with --warm-lone


def test_bench_stacked_profiles_an_update_alone_and_stacked_kernel_by_kernel():
    result = benchmark("bench_stacked", "--seeds", "2", "--episodes", "1", "--profile-update")
    lines = result.stdout.splitlines()
    start = next(index for index, line in enumerate(lines) if line.startswith("an update (model.train()"))
    assert re.fullmatch(r"an update \(model\.train\(\), torch\.profiler self CPU, the mean of 3\): seed 0 alone "
                        r"[0-9]+ ms, "
                        r"2 seeds stacked [0-9]+ ms \([0-9.]+ x\)", lines[start]), lines[start]
    kernels = {line.split()[0]: line.split()[1:] for line in lines[start + 2:start + 12]}
    assert len(kernels) == 10 and "aten::tanh" in kernels  # the learned configurations' activation
    alone, stacked, ratio = map(float, kernels["aten::tanh"])
    assert 0 < alone < stacked and ratio == pytest.approx(stacked / alone, abs=0.01)
    assert re.fullmatch(r"  elementwise, one \(6, 400, 64\) tensor \(the stack's first actor layer\): tanh [0-9]+ us "
                        r"\([0-9.]+ ns a float\), exp [0-9]+ us \([0-9.]+ ns a float\), sigmoid [0-9]+ us "
                        r"\([0-9.]+ ns a float\)", lines[start + 12]), lines[start + 12]


def test_bench_stacked_prints_each_repeats_ratio_and_can_leave_the_heap_as_the_system_set_it():
    result = benchmark("bench_stacked", "--seeds", "2", "--episodes", "1", "--repeats", "2", "--system-heap")
    lines = result.stdout.strip().splitlines()
    assert "stacked seed 0 equals its lone run bit for bit: True" in lines
    assert any(re.fullmatch(r"each repeat's ratio: [0-9.]+, [0-9.]+ \(median [0-9.]+\)", line) for line in lines)
    assert lines[-2] == "glibc's heap thresholds: as the system set them (sb3_murppo.common.learning.heap)"


@pytest.mark.parametrize("flag", ["--seeds", "--episodes", "--repeats", "--processes"])
def test_bench_stacked_names_a_count_below_one(flag):
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_stacked.py"), flag, "0"],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2 and f"{flag} 0: an integer >= 1" in result.stderr


def test_bench_stacked_cost_model_needs_a_stack_of_two():
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_stacked.py"), "--seeds", "2",
                             "--processes", "2", "--cost-model"], capture_output=True, text=True, timeout=120,
                            cwd=ROOT)
    assert result.returncode == 2 and "--cost-model needs a stack of at least 2 seeds" in result.stderr


def test_stacked_equality_compares_every_drawn_seed_with_its_lone_run():
    result = benchmark("stacked_equality", "--cases", "2", "--seed", "3")
    assert re.fullmatch(r"[0-9]+ stacked seeds in 2 configurations \(--seed 3, 2 torch threads\) compared with "
                        r"their lone runs: 0 not bit-equal \([0-9]+ s\)", result.stdout.strip()), result.stdout
    assert "case 2/2 done" in result.stderr


@pytest.mark.parametrize("arguments, expected", [(["--cases", "0"], "--cases 0: an integer >= 1"),
                                                 (["--threads", "0"], "--threads 0: an integer >= 1"),
                                                 (["--seed", "-1"], "--seed -1: an integer >= 0")])
def test_stacked_equality_names_a_bad_count(arguments, expected):
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "stacked_equality.py"), *arguments],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 2 and expected in result.stderr, result.stderr


def test_bench_engines_end_to_end():
    pytest.importorskip("ray", reason='needs pip install "sb3-murppo[distributed]"')
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_engines.py"), "--seeds", "1",
                             "--episodes", "1", "--eval-episodes", "1", "--workers", "2"],
                            capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    assert "local pool:" in result.stdout and "ray overhead:" in result.stdout
    assert "same results (curves.csv, kl.csv, final_eval.csv byte for byte): True" in result.stdout
    assert_steal_line_last(result.stdout)


def test_compare_params_override_every_run(tmp_path):
    import json

    out = tmp_path / "cmp"
    result = subprocess.run([sys.executable, "-m", "sb3_murppo", "compare", "--seeds", "1", "--episodes", "1",
                             "--eval-episodes", "1", "--workers", "1", "--scenario", "easy", "--algos", "murppo",
                             "--params", "n_epochs:1", "--no-plots", "--out", str(out)],
                            capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "| murppo+n_epochs=1 |" in (out / "results.md").read_text()
    record = json.loads((out / "runs" / "murppo+n_epochs=1_seed0.json").read_text())
    assert record["key"]["overrides"] == {"n_epochs": 1}


def test_bench_tuning_end_to_end():
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_tuning.py"), "--trials", "2",
                             "--timesteps", "600"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    for line in ("in memory, 1 worker", "journal file, 1 worker", "journal file, 2 workers", "per trial"):
        assert line in result.stdout
    assert_steal_line_last(result.stdout)


def test_diagnose_prints_the_figures_of_each_policy():
    result = subprocess.run([sys.executable, "-m", "sb3_murppo.experiments.diagnose", "sweep", "oracle",
                             "--scenario", "easy", "--episodes", "2"], capture_output=True, text=True, timeout=300,
                            cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in result.stdout.splitlines()[1:]}
    assert set(rows) == {"sweep", "oracle"}
    rate, first, never, hover, headings = rows["oracle"]
    assert rate > 0.9 and never == 0.0 and 0 < first < 10 and 0 <= hover <= 1 and 1 <= headings <= 8
    result = subprocess.run([sys.executable, "-m", "sb3_murppo.experiments.diagnose", "nonsense.zip"],
                            capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 2 and "nonsense.zip" in result.stderr.strip().splitlines()[-1]


def test_the_research_commands_take_every_preset():
    """The experiments' --scenario choices are the env's presets (envs.SCENARIOS), multi included."""
    from sb3_murppo.experiments import diagnose

    for module in ("diagnose", "probe_learning"):
        text = subprocess.run([sys.executable, "-m", f"sb3_murppo.experiments.{module}", "--help"],
                              capture_output=True, text=True, timeout=300, cwd=ROOT).stdout
        assert "{" + ",".join(envs.SCENARIOS) + "}" in text, (module, text)
    assert diagnose.main(["sweep", "--scenario", "multi", "--episodes", "1"]) in (0, None)
