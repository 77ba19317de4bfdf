"""``python -m sb3_murppo SUBCOMMAND ...``: the ``sb3-murppo`` command (:mod:`sb3_murppo.scripts.cli`)."""

import sys

from sb3_murppo.scripts.cli import main

sys.exit(main())
