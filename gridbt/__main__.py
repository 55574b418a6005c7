"""`python -m gridbt` runs the command line."""

import sys

from gridbt.cli import main

sys.exit(main())
