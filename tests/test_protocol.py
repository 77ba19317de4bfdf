"""The evaluation protocol: normalization by construction, repeatability, rliable agreement, marl-eval layout."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from sb3_murppo.evaluation import aggregates, protocol


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("protocol")
    evaluation = protocol.evaluate([protocol.parse_policy("sweep")], grid="smoke", episodes=3, workers=1,
                                   progress=False)
    result = protocol.write_outputs(evaluation, out, plots=True)
    return evaluation, result, out


def test_oracle_scores_one_and_random_zero_in_every_cell(smoke):
    evaluation, _, _ = smoke
    for label, expected in (("oracle/policy", 1.0), ("random/policy", 0.0)):
        matrix, cells = evaluation.normalized_matrix(label)
        assert cells == [c.name for c in protocol.grid_cells("smoke")]  # the oracle beats random everywhere
        np.testing.assert_allclose(matrix.mean(axis=0), expected, atol=1e-12)


def test_a_policy_evaluated_twice_scores_the_same(smoke):
    evaluation, _, _ = smoke
    again = protocol.evaluate([protocol.parse_policy("sweep")], grid="smoke", episodes=3, workers=2, progress=False)
    assert again.rows == evaluation.rows


def test_aggregates_match_rliable_on_the_same_matrix(smoke):
    from rliable import library as rly
    from rliable import metrics

    evaluation, result, _ = smoke
    matrix, _ = evaluation.run_score_matrix("sweep/policy")
    assert matrix.shape == (1, len(protocol.grid_cells("smoke")))  # one run (a reference policy) × the cells
    assert result["aggregates"]["sweep/policy"]["iqm"]["point"] == pytest.approx(metrics.aggregate_iqm(matrix))
    assert result["aggregates"]["sweep/policy"]["mean"]["point"] == pytest.approx(metrics.aggregate_mean(matrix))
    assert result["aggregates"]["sweep/policy"]["optimality_gap"]["point"] == pytest.approx(
        metrics.aggregate_optimality_gap(matrix))
    np.random.seed(0)
    _, intervals = rly.get_interval_estimates({"sweep": matrix}, lambda x: np.array(
        [metrics.aggregate_iqm(x), metrics.aggregate_mean(x), metrics.aggregate_optimality_gap(x)]),
        reps=aggregates.BOOTSTRAP_REPS)
    assert result["aggregates"]["sweep/policy"]["iqm"]["ci"] == pytest.approx(list(intervals["sweep"][:, 0]))


def test_scores_json_has_marl_eval_layout_and_outputs_exist(smoke):
    evaluation, _, out = smoke
    data = json.loads((out / "scores.json").read_text())
    protocol.validate_marl_eval(data)
    cells = data[protocol.ENV_NAME]
    assert set(cells) == {c.name for c in protocol.grid_cells("smoke")}
    run = next(iter(cells.values()))["sweep/policy"]["run_1"]
    assert run["step_1"]["step_count"] == 3 * evaluation.max_steps
    assert len(run["absolute_metrics"]["localization_rate"]) == 3
    for name in ("summary.md", "aggregates.json", "iqm.png", "performance_profile.png", "localization_curves.png"):
        assert (out / name).stat().st_size > 0, name
    assert "4 cells (those the policies" in (out / "summary.md").read_text()
    assert "3 fixed episodes each (seeds 500000..500002);" in (out / "summary.md").read_text()
    with pytest.raises(ValueError, match="run_<i>"):
        protocol.validate_marl_eval({"env": {"task": {"algo": {"seed0": {"step_1": {"step_count": 1}}}}}})
    with pytest.raises(ValueError, match="finite numbers"):
        protocol.validate_marl_eval({"env": {"task": {"algo": {"run_1": {"absolute_metrics": {"x": [None]}}}}}})


def test_bad_policy_and_grid_are_refused(tmp_path):
    with pytest.raises(ValueError, match="POLICY"):
        protocol.parse_policy(str(tmp_path / "missing.zip"))
    with pytest.raises(ValueError, match="--grid"):
        protocol.grid_cells("huge")


def test_evaluate_refuses_an_out_folder_it_cannot_write(tmp_path, capsys):
    from sb3_murppo.scripts import evaluate

    blocker = tmp_path / "plain.txt"
    blocker.write_text("a file, not a folder")
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(["random", "--out", str(blocker / "eval"), "--no-plots"])
    assert exit_.value.code == 2
    assert f"--out {blocker / 'eval'}: cannot write there" in capsys.readouterr().err.strip().splitlines()[-1]
    assert blocker.read_text() == "a file, not a folder"


def test_a_bare_model_file_brings_its_observation_options(tmp_path):
    import envs
    from envs.config import observation_defaults
    from sb3_murppo import MURPPO
    from tests.conftest import TINY_ENV

    path = tmp_path / "memory.zip"  # no run folder, no config.yml: the model file alone says what it observes
    MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV, scan_memory=0.9), n_steps=20,
           batch_size=20).save(path)
    assert protocol.model_env_kwargs(str(path)) == {**observation_defaults(), "scan_memory": 0.9}
    evaluation = protocol.evaluate([protocol.parse_policy(f"memory={path}")], episodes=1, workers=1, progress=False,
                                   cells=[protocol.Cell("easy", 0.0, 0.0, 3, 0)])
    assert {"memory/greedy", "memory/sampled"} <= set(evaluation.rows[evaluation.cells[0].name])


def test_a_model_plays_only_cells_of_its_team_size(tmp_path):
    import envs
    from sb3_murppo import MURPPO
    from tests.conftest import TINY_ENV

    path = tmp_path / "murppo.zip"
    MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV), n_steps=20, batch_size=20).save(path)
    spec = protocol.parse_policy(f"tiny={path}")
    cells = [protocol.Cell("easy", 0.0, 0.0, 3, 0), protocol.Cell("easy", 0.0, 0.0, 5, 0)]
    evaluation = protocol.evaluate([spec], episodes=1, workers=1, progress=False, cells=cells)
    assert [c.name for c in evaluation.cells] == [cells[0].name]  # the 5-UAV cell is skipped, references too
    assert set(evaluation.rows[cells[0].name]) == {"random/policy", "oracle/policy", "tiny/greedy", "tiny/sampled"}


# ------------------------------------------------------------- statistics over runs
def synthetic(policies: dict[str, tuple[float, int, int]], cells: int = 6, run_spread: float = 0.08,
              episode_spread: float = 0.2, seed: int = 0) -> protocol.Evaluation:
    """An evaluation without episodes played: per policy (mean rate, runs, episodes per run); each run has its
    own offset (``run_spread``) and each episode its own noise (``episode_spread``); random scores 0, oracle 1."""
    rng = np.random.default_rng(seed)
    grid = [protocol.Cell("paper", 0.0, 0.12, 3, city) for city in range(cells)]
    rows = {}
    for cell in grid:
        per = {"random/policy": {0: [{"localization_rate": 0.0}] * 4},
               "oracle/policy": {0: [{"localization_rate": 1.0}] * 4}}
        for label, (mean, runs, episodes) in policies.items():
            per[label] = {}
            for run in range(runs):
                offset = rng.normal(0.0, run_spread)
                per[label][run] = [{"localization_rate": float(mean + offset + rng.normal(0.0, episode_spread))}
                                   for _ in range(episodes)]
        rows[cell.name] = per
    return protocol.Evaluation(grid, 4, 100, rows)


def ci_width(result: dict, label: str) -> float:
    low, high = result["aggregates"][label]["iqm"]["ci"]
    return high - low


def test_clearly_different_runs_are_told_apart_and_identical_ones_are_not():
    evaluation = synthetic({"better/greedy": (0.8, 5, 50), "worse/greedy": (0.55, 5, 50)})
    evaluation.rows = {name: {**per, "copy/greedy": per["worse/greedy"]} for name, per in evaluation.rows.items()}
    result = aggregates.aggregate(evaluation, reps=200)
    assert result["probability_of_improvement"]["better/greedy > worse/greedy"] >= 0.9
    assert result["probability_of_improvement"]["worse/greedy > copy/greedy"] == pytest.approx(0.5)
    assert result["runs"] == {"better/greedy": 5, "worse/greedy": 5, "copy/greedy": 5}


def test_intervals_narrow_with_more_runs_not_with_more_episodes():
    few_runs = aggregates.aggregate(synthetic({"a/greedy": (0.7, 3, 20)}, seed=1), reps=500)
    many_runs = aggregates.aggregate(synthetic({"a/greedy": (0.7, 30, 20)}, seed=1), reps=500)
    many_episodes = aggregates.aggregate(synthetic({"a/greedy": (0.7, 3, 400)}, seed=1), reps=500)
    assert ci_width(many_runs, "a/greedy") < 0.6 * ci_width(few_runs, "a/greedy")
    assert ci_width(many_episodes, "a/greedy") > 0.6 * ci_width(few_runs, "a/greedy")
    # over single episodes the interval shrinks with the episodes: the unit that the run statistics avoid
    episode_width = np.subtract(*many_episodes["aggregates_per_episode"]["a/greedy"]["iqm"]["ci"][::-1])
    assert episode_width < 0.3 * ci_width(many_episodes, "a/greedy")


def test_scores_json_reads_back_to_the_same_aggregates(smoke):
    evaluation, result, out = smoke
    again = protocol.read_scores(out)
    assert [c.name for c in again.cells] == [c.name for c in evaluation.cells]
    assert again.rows == evaluation.rows and again.max_steps == evaluation.max_steps
    rescored = aggregates.aggregate(again)
    assert rescored["aggregates"] == result["aggregates"]
    with pytest.raises(ValueError, match="not a protocol cell name"):
        protocol.cell_from_name("paper,sigma=x")


def test_evaluate_rescore_writes_the_outputs_again(smoke, tmp_path, capsys):
    from tests.conftest import load_script

    evaluation, result, out = smoke
    assert load_script("evaluate").main(["--rescore", str(out), "--out", str(tmp_path)]) == 0
    assert "over 1 run\n" in capsys.readouterr().out
    again = json.loads((tmp_path / "aggregates.json").read_text())
    assert again["aggregates"] == result["aggregates"] and again["unit"] == "run"
    assert "Command: `sb3-murppo evaluate --rescore" in (tmp_path / "summary.md").read_text()
    with pytest.raises(SystemExit):
        load_script("evaluate").main(["--rescore", str(tmp_path / "nothing")])


def _edited_scores(out, tmp_path, edit) -> str:
    """The smoke evaluation's scores.json, edited by ``edit(cells)``, in a folder of its own."""
    data = json.loads((out / "scores.json").read_text())
    edit(data[protocol.ENV_NAME])
    folder = tmp_path / "edited"
    folder.mkdir(exist_ok=True)
    (folder / "scores.json").write_text(json.dumps(data))
    return str(folder)


