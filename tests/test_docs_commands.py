"""Every command line the README and docs/ show is taken by today's parsers: a flag renamed or removed, or a
value a flag no longer accepts, fails here instead of in a reader's terminal.

The commands are read from the fenced code blocks and the inline code of README.md and docs/*.md. Each is
parsed by its own command's parser and stopped there, so nothing trains. Placeholders a page writes in
capitals (``--seed S``, ``-f LOGS``) and optional groups in brackets (``[--algo ippo]``) are filled in.
"""

from __future__ import annotations

import argparse
import inspect
import re
import shlex
import sys
from pathlib import Path

import pytest

from tests.conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# a command line starts with one of the package's programs
PROGRAM = re.compile(r"(python (?:train|enjoy)\.py|python benchmarks/\w+\.py|sb3-murppo|python -m sb3_murppo[\w.]*)"
                     r"(?=\s|$)")
# N, S, LOGS, $S, ${B}: what the reader fills in (a word of capitals, not the R of RadiationSearch)
PLACEHOLDER = re.compile(r"(?<![A-Za-z0-9])\$?\{?[A-Z][A-Z_]*\}?(?![a-z0-9])")
# placeholders a flag restricts to its choices (--scenario NAME, --algos ALGO); the others take "1"
FILLED = {"NAME": "paper", "ALGO": "murppo"}


def command_lines(text: str) -> list[str]:
    """The page's command lines: each line of its code blocks (``\\``-continued lines joined), each inline code
    span, split at ``&&`` and ``;``, that starts with a program of the package."""
    blocks = re.findall(r"```[^\n]*\n(.*?)```", text, re.S)
    pieces = [line for block in blocks for line in block.replace("\\\n", " ").splitlines()]
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    pieces += [" ".join(span.split()) for span in re.findall(r"`([^`]+)`", prose)]
    lines = []
    for piece in pieces:
        for part in re.split(r"&&|;", piece):
            part = part.strip().removeprefix("$ ")
            if PROGRAM.match(part):
                lines.append(part)
    return lines


def is_a_mention(words: list[str]) -> bool:
    """A program named in prose, not run: ``python train.py``, ``sb3-murppo compare``,
    ``python -m sb3_murppo.experiments.NAME``."""
    program = words[:3] if words[:2] == ["python", "-m"] else words[:2]
    return len(words) <= len(program) or any(PLACEHOLDER.fullmatch(part) for part in program[-1].split("."))


def filled_in(words: list[str]) -> list[str]:
    """The arguments as a reader would type them: brackets of optional groups dropped, ``...`` left out, one
    choice of ``a|b`` and each capital placeholder filled in."""
    arguments = []
    for word in words:
        word = word.strip("[]").split("|")[0]
        if word in ("", "...", "…"):
            continue
        if not word.startswith("-"):  # a flag (-P, -optimize) is written as it is
            word = PLACEHOLDER.sub(lambda match: FILLED.get(match.group(0).strip("${}"), "1"), word)
        arguments.append(word)
    return arguments


def program_and_arguments(line: str) -> tuple[str, list[str]] | None:
    """The command (a name for :func:`tests.conftest.load_script`) whose ``main`` parses ``line`` and the
    arguments to give it, or None for a mention."""
    words = shlex.split(line, comments=True)
    if "$(" in line or is_a_mention(words):
        return None  # a shell substitution is the reader's to run; a mention runs nothing
    if words[:2] == ["python", "-m"]:
        module = words[2].removeprefix("sb3_murppo").lstrip(".")
        name, arguments = (module.split(".")[-1], words[3:]) if module else ("cli", words[3:])
    elif words[0] == "sb3-murppo":
        name, arguments = "cli", words[1:]
    else:
        name, arguments = Path(words[1]).stem, words[2:]
    return name, filled_in(arguments)


