#!/usr/bin/env python
"""Collect grasp candidates into the knowledge base: the same as ``kbgrasp collect``.

    scripts/collect_grasps.py                      # the paper's 432 into results/kb.sqlite
    scripts/collect_grasps.py --knife train-1 --yaws 0,90 --db /tmp/kb.sqlite
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from kbgrasp.cli import main

if __name__ == "__main__":
    sys.exit(main(["collect", *sys.argv[1:]]))
