"""`python -m gridbt` runs the command line."""

import sys

from gridbt.cli.main import main

sys.exit(main())
