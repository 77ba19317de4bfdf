"""Help texts and compact output: every flag shows its default, no reST markup or private names."""

from __future__ import annotations

import sys

import pytest

from envs.config import counted
from sb3_murppo.common.learning.training_output import CompactOutputFormat
from sb3_murppo.scripts import enjoy, train
from sb3_murppo.scripts.help import HelpFormatter, flags_set, plain_text
from tests.conftest import load_script

PARSERS = {"train.py": train.build_parser, "enjoy.py": enjoy.build_parser}


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_every_option_with_a_value_shows_its_default(name):
    parser = PARSERS[name]()
    assert parser.formatter_class is HelpFormatter
    for action in parser._actions:
        if not action.option_strings or action.nargs == 0 or action.default in (None, False, ""):
            continue
        shown = parser._get_formatter()._get_help_string(action)
        assert "default" in (shown or ""), f"{name} {action.option_strings[0]} hides its default"


@pytest.mark.parametrize("script", ["evaluate", "compare", "bench_env", "bench_env_target", "bench_eval",
                                    "bench_stacked", "plot", "diagnose"])
def test_help_has_no_markup(script, capsys, monkeypatch):
    module = load_script(script)
    monkeypatch.setattr(sys, "argv", [f"{script}.py", "--help"])
    with pytest.raises(SystemExit) as done:
        module.main()
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "``" not in text and ":class:" not in text and ":func:" not in text
    assert "(default:" in text or script == "diagnose"


def test_train_and_enjoy_help_have_no_markup(capsys):
    for parser in (train.build_parser(), enjoy.build_parser()):
        text = parser.format_help()
        assert "``" not in text and ":class:" not in text