def _metrics(cells, cell_index=0, label="sweep/policy"):
    return cells[list(cells)[cell_index]][label]["run_1"]["absolute_metrics"]


@pytest.mark.parametrize("edit, expected", [
    (lambda cells: cells[list(cells)[0]].pop("oracle/policy"), "has no oracle/policy (the normalization's floor"),
    (lambda cells: _metrics(cells).__setitem__("localization_rate", [1.5, 0.5, 0.5]),
     "sweep/policy/run_1 has a localization_rate outside [0, 1]"),
    (lambda cells: [_metrics(cells).__setitem__(key, value[:2]) for key, value in list(_metrics(cells).items())],
     "the runs hold different numbers of episodes ([2, 3])"),
    (lambda cells: _metrics(cells).__setitem__("team_reward", [0.0]), "has metric lists of lengths [1, 3]"),
    (lambda cells: cells[list(cells)[1]]["sweep/policy"].__setitem__(
        "run_2", cells[list(cells)[1]]["sweep/policy"]["run_1"]), "sweep/policy has runs [1, 2] in cell"),
])
def test_rescore_refuses_scores_edited_out_of_shape(smoke, tmp_path, edit, expected):
    """A scores file edited or joined by hand: a one-line error naming what the aggregates cannot use."""
    _, _, out = smoke
    with pytest.raises(ValueError, match=re.escape(expected)):
        protocol.read_scores(_edited_scores(out, tmp_path, edit))


