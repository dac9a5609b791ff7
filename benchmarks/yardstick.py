"""The yardstick every benchmark prints beside its wall times (``kbgrasp.robot.yardstick``):
the bare WAM's steps/s measured in the same run, and costs as wall x that rate.

    MUJOCO_GL=egl .venv/bin/python benchmarks/yardstick.py
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ.setdefault("MUJOCO_GL", "egl")

from kbgrasp.robot.yardstick import WAM_SHA256, bare_arm_steps_per_second, describe  # noqa: E402,F401 (re-exported)


if __name__ == "__main__":
    print(describe(bare_arm_steps_per_second()))
