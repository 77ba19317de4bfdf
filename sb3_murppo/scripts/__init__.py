"""Command lines: ``train.py`` and ``enjoy.py`` at the repository root, ``sb3-murppo-train`` and
``sb3-murppo-enjoy`` once installed."""
