"""`python -m swarmsplit.tools.cli`: the `swarmsplit` command without its installed script."""

import sys

from swarmsplit.tools.cli import main

sys.exit(main())
