"""Superseded configurations, kept because docs/results.md and docs/learning.md report them:
``hyperparams/archive/<algo>-<name>.yml``, run by ``sb3-murppo compare --archived`` (CHANGELOG.md tells why each
was superseded)."""
