"""One help style for every command line: the description without reST markup, and every flag's default."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable

from envs.contract import POSITIVE_INT_ALLOWED, is_positive_int

_ROLE = re.compile(r":(?:func|class|meth|mod|attr|data|obj):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


def plain_text(doc: str | None) -> str:
    """A module docstring as terminal text: ``code`` and :role:`name` become code and name."""
    return _LITERAL.sub(r"\1", _ROLE.sub(r"\1", doc or "")).strip()


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """argparse's two standard formatters together: the description's own line breaks, and
    "(default: ...)" after every flag's help."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default in (None, False, "") or action.nargs == 0 or "(default" in (action.help or ""):
            return action.help  # a switch, a value unset unless given, or a help that states its default
        return super()._get_help_string(action)


def command_parser(doc: str | None, **kwargs) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` with the module docstring as its description, in this help style."""
    return argparse.ArgumentParser(description=plain_text(doc), formatter_class=HelpFormatter, **kwargs)


def flags_set(parser: argparse.ArgumentParser, args: argparse.Namespace, flags,
              arguments: list[str] | None = None) -> list[str]:
    """The ``flags`` (``--name`` each) that a command line set, in their order: a value other than the parser's
    default (an abbreviated flag too), or, given the command's ``arguments``, the flag written out even with its
    default value, in any spelling argparse takes (its short form, ``-fVALUE``, ``--name=VALUE``, an
    abbreviation where the parser allows them)."""
    # argparse lists a parser's actions only in _actions (no public accessor); its own parse reads them there
    actions = {option: action for action in parser._actions for option in action.option_strings}
    long_options = [option for option in actions if option.startswith("--")]

    def action_written(argument: str) -> argparse.Action | None:
        if not argument.startswith("-") or argument == "--":
            return None
        name = argument.split("=", 1)[0]
        if name in actions:
            return actions[name]
        if name.startswith("--"):
            prefixed = [option for option in long_options if option.startswith(name)]
            return actions[prefixed[0]] if parser.allow_abbrev and len(prefixed) == 1 else None
        return actions.get(argument[:2])  # a short flag with its value attached: -flogs

    written = set()
    for argument in arguments or ():
        if argument == "--":  # what follows is positional
            break
        if (action := action_written(argument)) is not None:
            written.add(action.dest)

    def dest(flag: str) -> str:
        return actions[flag].dest if flag in actions else flag.lstrip("-").replace("-", "_")

    return [flag for flag in flags
            if getattr(args, dest(flag)) != parser.get_default(dest(flag)) or dest(flag) in written]


def count_error(args: argparse.Namespace, *flags: str, hints: dict[str, str] | None = None) -> str | None:
    """The one-line error of the first of ``flags`` (``--name`` each) whose value is not a count, an integer >= 1
    (``envs.contract.POSITIVE_INT_ALLOWED``), naming the flag, its value and what it takes, with the flag's hint
    from ``hints`` after it; or None. A flag left unset (None) passes; a list (``nargs``) needs every item >= 1.
    Every command line checks its counts (episodes, seeds, workers, trials, copies, ...) with it."""
    for flag in flags:
        value = getattr(args, flag.lstrip("-").replace("-", "_"))
        if value is None or all(map(is_positive_int, value if isinstance(value, list) else [value])):
            continue
        shown = " ".join(map(str, value)) if isinstance(value, list) else value
        allowed = f"each {POSITIVE_INT_ALLOWED}" if isinstance(value, list) else POSITIVE_INT_ALLOWED
        hint = f" ({hints[flag]})" if hints and flag in hints else ""
        return f"{flag} {shown}: {allowed}{hint}"
    return None


def naming_once(error: Exception, path: object) -> str:
    """A library error's message for a command line that names ``path`` itself: the message's own leading
    ``PATH: `` or ``PATH is `` (after the protocol's ``POLICY``) left out, so that the line names the path once."""
    return str(error).removeprefix("POLICY ").removeprefix(f"{path}: ").removeprefix(f"{path} is ")


def run_command(main: Callable[[], int | None], name: str) -> int:
    """``main()``'s exit status; Ctrl-C or SIGTERM ends it with one line and status 130, not a traceback (for the
    experiments, which write nothing until they finish)."""
    from sb3_murppo.common.files import sigterm_as_interrupt

    sigterm_as_interrupt()
    try:
        return main() or 0
    except KeyboardInterrupt:
        print(f"{name}: interrupted; nothing was written", file=sys.stderr)
        return 130
