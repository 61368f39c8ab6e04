"""``python -m engsim``: the command line."""

import sys

from engsim.cli import main

sys.exit(main())
