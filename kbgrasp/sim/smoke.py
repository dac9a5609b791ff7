"""Smoke grasps: one scripted grasp per task, lifted 15 cm out of the foam and held 3 s.

They check that the simulated hand truly holds a knife: the top pinch of the blade for
delivery and the side wrap of the handle for tool use (:mod:`kbgrasp.sim.templates`
with their default parameters), judged by :func:`kbgrasp.sim.protocols.smoke`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from kbgrasp.sim import protocols
from kbgrasp.sim.execution import TrialResult, execute
from kbgrasp.sim.grasp import Grasp
from kbgrasp.sim.templates import side_wrap, top_pinch
from kbgrasp.sim.trial import GRIPS
from kbgrasp.knife.dims import KnifeDims
from kbgrasp.sim.scene import DEFAULT_PHYSICS, KnifePose, Physics, Placement, build_scene
from kbgrasp.tasks import Task

def scripted_grasp(pose: KnifePose, task: Task) -> Grasp:
    """The task's template grasp with default parameters for this knife and yaw."""
    geometry = pose.geometry
    if task is Task.DELIVERY:
        exposed = geometry.spine_z - geometry.edge_z - pose.slot_depth
        return top_pinch(geometry, exposed)
    return side_wrap(geometry, pose.robot_facing_side())


@dataclass(frozen=True)
class SmokeTrial:
    knife: KnifeDims
    yaw_deg: float
    task: Task
    result: TrialResult


def run_smoke(knives: Iterable[KnifeDims], yaws: Iterable[float], tasks: Iterable[Task],
              physics: Physics = DEFAULT_PHYSICS) -> Iterator[SmokeTrial]:
    """Run the scripted grasp for every knife x yaw x task, yielding each trial as it ends."""
    tasks = list(tasks)
    for knife in knives:
        for yaw in yaws:
            scene = build_scene(Placement(knife, yaw), physics)
            for task in tasks:
                grasp = scripted_grasp(scene.pose, task)
                yield SmokeTrial(knife, yaw, task, execute(scene, grasp, protocols.smoke, grip=GRIPS[task]))