SHOWN = sorted({(page.name, line) for page in PAGES for line in command_lines(page.read_text())})
# a script the pages run from an earlier commit's worktree, not from this tree (docs/benchmarks.md: the
# hand-over, tried and dropped at c213286)
AT_ANOTHER_COMMIT = {"bench_hand_over"}
DOCUMENTED = [(page, line) for page, line in SHOWN
              if (command := program_and_arguments(line)) is not None and command[0] not in AT_ANOTHER_COMMIT]


class Parsed(Exception):
    """Raised by the patched ``parse_args`` once a command's arguments are parsed: nothing runs after it."""


def test_the_pages_show_command_lines():
    pages = {page for page, _ in DOCUMENTED}
    assert {"README.md", "results.md", "benchmarks.md", "deployment.md", "cluster.md"} <= pages
    assert len(DOCUMENTED) > 40 and len(SHOWN) > len(DOCUMENTED)  # the mentions are left out


def test_placeholders_and_optional_groups_are_filled_in():
    assert filled_in(shlex.split("--seed S [--threads T] --vec-env batched|supersuit ... -f ${L}_1")) == [
        "--seed", "1", "--threads", "1", "--vec-env", "batched", "-f", "1_1"]
    assert filled_in(["--scenario", "NAME"]) == ["--scenario", "paper"]
    assert filled_in(["-P", "logs/murppo/RadiationSearch-v0_1", "MODEL.zip"]) == [
        "-P", "logs/murppo/RadiationSearch-v0_1", "1.zip"]
    assert command_lines("Run `python train.py --algo murppo\n --seed 0` or\n```\npip install -e . && "
                         "sb3-murppo plot results \\\n --out x   # the figures\n```") == [
        "sb3-murppo plot results   --out x   # the figures", "python train.py --algo murppo --seed 0"]
    assert program_and_arguments("python train.py") is None
    assert program_and_arguments("python -m sb3_murppo.experiments.NAME") is None
    assert program_and_arguments("python -m sb3_murppo evaluate --rescore F") == ("cli", ["evaluate", "--rescore", "1"])
    assert not (ROOT / "benchmarks" / "bench_hand_over.py").exists()  # AT_ANOTHER_COMMIT is still elsewhere


@pytest.mark.parametrize(("page", "line"), DOCUMENTED)
def test_a_documented_command_line_parses(page, line, monkeypatch, capsys):
    name, arguments = program_and_arguments(line)
    module = load_script(name)
    parse_args = argparse.ArgumentParser.parse_args

    def parse_and_stop(self, args=None, namespace=None):
        self.allow_abbrev = False  # a page writes each flag out whole, as its --help names it
        raise Parsed(parse_args(self, args, namespace))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_and_stop)
    monkeypatch.setattr(sys, "argv", [name, *arguments])
    with pytest.raises(Parsed):
        try:
            module.main(arguments) if inspect.signature(module.main).parameters else module.main()
        except SystemExit as refused:
            pytest.fail(f"{page}: `{line}` is refused ({refused.code}): {capsys.readouterr().err.strip()}")


def python_examples(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), re.S)


def test_the_readme_and_deployment_python_examples_run(tmp_path, monkeypatch):
    """The README's library example, trained for one rollout instead of 1000 episodes, then docs/deployment.md's
    "Running a file" on the file it exported, given one of the env's observations where it writes ``[...]``."""
    (library,) = python_examples(ROOT / "README.md")
    (running,) = python_examples(ROOT / "docs" / "deployment.md")
    assert "1000 * 100 * 3" in library and "torch.tensor([...])" in running
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(library.replace("1000 * 100 * 3", "1 * 100 * 3"), "README.md", "exec"), namespace)
    assert (tmp_path / "murppo_paper.zip").is_file() and (tmp_path / "deploy" / "uav_0.pt").is_file()
    assert namespace["actions"].shape == (4 * 3, 2)
    observations = namespace["venv"].reset()
    played = namespace | {"observation": observations[0]}  # UAV 0 of copy 0 (slot = copy * m + agent)
    exec(compile(running.replace("[...]", "observation"), "deployment.md", "exec"), played)
    greedy, _ = namespace["model"].predict(observations, deterministic=True)
    assert [played["move"], played["scan"]] == greedy[0].tolist()
