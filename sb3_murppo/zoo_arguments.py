"""The rl-zoo integration's command-line pieces that a parser needs before any work (its key:value action, and
where the shipped hyperparameter files are): light to import (numpy, torch, SB3, rl-zoo3 and Optuna stay out),
so that ``train.py --help``, ``enjoy.py --help``, ``sb3-murppo compare --help`` and argparse's usage errors
answer at once. :mod:`sb3_murppo.zoo` re-exports them."""

from __future__ import annotations

import argparse
import re
from importlib import resources
from pathlib import Path

LINEAR_SCHEDULE = re.compile(r"lin_[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
"""rl-zoo3's linear schedule string, ``lin_<number>``."""

OBJECTIVE_BATCHES = 3
"""Evaluation batches (of ``--eval-episodes`` episodes) that a finished trial's objective averages."""


def refuse_a_second_use(parser: argparse.ArgumentParser, namespace: argparse.Namespace, action: argparse.Action,
                        option_string: str | None, what: str) -> None:
    """A usage error where ``action``'s flag was given before on this command line: argparse's store actions
    keep the last list, so the first would be dropped without a word. (argparse sets every default before
    the first flag is read, so a value that is not the default object came from an earlier use.)"""
    if getattr(namespace, action.dest, action.default) is not action.default:
        parser.error(f"{option_string} is given twice, and the second would replace the first; give all its "
                     f"{what} after one {option_string}")


class ListOnce(argparse.Action):
    """A list flag or positional (``nargs="+"``) whose values are each given once and the flag once: a value
    repeated (``--algos murppo ippo murppo``) or the flag repeated (``--policies sweep --policies oracle``,
    which argparse's store would shorten to the second list) is a one-line usage error."""

    def __call__(self, parser, namespace, values, option_string=None):
        refuse_a_second_use(parser, namespace, self, option_string, "values")
        values = list(values)
        repeated = [value for index, value in enumerate(values) if value in values[:index]]
        if repeated:
            given, twice = " ".join(map(str, values)), ", ".join(map(str, dict.fromkeys(repeated)))
            parser.error(f"{option_string or self.metavar or self.dest} {given}: {twice} given more than once; "
                         "give each once")
        setattr(namespace, self.dest, values)


class CheckedStoreDict(argparse.Action):
    """rl-zoo3's ``key:value`` argparse action (``rl_zoo3.utils.StoreDict``); a value that is not a Python
    expression, a key given twice, or the flag itself given twice (whose second list would replace the first)
    is a one-line usage error.

    rl-zoo3's action does the parsing, built when a value is given: its module imports SB3 and torch, which a
    parser that only prints its help does not need."""

    def __call__(self, parser, namespace, values, option_string=None):
        from rl_zoo3.utils import StoreDict

        refuse_a_second_use(parser, namespace, self, option_string, "key:value pairs")
        keys = set()
        quoted = []
        for argument in values:
            if ":" not in argument:
                parser.error(f"{option_string} {argument}: expected key:value")
            key, value = argument.split(":", 1)
            if key in keys:  # StoreDict would keep the last one silently
                parser.error(f"{option_string}: {key} is given twice; give each key once")
            keys.add(key)
            # a bare rl-zoo3 schedule (learning_rate:lin_3e-4) is the string it names: eval would read a name
            quoted.append(f"{key}:{value!r}" if LINEAR_SCHEDULE.fullmatch(value) else argument)
        values = quoted
        try:
            StoreDict(self.option_strings, self.dest, nargs=self.nargs)(parser, namespace, values, option_string)
        except Exception as error:
            # a bare word (scenario:hard) is read as a name: say how a string is written
            bare = [argument.split(":", 1) for argument in values
                    if isinstance(error, NameError) and argument.split(":", 1)[1] == error.name]
            hint = f"; a string is quoted: {bare[0][0]}:\"'{bare[0][1]}'\"" if bare else ""
            parser.error(f"{option_string} {' '.join(values)}: each value must be a Python literal, e.g. 0.001, "
                         f"'paper' or \"dict(net_arch=[64, 64])\" ({type(error).__name__}: {error}){hint}")


def hyperparams_path(algo: str, learned: bool = False) -> Path:
    """The shipped ``hyperparams/<algo>.yml`` (the paper's setting) or ``hyperparams/learned/<algo>.yml``; a
    name with a folder, ``archive/<algo>-<name>``, is ``hyperparams/archive/<algo>-<name>.yml`` either way.

    Installed, they are package data (``sb3_murppo.hyperparams``); run from a source checkout
    (``python train.py`` puts the checkout first on ``sys.path``), the top-level ``hyperparams/`` folder.
    """
    try:
        folder = Path(str(resources.files("sb3_murppo.hyperparams")))
    except ModuleNotFoundError:
        folder = Path(__file__).resolve().parent.parent / "hyperparams"
    if "/" in algo:
        path = folder / f"{algo}.yml"
    else:
        path = folder / "learned" / f"{algo}.yml" if learned else folder / f"{algo}.yml"
    if not path.is_file():
        kind = "learned configuration" if learned else "hyperparameter file"
        raise FileNotFoundError(f"no {kind} for --algo {algo} ({path})")
    return path
