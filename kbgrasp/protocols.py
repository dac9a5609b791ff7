"""What a held knife must survive: the smoke test, delivery and tool use.

Each protocol is a function of a :class:`kbgrasp.execution.Simulation` whose grasp has
closed; it moves the arm, records metrics under ``sim.metrics[stage]`` and raises
:class:`~kbgrasp.execution.StageFailure` when a test fails.

Every protocol starts by pulling the knife out of the foam slowly (EXTRACT_HEIGHT at a
peak of 5.6 cm/s): a fast pull-out jerks the knife in the hand as the blade leaves the
slot (with a 1 s, 15 cm lift the heaviest knife slid up to 11 mm in the wrap; slowly,
none did).
"""

from __future__ import annotations

import numpy as np

from kbgrasp.execution import Simulation, StageFailure

EXTRACT_HEIGHT = 0.03  # [m]
EXTRACT_TIME = 0.8  # [s]
UP = np.array([0.0, 0.0, 1.0])

SMOKE_LIFT = 0.15  # [m] in total, extraction included
SMOKE_LIFT_TIME = 0.8  # [s] after the extraction
SMOKE_HOLD = 3.0  # [s]
SMOKE_MAX_DROP = 0.005  # [m]
SMOKE_MAX_ROTATION = np.radians(5.0)


def lift_out(sim: Simulation, height: float, duration: float) -> None:
    """Stage ``lift``: extract slowly, then lift to ``height`` [m] above the grasp."""
    sim.stage = "lift"
    z0 = sim.knife_pose()[0][2]
    sim.move_palm(EXTRACT_HEIGHT * UP, EXTRACT_TIME)
    sim.move_palm((height - EXTRACT_HEIGHT) * UP, duration)
    drop, rotation = sim.slip()
    rise = sim.knife_pose()[0][2] - z0
    sim.metrics["lift"] = {"rise": rise, "slip": drop, "rotation": rotation}


def smoke(sim: Simulation) -> None:
    """Issue 2's smoke grasp: lift 15 cm out of the foam, hold 3 s; the knife must stay put
    in the hand (drop < 5 mm, rotation < 5 deg, measured from the lift start)."""
    lift_out(sim, SMOKE_LIFT, SMOKE_LIFT_TIME)
    sim.stage = "hold"
    sim.run(SMOKE_HOLD)
    drop, rotation = sim.slip()
    sim.metrics["hold"] = {"slip": drop, "rotation": rotation}
    if drop >= SMOKE_MAX_DROP or rotation >= SMOKE_MAX_ROTATION:
        raise StageFailure("hold", f"the knife moved {drop * 1000:.1f} mm / {np.degrees(rotation):.1f} deg in the hand")
