"""`python -m robotd`: the same as the `robotd` console script."""

import sys

from robotd.service.main import main

sys.exit(main())