def test_the_figures_leave_matplotlib_settings_as_they_were(smoke, tmp_path):
    import matplotlib.pyplot as plt

    evaluation, result, _ = smoke
    size = plt.rcParams["font.size"]
    with plt.rc_context({"font.size": 7.0}):
        protocol.write_outputs(evaluation, tmp_path, plots=True)
        assert plt.rcParams["font.size"] == 7.0  # a caller's own setting (a notebook's) survives
    assert plt.rcParams["font.size"] == size


def test_evaluate_refuses_to_replace_another_evaluation_in_out(smoke, tmp_path, capsys):
    """A finished evaluation in --out is replaced only by the same one (which writes the same scores)."""
    import shutil

    from tests.conftest import load_script

    _, _, out = smoke  # sweep on smoke, 3 episodes
    folder = tmp_path / "done"
    shutil.copytree(out, folder)
    before = (folder / "scores.json").read_bytes()
    for arguments, differs in ((["bayes", "--episodes", "3"], "policies ['oracle', 'random', 'sweep']"),
                               (["sweep", "--episodes", "4"], "3 episodes per cell"),
                               (["sweep", "--episodes", "3", "--grid", "presets"], "cells of another grid")):
        with pytest.raises(SystemExit) as exit_:
            load_script("evaluate").main([*arguments, "--out", str(folder), "--no-plots"])
        assert exit_.value.code == 2
        assert f"holds the scores of another evaluation ({differs})" in capsys.readouterr().err
        assert (folder / "scores.json").read_bytes() == before
    assert load_script("evaluate").main(["sweep", "--episodes", "3", "--out", str(folder), "--no-plots",
                                         "--workers", "1"]) == 0
    assert protocol.read_scores(folder).rows == protocol.read_scores(out).rows
    # an interrupted evaluation of other policies keeps its finished cells too
    marker = folder / load_script("evaluate").INTERRUPTED
    marker.write_text(json.dumps({"grid": "smoke", "episodes": 3, "policies": {"bayes": []}}))
    with pytest.raises(SystemExit):
        load_script("evaluate").main(["sweep", "--episodes", "3", "--out", str(folder), "--no-plots"])
    assert "an interrupted one of other policies" in capsys.readouterr().err and marker.is_file()


