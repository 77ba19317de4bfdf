"""Watch and score a trained team or a reference policy: ``python enjoy.py --algo murppo``.

The command lives in :mod:`sb3_murppo.scripts.enjoy` (installed as ``sb3-murppo enjoy``); see its
``--help``.
"""

import sys

from sb3_murppo.scripts.enjoy import main

if __name__ == "__main__":
    sys.exit(main())
