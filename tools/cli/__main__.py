"""`python -m tools.cli`: the `swarmsplit` command without its installed script."""

import sys

from tools.cli import main

sys.exit(main())