def test_rescoring_a_slimmed_folder_twice_keeps_its_form_and_its_command(smoke, tmp_path):
    """A folder whose scores were gzipped (slim_results) stays gzipped, byte for byte, and its summary keeps
    naming the command that played the episodes, however often it is re-scored."""
    import gzip
    import shutil

    from tests.conftest import load_script

    _, _, out = smoke
    folder = tmp_path / "slim"
    shutil.copytree(out, folder)
    data = (folder / "scores.json").read_bytes()
    (folder / "scores.json.gz").write_bytes(gzip.compress(data, compresslevel=9, mtime=0))
    (folder / "scores.json").unlink()
    played = "sb3-murppo evaluate sweep --grid smoke --episodes 2 --out slim"
    (folder / "summary.md").write_text(f"# Evaluation protocol\n\nCommand: `{played}`\n")
    for _ in range(2):
        assert load_script("evaluate").main(["--rescore", str(folder), "--no-plots"]) == 0
        assert not (folder / "scores.json").exists()
        assert gzip.decompress((folder / "scores.json.gz").read_bytes()) == data
        assert f"re-scored from the episodes of `{played}`" in (folder / "summary.md").read_text()


def test_a_model_that_plays_no_cell_and_paths_with_commas_or_equals(tmp_path, monkeypatch):
    import envs
    from sb3_murppo import MURPPO
    from tests.conftest import TINY_ENV, load_script

    folder = tmp_path / "run=1,a"
    folder.mkdir()
    path = folder / "murppo.zip"
    MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV), n_steps=20, batch_size=20).save(path)
    assert protocol.parse_policy(str(path)).paths == (str(path),)  # the whole text is one path
    assert protocol.parse_policy(f"mine={path}").paths == (str(path),)
    monkeypatch.chdir(folder)  # a folder that holds a model: "mine=" names no path, not this folder
    with pytest.raises(ValueError, match=r"^POLICY 'mine=': no model path given \(NAME=PATH\[,PATH...\]\)$"):
        protocol.parse_policy("mine=")
    with pytest.raises(ValueError, match="is given twice: give each run once$"):  # one run, counted twice
        protocol.parse_policy("mine=murppo.zip,./murppo.zip")
    only_five = [protocol.Cell("easy", 0.0, 0.0, 5, 0)]
    no_cell = r"\(n_uavs, n_sectors, n_sources\)=\[\(3, 8, 1\)\], and no cell of the grid has them"
    with pytest.raises(ValueError, match=no_cell + r" \(the grid's: \[\(5, 8, 1\)\]\); pick a grid with "
                                         r"them: --grid full or presets or sectors or smoke$"):
        protocol.evaluate([protocol.parse_policy(f"mine={path}")], episodes=1, workers=1, progress=False,
                          cells=only_five)
    # a team of 4: no named grid has it; the command refuses it in one line before making --out
    four = folder / "four.zip"
    MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV, n_uavs=4), n_steps=20,
           batch_size=20).save(four)
    with pytest.raises(ValueError, match=r"=\[\(4, 8, 1\)\].*the grid's: \[\(3, 8, 1\), \(5, 8, 1\)\]\); give the "
                                         r"team size: --n-uavs 4 with --grid emitters or full or presets or sectors "
                                         r"or smoke$"):
        protocol.check_policies_fit([protocol.parse_policy(str(four))], "full")
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exit_:
        load_script("evaluate").main([str(four), "--grid", "smoke", "--episodes", "1", "--out", str(out)])
    assert exit_.value.code == 2 and not out.exists()


