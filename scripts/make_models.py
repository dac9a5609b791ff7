#!/usr/bin/env python3
"""Regenerate the composed model files from their sources (never edit them by hand).

    .venv/bin/python scripts/make_models.py

writes models/wam_bhand.xml (wam.xml + barrett_hand.xml), scenes/knife_scene.xml (the default
scene: train-1 at yaw 0), and the URDFs models/wam.urdf and models/wam_bhand.urdf.
tests/test_generated_models.py fails when a committed file differs from a fresh regeneration.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kbgrasp.paths import MODELS_DIR  # noqa: E402
from kbgrasp.robot.spec import write_wam_bhand_xml  # noqa: E402
from kbgrasp.sim.scene import write_scene_xml  # noqa: E402
from kbgrasp.robot.urdf import export_urdf  # noqa: E402


def main() -> int:
    print(write_wam_bhand_xml())
    print(write_scene_xml())
    for name in ("wam", "wam_bhand"):
        print(export_urdf(MODELS_DIR / f"{name}.xml", MODELS_DIR / f"{name}.urdf"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