def test_the_command_lists_its_subcommands(capsys):
    from sb3_murppo.scripts import cli

    assert cli.main(["--help"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: sb3-murppo {train,enjoy,evaluate,compare,plot}")
    assert all(f"sb3-murppo {name}" in text for name in cli.SUBCOMMANDS) and "``" not in text
    assert cli.main([]) == 2  # no subcommand: the usage, and argparse's status for a usage error


def test_an_unknown_subcommand_names_the_allowed_ones(capsys):
    from sb3_murppo.scripts import cli

    assert cli.main(["trian", "--algo", "murppo"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "sb3-murppo: error: subcommand 'trian': choose one of train, enjoy, evaluate, compare, plot")


@pytest.mark.parametrize("name", ["train", "enjoy", "evaluate", "compare", "plot"])
def test_each_subcommand_runs_its_command_line(name, capsys, monkeypatch):
    """``sb3-murppo NAME --help`` is the command's own help, under the name ``sb3-murppo NAME``."""
    from sb3_murppo.scripts import cli

    monkeypatch.setattr(sys, "argv", ["sb3-murppo", name, "--help"])
    with pytest.raises(SystemExit) as done:
        cli.main()
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: sb3-murppo {name} ") and "(default:" in text


@pytest.mark.parametrize("arguments, expected", [
    ([], []),
    (["-f", "logs"], ["--folder"]),  # the default value, written: set
    (["-flogs"], ["--folder"]),
    (["--folder=logs"], ["--folder"]),
    (["--fold", "logs"], ["--folder"]),  # an abbreviation argparse takes
    (["--exp-id", "0", "-f", "other"], ["--folder", "--exp-id"]),  # in the order of the flags asked about
    (["--model", "x.zip", "-f", "logs"], ["--folder"]),
    (["--", "-f"], []),  # after "--", positional
])
def test_flags_set_sees_every_spelling_of_a_flag(arguments, expected):
    """A flag counts as set when written in any form argparse accepts, even with its default value."""
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("-f", "--folder", default="logs")
    parser.add_argument("--exp-id", type=int, default=0)
    parser.add_argument("--model", nargs="?")
    parser.add_argument("rest", nargs="*")
    args = parser.parse_args(arguments)
    assert flags_set(parser, args, ("--folder", "--exp-id"), arguments) == expected


def test_counted_puts_the_noun_in_the_plural_unless_one():
    assert [counted(n, "run") for n in (0, 1, 2)] == ["0 runs", "1 run", "2 runs"]
    assert counted(1, "finished run") == "1 finished run"


def test_plain_text_strips_roles_and_literals():
    assert plain_text("Use ``envs.make_vec_env`` or :class:`~envs.world.World` and :func:`evaluate`.") == (
        "Use envs.make_vec_env or envs.world.World and evaluate.")


def test_unknown_hyperparameter_lists_no_private_names(tmp_path):
    from sb3_murppo.zoo import TeamExperimentManager

    args = train.build_parser().parse_args(["--algo", "murppo"])
    manager = TeamExperimentManager(args, "murppo", "RadiationSearch-v0", str(tmp_path), "", 1200, -1, 1, -1,
                                    {"lerning_rate": 0.1}, {"max_steps": 20}, None, "", False, None, None, 1, None,
                                    1, "tpe", "median", None, seed=0, verbose=0)
    with pytest.raises(ValueError, match="lerning_rate") as error:
        manager.setup_experiment()
    assert "_init_setup_model" not in str(error.value) and "learning_rate" in str(error.value)


def test_compact_output_is_one_line_per_dump(capsys):
    writer = CompactOutputFormat(total_timesteps=9600)
    writer.write({"time/total_timesteps": 4800, "rollout/localization_rate": 0.5, "rollout/exploration_eps": 0.85,
                  "time/fps": 1234.5, "train/loss": 1.0}, {}, 4800)
    writer.write({"eval/localization_rate": 0.7}, {}, 4800)  # an evaluation's dump: its callback prints it
    assert capsys.readouterr().out == (
        "timesteps 4,800/9,600 | training rate 0.500 | ε 0.850 | 1,234 steps/s\n")


def test_count_error_names_the_first_flag_that_is_not_a_count():
    from argparse import Namespace

    from sb3_murppo.scripts.help import count_error

    args = Namespace(episodes=3, workers=0, seeds=-2, n_jobs=0, window=None, teams=[3, 0])
    assert count_error(args, "--episodes", "--window") is None  # None: a flag left unset
    assert count_error(args, "--episodes", "--workers", "--seeds") == "--workers 0: an integer >= 1"
    assert count_error(args, "--n-jobs", hints={"--n-jobs": "parallel jobs"}) == \
        "--n-jobs 0: an integer >= 1 (parallel jobs)"
    assert count_error(args, "--teams") == "--teams 3 0: each an integer >= 1"
    assert count_error(Namespace(teams=[3, 6]), "--teams") is None


@pytest.mark.parametrize("script, arguments, expected", [
    ("bench_train", ["--n-epochs", "0"], "--n-epochs 0: an integer >= 1"),
    ("bench_train", ["--teams", "3", "0"], "--teams 3 0: each an integer >= 1"),
    ("bench_eval", ["--episodes", "0"], "--episodes 0: an integer >= 1"),
    ("bench_stacked", ["--repeats", "0"], "--repeats 0: an integer >= 1"),
    ("bench_tuning", ["--timesteps", "0"], "--timesteps 0: an integer >= 1"),
    ("bench_engines", ["--workers", "0"], "--workers 0: an integer >= 1"),
    ("bench_env_target", ["--first-release", ".", "--rounds", "0"], "--rounds 0: an integer >= 1"),
    ("stacked_equality", ["--cases", "-1"], "--cases -1: an integer >= 1"),
    ("reference_rates", ["--episodes", "0"], "--episodes 0: an integer >= 1"),
    ("diagnose", ["murppo=model.zip", "--episodes", "0"], "--episodes 0: an integer >= 1"),
    ("evaluate", ["murppo=model.zip", "--out", "unused", "--workers", "0"], "--workers 0: an integer >= 1"),
])
def test_every_command_line_refuses_a_count_below_one_in_the_same_words(script, arguments, expected, capsys,
                                                                        monkeypatch):
    module = load_script(script)
    monkeypatch.setattr(sys, "argv", [f"{script}.py", *arguments])
    with pytest.raises(SystemExit) as done:
        module.main()
    assert done.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.endswith(f"error: {expected}")