def test_a_policy_that_fits_no_cell_is_told_the_team_size_and_grids_that_fit_it():
    """With ``--n-uavs`` given, the refusal names the team the models act for instead of grids that --n-uavs
    would change again; with their own team given, the grids that have their sector count."""
    team_of_3, sixteen_sectors = protocol.PolicySpec("mine", ("a.zip",)), protocol.PolicySpec("fine", ("b.zip",))
    shapes = {"a.zip": (3, 8, 1), "b.zip": (3, 16, 1)}
    refusals = [  # (cells, the --n-uavs they were given, the refusal's advice)
        ([protocol.Cell("easy", 0.0, 0.0, 5, 0)], None, "pick a grid with them: --grid full or presets or sectors "
                                                        "or smoke"),
        (protocol.grid_cells("smoke", 5), 5, "they act for a team of 3, not the --n-uavs 5 given: give --n-uavs 3 "
                                             "(with --grid emitters or full or presets or sectors or smoke)"),
    ]
    for cells, n_uavs, where in refusals:
        with pytest.raises(ValueError, match=re.escape(f"; {where}") + "$"):
            protocol.check_policies_fit([team_of_3], cells, shapes, n_uavs=n_uavs)
    with pytest.raises(ValueError, match=re.escape("[(3, 8, 1)]); pick a grid with them: --grid sectors (with "
                                                   "--n-uavs 3)") + "$"):
        protocol.check_policies_fit([sixteen_sectors], protocol.grid_cells("smoke", 3), shapes, n_uavs=3)
    protocol.check_policies_fit([team_of_3], protocol.grid_cells("smoke", 3), shapes, n_uavs=3)  # it fits: no error


