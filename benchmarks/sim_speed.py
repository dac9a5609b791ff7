#!/usr/bin/env python3
"""Step speed of the knife scene against the bare WAM, measured in one process.

    MUJOCO_GL=egl .venv/bin/python benchmarks/sim_speed.py

For each state it steps with ``mj_step(m, d, nstep=1000)`` (the loop in C, as the
execution's chunked stepping does) and reports the best of several repeats as steps/s and
as a ratio to the bare arm (``kbgrasp.robot.yardstick``: models/wam.xml at ``home``,
measured in this run), so the figures compare across machines:

- the scene with the knife standing in the foam (what reach, approach and close step);
- the knife held after the smoke grasp's lift, for each task's grip (delivery: the blade
  pinched between the fingertips; tool use: the handle wrapped), under the scene's default
  solver settings (``DEFAULT_PHYSICS``, NoSlip per stage and grip) and under the reference
  (NoSlip 3 in every stage, the settings before issue 10).

A last row is the bound no held state can pass: the delivery hold's state with contacts
switched off (``mjDSBL_CONTACT``), i.e. the cost of the scene's 21 degrees of freedom (arm,
hand, knife) against the bare arm's 7 before any contact work.

Targets (issue 10): the tool-use hold >= 0.20x the bare arm, the delivery hold >= 0.5x.
Those ratios are per physics step. The scene steps 4 ms (the bare arm's file, the
yardstick, keeps its 2 ms), so a scene step covers twice the simulated time: the column
``per sim s`` gives the ratio per simulated second (steps/s x timestep / the bare arm's
steps/s x 2 ms), which is what a trial's cost follows. Both are printed; neither is folded
into the other.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from kbgrasp.knife.dims import PRESETS  # noqa: E402
from kbgrasp.robot.yardstick import bare_arm_steps_per_second, describe  # noqa: E402
from kbgrasp.sim import protocols  # noqa: E402
from kbgrasp.sim.execution import Simulation, _reach_and_grasp  # noqa: E402
from kbgrasp.sim.scene import DEFAULT_PHYSICS, Physics, Placement, build_scene  # noqa: E402
from kbgrasp.sim.smoke import scripted_grasp  # noqa: E402
from kbgrasp.sim.trial import GRIPS  # noqa: E402
from kbgrasp.tasks import Task  # noqa: E402

STEPS = 1000
REPEATS = 5
REFERENCE = Physics(timestep=0.002, noslip_iterations=3, noslip_wrap=3, noslip_unheld=3)  # before issue 10
TARGETS = {Task.DELIVERY: 0.5, Task.TOOL_USE: 0.20}
BARE_ARM_TIMESTEP = 0.002  # [s] models/wam.xml's (pinned by the yardstick's hash)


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


def per_sim_second(rate: float, model: mujoco.MjModel) -> float:
    """``rate`` [steps/s] of ``model`` as bare-arm steps/s of the same simulated time."""
    return rate * model.opt.timestep / BARE_ARM_TIMESTEP


def held_state(physics: Physics, task: Task) -> tuple[mujoco.MjModel, mujoco.MjData, int]:
    """The knife held after the smoke grasp's lift (the solver set for the held stage)."""
    scene = build_scene(Placement(PRESETS["train-3"], 40.0), physics)
    sim = Simulation(scene, grip=GRIPS[task])
    _reach_and_grasp(sim, scripted_grasp(scene.pose, task), 0.08)
    sim.set_reference()
    protocols.lift_out(sim)
    return scene.model, sim.data, sim.data.ncon


def main() -> None:
    base = bare_arm_steps_per_second()
    print(describe(base))
    print(f"{'state':<58} {'steps/s':>10} {'ratio':>7} {'per sim s':>9} {'contacts':>9} {'NoSlip':>7}")
    scene = build_scene(Placement(PRESETS["train-3"], 40.0))
    data = scene.new_data()
    scene.model.opt.noslip_iterations = DEFAULT_PHYSICS.noslip_for("reach")
    mujoco.mj_step(scene.model, data, nstep=100)
    rate = steps_per_second(scene.model, data)
    print(f"{'knife standing in the foam (reach, approach, close)':<58} {rate:>10.0f} {rate / base:>7.2f} "
          f"{per_sim_second(rate, scene.model) / base:>9.2f} {data.ncon:>9} {scene.model.opt.noslip_iterations:>7}")
    for task in Task:
        for name, physics in (("defaults", DEFAULT_PHYSICS), ("reference", REFERENCE)):
            model, held, ncon = held_state(physics, task)
            rate = steps_per_second(model, held)
            label = f"knife held, {task.value} ({GRIPS[task]}), {name}"
            target = f"  target >= {TARGETS[task]:.2f}" if name == "defaults" else ""
            print(f"{label:<58} {rate:>10.0f} {rate / base:>7.2f} {per_sim_second(rate, model) / base:>9.2f} "
                  f"{ncon:>9} {model.opt.noslip_iterations:>7}{target}")
    # The bound no held state can pass: the delivery hold's state with contacts switched off
    # (the knife falls freely, nothing collides): what 21 degrees of freedom (arm, hand,
    # knife) cost against the bare arm's 7 without any contact work.
    model, held, _ = held_state(DEFAULT_PHYSICS, Task.DELIVERY)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    rate = steps_per_second(model, held)
    print(f"{'bound: the delivery hold with contacts switched off':<58} {rate:>10.0f} {rate / base:>7.2f} "
          f"{per_sim_second(rate, model) / base:>9.2f} {0:>9} {model.opt.noslip_iterations:>7}")
    after = bare_arm_steps_per_second()
    print(describe(after) + " (again, after: the spread is the run's noise)")


if __name__ == "__main__":
    main()
