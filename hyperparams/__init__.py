"""rl-zoo3 hyperparameter files, shipped with the package as ``sb3_murppo.hyperparams``.

``<algo>.yml`` is the paper's setting for each algorithm; ``learned/<algo>.yml`` holds the
learned configurations (README, "Configurations"); ``archive/`` the superseded ones that the docs still
report. Use :func:`sb3_murppo.zoo.hyperparams_path`.
"""
