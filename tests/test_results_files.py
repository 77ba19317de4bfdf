"""Committed results folders: slim_results.py summarises curves and records, and plot.py reads the result."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from tests.conftest import ROOT, load_script
from tests.test_bad_inputs import assert_refused, checksums


def _compare_folder(folder: Path) -> None:
    folder.mkdir()
    (folder / "curves.csv").write_text("run,algo,seed,episode,localization_rate,team_reward,reward_uav_0\n"
                                       "murppo,murppo,0,0,0.25,-43.88130569458008,-15.134584426879883\n"
                                       "murppo,murppo,0,1,0.5,12.004999,3.0\n")
    (folder / "kl.csv").write_text("run,algo,seed,update,timesteps,approx_kl_uav_0\nmurppo,murppo,0,0,300,"
                                   "0.0012345678\n")
    (folder / "scores.json").write_text(json.dumps({"RadiationSearch-v0": {"cell": {}}}))
    (folder / "runs").mkdir()
    (folder / "runs" / "murppo_seed0.json").write_text("{}")


def test_slim_results_summarises_and_plot_reads_it(tmp_path):
    slim, plot = load_script("slim_results"), load_script("plot")
    folder = tmp_path / "paper"
    _compare_folder(folder)
    assert slim.main([str(tmp_path)]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["curves.csv.gz", "kl.csv.gz", "scores.json.gz"]
    rows = plot.read_csv(folder / "curves.csv")
    assert [(r["localization_rate"], r["team_reward"], r["reward_uav_0"]) for r in rows] == [
        ("0.25", "-43.88", "-15.13"), ("0.5", "12.00", "3.00")]
    assert plot.read_csv(folder / "kl.csv")[0]["approx_kl_uav_0"] == "0.001235"
    assert json.loads(gzip.decompress((folder / "scores.json.gz").read_bytes())) == {"RadiationSearch-v0": {"cell": {}}}
    assert plot.has_csv(folder / "curves.csv") and not plot.has_csv(folder / "final_eval.csv")


def test_slim_results_writes_the_same_bytes_every_time(tmp_path):
    slim = load_script("slim_results")
    outputs = []
    for name in ("a", "b"):
        _compare_folder(tmp_path / name)
        slim.main([str(tmp_path / name)])
        outputs.append((tmp_path / name / "curves.csv.gz").read_bytes())
    assert outputs[0] == outputs[1]


def test_committed_results_are_slim():
    """The tree carries no full-precision curves or run records (docs/development.md, results folders)."""
    results = ROOT / "docs" / "results"
    assert not list(results.rglob("curves.csv")) and not list(results.rglob("runs/*.json"))
    size = sum(p.stat().st_size for p in (ROOT / "docs").rglob("*") if p.is_file())
    assert size <= 25e6, f"docs/ holds {size / 1e6:.1f} MB"


def _titled(folder: Path, title: str) -> Path:
    _compare_folder(folder)
    (folder / "results.md").write_text(title + "\n\nCommand: ...\n")
    return folder


def test_plot_takes_the_folders_scenario_from_its_results_md(tmp_path, monkeypatch):
    from sb3_murppo.scripts.compare import RESULTS_TITLE, results_scenario

    plot = load_script("plot")
    hard = _titled(tmp_path / "hard", RESULTS_TITLE.format(scenario="hard", m=4))
    older = _titled(tmp_path / "older", "# Comparison on the `easy` scenario")  # titles before the team size
    untitled = tmp_path / "untitled"
    _compare_folder(untitled)
    assert [results_scenario(f) for f in (hard, older, untitled)] == ["hard", "easy", None]
    drawn = []
    monkeypatch.setattr(plot, "make_figures", lambda folder, scenario, **kwargs: drawn.append(scenario) or [])
    for arguments in ([str(hard)], [str(hard), "--scenario", "hard"], [str(untitled)]):
        assert plot.main(arguments) == 0
    assert drawn == ["hard", "hard", "paper"]


def test_plot_refuses_a_scenario_the_folder_did_not_train_on(tmp_path, capsys):
    from sb3_murppo.scripts.compare import RESULTS_TITLE

    plot = load_script("plot")
    hard = _titled(tmp_path / "hard", RESULTS_TITLE.format(scenario="hard", m=3))
    paper = _titled(tmp_path / "paper", RESULTS_TITLE.format(scenario="paper", m=3))
    before = checksums(tmp_path)
    assert_refused(plot.main, [str(hard), "--scenario", "paper"],
                   f"--scenario paper: the runs in {hard} trained on hard (its results.md); allowed is hard", capsys)
    assert_refused(plot.main, [str(paper), "--add", str(hard)],
                   "--add: the folders' runs trained on different scenarios (hard, paper)", capsys)
    assert checksums(tmp_path) == before


def test_the_curves_moving_average_fits_a_short_run(capsys):
    """A window as long as a run would leave one point of its curve: a quarter of the shortest run instead."""
    plot = load_script("plot")

    def episodes(run: str, n: int) -> list[dict]:
        return [{"run": run, "seed": "0", "episode": str(i)} for i in range(n)]

    assert plot.curve_window(20, episodes("murppo", 3000)) == 20 and capsys.readouterr().err == ""
    assert plot.curve_window(20, episodes("murppo", 20) + episodes("ippo", 400)) == 5
    assert ("a moving average over 20 episodes is over a quarter of the shortest run (20 episodes): the curves "
            "average over 5 episodes") in capsys.readouterr().err
    assert plot.curve_window(20, episodes("murppo", 2)) == 1
    assert "(2 episodes): the curves average over 1 episode" in capsys.readouterr().err
    assert plot.curve_window(5, episodes("murppo", 1), "update") == 1  # Figure 8's KL, one row per update
    assert ("a moving average over 5 updates is over a quarter of the shortest run (1 update): the curves average "
            "over 1 update") in capsys.readouterr().err


def test_plot_says_which_figures_it_leaves_out(tmp_path, capsys):
    plot = load_script("plot")
    folder = tmp_path / "paper"
    _compare_folder(folder)  # curves and KL of MURPPO, no model file
    written = plot.make_figures(folder)
    assert [p.name for p in written] == ["figure6_rewards.png", "figure7_localization_rate.png", "figure8_kl.png"]
    err = capsys.readouterr().err
    assert "plot: Figure 5 left out: no MURPPO seed 0 model" in err and "Figure 8" not in err
    (folder / "kl.csv").unlink()
    assert [p.name for p in plot.make_figures(folder)] == ["figure6_rewards.png", "figure7_localization_rate.png"]
    assert f"plot: Figure 8 left out: {folder / 'kl.csv'} is missing" in capsys.readouterr().err
