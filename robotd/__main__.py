"""`python -m robotd`: the same as the `robotd` console script."""

import sys

from robotd.service.main import main

if __name__ == "__main__":  # not when a spawned planner process imports this as __mp_main__
    sys.exit(main())