def test_a_folder_of_exported_files_is_a_policy_that_scores_as_its_model_greedy(tmp_path):
    """``enjoy.py --export``'s folder is a POLICY: its files alone play the cells, greedy only, with the same
    episodes as the model's greedy mode; a policy mixing the two kinds, or an unreadable manifest, is refused."""
    import envs
    from sb3_murppo import MURPPO
    from tests.conftest import TINY_ENV

    model = MURPPO("MlpPolicy", envs.make_vec_env(n_envs=2, seed=0, **TINY_ENV, scan_memory=0.9), n_steps=20,
                   batch_size=20, seed=0, policy_kwargs=dict(relative_scan=True, relative_move=True))
    model.learn(240)
    model.save(tmp_path / "model.zip")
    model.export_uav_policies(tmp_path / "deploy")
    deployed = protocol.parse_policy(str(tmp_path / "deploy"))
    assert deployed.name == "deploy" and deployed.modes == ("greedy",)
    assert protocol.saved_algorithm(deployed.paths[0]) == "murppo"
    assert protocol.saved_cell_shape(deployed.paths[0]) == protocol.saved_cell_shape(str(tmp_path / "model.zip"))
    assert protocol.model_env_kwargs(deployed.paths[0])["scan_memory"] == 0.9
    cells = [protocol.Cell("easy", 0.0, 0.0, 3, 0), protocol.Cell("easy", 0.0, 0.12, 3, 1)]
    evaluation = protocol.evaluate([protocol.parse_policy(f"model={tmp_path / 'model.zip'}"), deployed], episodes=2,
                                   workers=1, progress=False, cells=cells)
    for cell in cells:
        rows = evaluation.rows[cell.name]
        assert "deploy/sampled" not in rows
        assert rows["deploy/greedy"] == rows["model/greedy"]
    with pytest.raises(ValueError, match=r"model files and folders of exported files in one policy"):
        protocol.parse_policy(f"both={tmp_path / 'model.zip'},{tmp_path / 'deploy'}")
    (tmp_path / "deploy" / "manifest.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"deploy: its manifest.json is not one export_uav_policies wrote"):
        protocol.parse_policy(str(tmp_path / "deploy"))


def test_an_algorithm_folder_given_as_a_run_folder_names_its_runs(tmp_path):
    """``logs/murppo`` (the runs' parent) is not a run: the refusal names the run folders in it that hold models."""
    algo = tmp_path / "murppo"
    for run in ("RadiationSearch-v0_1", "RadiationSearch-v0_2"):
        (algo / run).mkdir(parents=True)
        (algo / run / "RadiationSearch-v0.zip").write_bytes(b"")
    (algo / "RadiationSearch-v0_3").mkdir()  # a failed run's empty folder is not named
    with pytest.raises(ValueError, match=r"^POLICY .*murppo: the run folder holds no model .zip; it holds run folders "
                                         r"with models \(RadiationSearch-v0_1, RadiationSearch-v0_2\): give one of "
                                         r"them, or several as NAME=PATH,PATH$"):
        protocol.parse_policy(str(algo))
    with pytest.raises(ValueError, match=r"RadiationSearch-v0_3: the run folder holds no model .zip$"):
        protocol.parse_policy(str(algo / "RadiationSearch-v0_3"))


def test_a_folder_of_several_models_and_no_final_one_is_not_guessed(tmp_path):
    """A folder with the run's final model plays that; one with a single model file plays it; one with several
    and no final model (compare's models/) is refused, naming them, instead of playing the first by name."""
    models = tmp_path / "models"
    models.mkdir()
    for name in ("murppo_seed0.zip", "murppo_seed1.zip", "ippo_seed0.zip"):
        (models / name).write_bytes(b"")
    with pytest.raises(ValueError, match=r"^POLICY .*models: a folder of 3 model files and no RadiationSearch-v0.zip "
                                         r"\(ippo_seed0.zip, murppo_seed0.zip, murppo_seed1.zip\): give the file, or "
                                         r"several runs of one policy as NAME=PATH,PATH$"):
        protocol.parse_policy(str(models))
    (models / "RadiationSearch-v0.zip").write_bytes(b"")
    assert protocol.model_file(str(models)) == models / "RadiationSearch-v0.zip"
    single = tmp_path / "single"
    single.mkdir()
    (single / "best_model.zip").write_bytes(b"")
    assert protocol.model_file(str(single)) == single / "best_model.zip"


def test_a_policy_with_an_empty_name_is_refused(tmp_path):
    (tmp_path / "model.zip").write_bytes(b"")
    with pytest.raises(ValueError, match=r"an empty NAME before '='; give NAME=PATH\[,PATH...\], or the PATH alone$"):
        protocol.parse_policy(f"={tmp_path / 'model.zip'}")


def test_evaluate_n_uavs_plays_every_cell_of_the_grid_with_that_team(tmp_path, capsys):
    """``--n-uavs M`` gives every cell of the grid a team of M (``full``'s team-size axis collapses into it): a
    team trained at another size is scored on the grid's cells; a size that cannot localize, or that a cell's
    config refuses, is a one-line usage error before --out is made."""
    import envs
    from sb3_murppo import MURPPO
    from tests.conftest import TINY_ENV, load_script

    smoke = protocol.grid_cells("smoke")
    four = protocol.grid_cells("smoke", n_uavs=4)
    assert [cell.n_uavs for cell in four] == [4] * len(smoke)
    assert [dataclasses.replace(cell, n_uavs=3) for cell in four] == smoke
    full = protocol.grid_cells("full")
    assert len(protocol.grid_cells("full", n_uavs=4)) == len(full) // 2  # its 3 and 5 become one 4
    assert [cell.n_uavs for cell in protocol.grid_cells("full", n_uavs=3)] == [3] * (len(full) // 2)
    path = tmp_path / "four.zip"
    MURPPO("MlpPolicy", envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV, n_uavs=4), n_steps=20,
           batch_size=20).save(path)
    evaluate = load_script("evaluate").main
    out = tmp_path / "scores"
    assert evaluate([f"four={path}", "--grid", "smoke", "--n-uavs", "4", "--episodes", "1", "--workers", "1",
                     "--out", str(out), "--no-plots"]) == 0
    scores = protocol.read_scores(out)
    assert [cell.name for cell in scores.cells] == [cell.name for cell in four]
    assert "1 fixed episode each (seed 500000);" in (out / "summary.md").read_text()
    assert set(scores.rows[four[0].name]) == {"random/policy", "oracle/policy", "four/greedy", "four/sampled"}
    capsys.readouterr()
    # the same policies at another team size are another evaluation: the command refuses to replace these scores
    other_evaluation = load_script("evaluate").other_evaluation
    run = {"grid": "smoke", "n_uavs": 4, "episodes": 1, "policies": {"four": [str(path)]}}
    assert other_evaluation(out, run, protocol) is None  # the same one: played again, the same scores
    assert other_evaluation(out, {**run, "n_uavs": 5}, protocol) == "cells of another grid"
    for n_uavs, message in (("2", "--n-uavs 2: a team of fewer than 3 UAVs never localizes (eq. 16 needs 3 "
                                  "detecting at once); allowed is an integer >= 3"),
                            ("0", "--n-uavs 0: allowed is an integer >= 3"),
                            ("5", "its models act for (n_uavs, n_sectors, n_sources)=[(4, 8, 1)], and no cell of "
                                  "the grid has them (the grid's: [(5, 8, 1)]); they act for a team of 4, not the "
                                  "--n-uavs 5 given: give --n-uavs 4 (with --grid emitters")):
        never = tmp_path / f"never{n_uavs}"
        with pytest.raises(SystemExit) as exit_:
            evaluate([f"four={path}", "--grid", "smoke", "--n-uavs", n_uavs, "--episodes", "1", "--out", str(never)])
        error = capsys.readouterr().err.strip().splitlines()[-1]
        assert exit_.value.code == 2 and message in error and not never.exists(), error
    with pytest.raises(ValueError, match=r"^--n-uavs 200000: in cell paper,sigma=0,density=0.12,m=200000,city=0: "
                                         r"RadiationSearchConfig.safe_distance=1.0 is invalid"):
        protocol.grid_cells("smoke", n_uavs=200000)


def test_the_sectors_grid_and_a_model_that_plays_only_its_own_sector_count(tmp_path):
    import envs
    from sb3_murppo import MURPPO
    from tests.conftest import TINY_ENV

    cells = protocol.grid_cells("sectors")
    assert [(c.scenario, c.n_sectors) for c in cells] == [(s, n) for s in ("paper", "hard") for n in (4, 8, 16, 32)]
    assert cells[1].name == "paper,sigma=0,density=0.12,m=3,city=0"  # 8 sectors: the name as before
    assert cells[2].name == "paper,sigma=0,density=0.12,m=3,city=0,sectors=16"
    assert all(protocol.cell_from_name(cell.name) == cell for cell in cells)
    assert cells[2].env_kwargs({"n_sectors": 4, "scan_memory": 0.9})["n_sectors"] == 16
    venv = envs.make_vec_env(n_envs=1, seed=0, **TINY_ENV, n_sectors=16)
    MURPPO("MlpPolicy", venv, n_steps=20, batch_size=20, seed=0).save(tmp_path / "m16.zip")
    assert protocol.saved_cell_shape(str(tmp_path / "m16.zip")) == (3, 16, 1)
    evaluation = protocol.evaluate([protocol.parse_policy(f"m16={tmp_path / 'm16.zip'}")], grid="sectors", episodes=1,
                                   workers=1, progress=False)
    assert [cell.name for cell in evaluation.cells] == [cells[2].name, cells[6].name]
    with pytest.raises(ValueError, match=r"\(n_uavs, n_sectors, n_sources\)=\[\(3, 16, 1\)\]"):
        protocol.evaluate([protocol.parse_policy(str(tmp_path / "m16.zip"))], grid="smoke", episodes=1, workers=1,
                          progress=False)


def test_an_interrupted_evaluation_keeps_its_finished_cells_and_resumes(tmp_path, monkeypatch, capsys):
    """Ctrl-C writes the cells whose every task finished and exits 130; the same command then plays only the
    other cells, and the result equals an uninterrupted run's."""
    import json

    import sb3_murppo.engines as engines
    from sb3_murppo.scripts import cli

    real = engines.run_tasks
    played: list[str] = []

    def interrupted_after(count):
        def run(tasks, **kwargs):
            for index, outcome in enumerate(real(tasks, **kwargs)):
                if index == count:
                    raise KeyboardInterrupt
                played.append(outcome.task.name)
                yield outcome
        return run

    command = ["evaluate", "sweep", "--grid", "smoke", "--episodes", "2", "--workers", "1", "--no-plots"]
    monkeypatch.setattr(engines, "run_tasks", interrupted_after(7))  # 3 tasks a cell: 2 cells and a task
    assert cli.main([*command, "--out", str(tmp_path / "run")]) == 130
    assert "2 of 4 cells that finished" in capsys.readouterr().err
    marker = json.loads((tmp_path / "run" / "interrupted.json").read_text())
    assert len(marker["finished_cells"]) == 2 and marker["cells"] == 4
    assert len(protocol.read_scores(tmp_path / "run").cells) == 2
    first = list(played)
    played.clear()
    monkeypatch.setattr(engines, "run_tasks", interrupted_after(10 ** 6))
    assert cli.main([*command, "--out", str(tmp_path / "run")]) == 0
    assert len(played) == 12 - 6 and not set(played) & set(first[:6])  # only the unfinished cells' tasks
    assert not (tmp_path / "run" / "interrupted.json").exists()
    assert cli.main([*command, "--out", str(tmp_path / "whole")]) == 0
    resumed, whole = protocol.read_scores(tmp_path / "run"), protocol.read_scores(tmp_path / "whole")
    assert [c.name for c in resumed.cells] == [c.name for c in whole.cells]
    assert resumed.rows == whole.rows
