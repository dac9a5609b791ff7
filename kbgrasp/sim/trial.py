"""One trial: a grasp executed on a placed knife under the task's test.

A trial is a function of (placement, task, grasp, physics) and nothing else: the same
inputs give the same record, in any process. Collection samples the grasp from a seeded
generator, replay takes it from a code; both run it here. Recording and video consume
the record (its placement and physics say which scene to draw), never the command line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kbgrasp.sim import protocols
from kbgrasp.sim.execution import TrialLog, TrialResult, execute
from kbgrasp.sim.grasp import Grasp
from kbgrasp.sim.scene import DEFAULT_PHYSICS, Physics, Placement, Scene, build_scene
from kbgrasp.tasks import Task

PROTOCOLS = {Task.DELIVERY: protocols.delivery, Task.TOOL_USE: protocols.tool_use}
GRIPS = {Task.DELIVERY: "pinch", Task.TOOL_USE: "wrap"}  # how each task's grasp holds the knife


@dataclass
class TrialRecord:
    """What one trial did: its inputs, the outcome and (when recorded) its time series."""

    placement: Placement
    physics: Physics
    task: Task
    grasp: np.ndarray  # (16,) G as commanded
    result: TrialResult
    log: TrialLog | None = None


def run_trial(scene: Scene | Placement, task: Task, grasp: Grasp | np.ndarray,
              physics: Physics = DEFAULT_PHYSICS, record: bool = False) -> TrialRecord:
    """Execute ``grasp`` for ``task`` on the knife of ``scene`` (or of a placement, whose
    scene is built under ``physics``; a prebuilt scene carries its own physics)."""
    if not isinstance(scene, Scene):
        scene = build_scene(scene, physics)
    grasp = grasp if isinstance(grasp, Grasp) else Grasp.from_vector(grasp)
    log = TrialLog() if record else None
    result = execute(scene, grasp, PROTOCOLS[task], log=log, grip=GRIPS[task])
    return TrialRecord(scene.placement, scene.physics, task, grasp.as_vector(), result, log)
