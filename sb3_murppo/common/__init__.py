"""What the algorithms share, by feature; nothing here knows an algorithm or rl-zoo3.

* :mod:`~sb3_murppo.common.networks`: per-UAV layers, the policy side of the env–policy contract, the
  pieces both policy families share;
* :mod:`~sb3_murppo.common.centralized`: the shared-actor, centralized-critic policy and training of MAPPO
  and MAA2C;
* :mod:`~sb3_murppo.common.learning`: the rollout loop and buffer, the loss pieces, the argument checks,
  the episode metrics, the training output and the warm start;
* :mod:`~sb3_murppo.common.model_files`: reading, saving, loading and exporting model files;
* :mod:`~sb3_murppo.common.files`: writes that a failure or a signal cannot half-finish.
"""
