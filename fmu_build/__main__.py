"""`python -m fmu_build` = the `fmu-build` command."""

import sys

from .cli import main

sys.exit(main())
