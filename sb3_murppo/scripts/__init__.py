"""Command lines: the ``sb3-murppo`` command and its subcommands (:mod:`sb3_murppo.scripts.cli`);
``train.py`` and ``enjoy.py`` at the repository root are its ``train`` and ``enjoy``."""
