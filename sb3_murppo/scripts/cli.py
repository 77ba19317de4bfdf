"""The ``sb3-murppo`` command: one entry point whose subcommands are the package's command lines.

    sb3-murppo train    --algo murppo --env RadiationSearch-v0 ...   (as python train.py)
    sb3-murppo enjoy    --algo murppo -f logs ...                    (as python enjoy.py)
    sb3-murppo evaluate POLICY [POLICY ...] --grid smoke --out DIR   (the evaluation protocol)
    sb3-murppo compare  --scenario paper --seeds 5 ...               (the paper's comparison, Figure 7)
    sb3-murppo plot     results/paper                                (the comparison's figures again)

``sb3-murppo SUBCOMMAND --help`` describes each. As rl-zoo3's ``rl_zoo3.cli``, the subcommand picks a
module whose ``main`` parses the remaining arguments; ``python -m sb3_murppo`` is the same command.
"""

from __future__ import annotations

import importlib
import sys

from sb3_murppo.scripts.help import plain_text

# a module per subcommand, imported only when chosen: ``sb3-murppo plot`` does not import torch's training code
SUBCOMMANDS = {
    "train": "sb3_murppo.scripts.train",
    "enjoy": "sb3_murppo.scripts.enjoy",
    "evaluate": "sb3_murppo.scripts.evaluate",
    "compare": "sb3_murppo.scripts.compare",
    "plot": "sb3_murppo.scripts.plot",
}

USAGE = f"usage: sb3-murppo {{{','.join(SUBCOMMANDS)}}} [ARGUMENTS ...]"


def main(argv: list[str] | None = None) -> int:
    """Run the subcommand ``argv[0]`` with the arguments after it; 2 (argparse's status) for a bad one."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        print()
        print(plain_text(__doc__))
        return 0 if argv else 2
    name, arguments = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(USAGE, file=sys.stderr)
        print(f"sb3-murppo: error: subcommand {name!r}: choose one of {', '.join(SUBCOMMANDS)}", file=sys.stderr)
        return 2
    sys.argv = [f"sb3-murppo {name}", *arguments]  # argparse's prog: "usage: sb3-murppo train ..."
    status = importlib.import_module(SUBCOMMANDS[name]).main(arguments)
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
