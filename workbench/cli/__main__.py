"""`python -m workbench.cli` is the `workbench` console script."""

import sys

from workbench.cli import main

sys.exit(main())
