"""The experiments behind docs/learning.md and docs/results.md, run as ``python -m sb3_murppo.experiments.<name>``.

They sit at the scripts' layer: they use the library and the commands, nothing imports them.
"""
