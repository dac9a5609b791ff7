"""Perception: the knife as the robot's depth cameras see it (docs/perception.md).

``perceive(scene, data, rng)`` renders the standing cameras of :data:`kbgrasp.sim.cameras.CAMERAS`
through the sensor model (and, when the estimator asks for it, one robot-side camera over the
handle) and estimates the knife's box, centre and yaw from the depth alone; it returns
:class:`Perceived`, or :class:`PerceptionFailure` with a reason when no knife can be made out
(a trial then fails at stage ``perception``). ``perceive_frames`` returns the frames too.
"""

from __future__ import annotations

import mujoco
import numpy as np

from kbgrasp.perception.estimate import Perceived, PerceptionFailure, estimate
from kbgrasp.perception.render import CameraRig, Frame
from kbgrasp.sim.scene import Scene

__all__ = ["Perceived", "PerceptionFailure", "perceive", "perceive_frames", "capture", "rig_for"]

_RIG: list[CameraRig] = []  # the last model's rig (trials build one scene after another)


def rig_for(model: mujoco.MjModel) -> CameraRig:
    """The camera rig of ``model``: the last one, rebound to ``model`` when it can be."""
    if _RIG and (_RIG[0].model is model or _RIG[0].rebind(model)):
        return _RIG[0]
    if _RIG:
        _RIG.pop().close()
    _RIG.append(CameraRig(model))
    return _RIG[0]


def capture(scene: Scene, data: mujoco.MjData, rng: np.random.Generator, rgb: bool = False) -> list[Frame]:
    """Every camera's picture of the scene as it stands in ``data``."""
    return rig_for(scene.model).capture(data, rng, rgb=rgb)


def perceive(scene: Scene, data: mujoco.MjData | None = None, rng: np.random.Generator | int = 0,
             frames: list[Frame] | None = None) -> Perceived | PerceptionFailure:
    """The knife of ``scene`` as the cameras see it in ``data`` (default: the scene's start),
    the sensor's error drawn from ``rng`` (a generator or a seed; the standing cameras' in turn,
    then an on-demand camera's when the estimator asks for one); ``frames`` skips the capture."""
    return perceive_frames(scene, data, rng, frames)[0]


def perceive_frames(scene: Scene, data: mujoco.MjData | None = None, rng: np.random.Generator | int = 0,
                    frames: list[Frame] | None = None, rgb: bool = False
                    ) -> tuple[Perceived | PerceptionFailure, list[Frame]]:
    """:func:`perceive`, and every frame it saw (an on-demand camera's, when asked for, in place
    of its colour-only frame: for recordings, with ``rgb``)."""
    data = scene.new_data() if data is None else data
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    rig = rig_for(scene.model)
    rig.hold(data)  # one scene update for the capture's passes and an on-demand view's
    try:
        return _perceive(rig, scene, data, rng, frames, rgb)
    finally:
        rig.hold(None)


def _perceive(rig: CameraRig, scene: Scene, data: mujoco.MjData, rng: np.random.Generator,
              frames: list[Frame] | None, rgb: bool) -> tuple[Perceived | PerceptionFailure, list[Frame]]:
    frames = list(capture(scene, data, rng, rgb=rgb) if frames is None else frames)

    def look(mount, corners):
        at = next((i for i, f in enumerate(frames) if f.mount.name == mount.name), None)
        frame = rig.look(data, mount, corners, rng, None if at is None else frames[at].rgb)
        if frame is not None:
            if at is None:
                frames.append(frame)
            else:
                frames[at] = frame
        return frame

    return estimate(list(frames), look), frames
