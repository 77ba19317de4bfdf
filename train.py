"""Train a UAV team the rl-zoo3 way: ``python train.py --algo murppo --env RadiationSearch-v0``.

The command lives in :mod:`sb3_murppo.scripts.train` (installed as ``sb3-murppo train``); see its
``--help``.
"""

import sys

from sb3_murppo.scripts.train import main

if __name__ == "__main__":
    sys.exit(main())
