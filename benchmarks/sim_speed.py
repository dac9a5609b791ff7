#!/usr/bin/env python3
"""Step speed of the knife scene against the bare WAM, measured in one process.

    MUJOCO_GL=egl .venv/bin/python benchmarks/sim_speed.py

For each model it steps from the same state with ``mj_step(m, d, nstep=1000)`` (the loop in
C, as the execution's chunked stepping does) and reports the best of several repeats:
- the bare arm (models/wam.xml) at its ``home`` key, the baseline;
- the full scene (arm, hand, table, foam, knife) with the knife standing in the foam;
- the same scene with the knife held in a closed wrap after the smoke grasp's lift
  (hand-knife contacts active), with NoSlip on (the default, 3 iterations) and off.
Ratios are scene steps/s over bare-arm steps/s.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from kbgrasp.sim import protocols  # noqa: E402
from kbgrasp.sim.execution import Simulation, _reach_and_grasp  # noqa: E402
from kbgrasp.knife.dims import PRESETS  # noqa: E402
from kbgrasp.paths import MODELS_DIR  # noqa: E402
from kbgrasp.sim.scene import Physics, Placement, build_scene  # noqa: E402
from kbgrasp.sim.smoke import scripted_grasp  # noqa: E402
from kbgrasp.tasks import Task  # noqa: E402

STEPS = 1000
REPEATS = 5


def steps_per_second(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    start = mujoco.MjData(model)
    mujoco.mj_copyData(start, model, data)
    best = 0.0
    for _ in range(REPEATS):
        mujoco.mj_copyData(data, model, start)
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=STEPS)
        best = max(best, STEPS / (time.perf_counter() - t0))
    return best


def held_state(noslip: int, task: Task) -> tuple[mujoco.MjModel, mujoco.MjData, int]:
    scene = build_scene(Placement(PRESETS["train-3"], 40.0), Physics(noslip_iterations=noslip))
    sim = Simulation(scene)
    _reach_and_grasp(sim, scripted_grasp(scene.pose, task), 0.08)
    sim.set_reference()
    protocols.lift_out(sim)
    return scene.model, sim.data, sim.data.ncon


def main() -> None:
    arm = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "wam.xml"))
    arm_data = mujoco.MjData(arm)
    mujoco.mj_resetDataKeyframe(arm, arm_data, arm.key("home").id)
    base = steps_per_second(arm, arm_data)
    print(f"{'model':<46} {'steps/s':>10} {'ratio':>7} {'contacts':>9}")
    print(f"{'bare arm (wam.xml)':<46} {base:>10.0f} {1.0:>7.2f} {0:>9}")

    scene = build_scene(Placement(PRESETS["train-3"], 40.0))
    data = scene.new_data()
    mujoco.mj_step(scene.model, data, nstep=100)
    rate = steps_per_second(scene.model, data)
    print(f"{'scene, knife standing in the foam':<46} {rate:>10.0f} {rate / base:>7.2f} {data.ncon:>9}")
    for task in Task:
        for noslip in (3, 0):
            model, held, ncon = held_state(noslip, task)
            rate = steps_per_second(model, held)
            label = f"scene, knife held ({task.value}), noslip {noslip}"
            print(f"{label:<46} {rate:>10.0f} {rate / base:>7.2f} {ncon:>9}")


if __name__ == "__main__":
    main()
