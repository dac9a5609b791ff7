"""``python -m kbgrasp`` is the same as the ``kbgrasp`` console script."""

import sys

from kbgrasp.cli import main

sys.exit(main())
