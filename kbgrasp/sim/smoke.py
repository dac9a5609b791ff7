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
from kbgrasp.sim.templates import robot_facing_side, side_wrap, top_pinch
from kbgrasp.knife.dims import KnifeDims
from kbgrasp.sim.scene import KnifePlacement, SceneConfig, build_scene
from kbgrasp.tasks import Task

DEFAULT_KNIVES = ("train-1", "train-3", "train-6")
DEFAULT_YAWS = (0.0, 90.0, 180.0, 270.0)


def scripted_grasp(placement: KnifePlacement, task: Task) -> Grasp:
    """The task's template grasp with default parameters for this knife and yaw."""
    geometry = placement.geometry
    if task is Task.DELIVERY:
        exposed = geometry.spine_z - geometry.edge_z - placement.slot_depth
        return top_pinch(geometry, exposed)
    return side_wrap(geometry, robot_facing_side(placement.yaw_deg, placement.pos[:2]))


@dataclass(frozen=True)
class SmokeTrial:
    knife: KnifeDims
    yaw_deg: float
    task: Task
    result: TrialResult


def run_smoke(knives: Iterable[KnifeDims], yaws: Iterable[float], tasks: Iterable[Task],
              noslip_iterations: int = SceneConfig.noslip_iterations) -> Iterator[SmokeTrial]:
    """Run the scripted grasp for every knife x yaw x task, yielding each trial as it ends."""
    tasks = list(tasks)
    for knife in knives:
        for yaw in yaws:
            scene = build_scene(SceneConfig(knife, yaw, noslip_iterations=noslip_iterations))
            for task in tasks:
                grasp = scripted_grasp(scene.placement, task)
                yield SmokeTrial(knife, yaw, task, execute(scene, grasp, protocols.smoke))
