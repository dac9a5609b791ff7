"""MP4 videos of trials, rendered offscreen (``MUJOCO_GL=egl``, no display needed).

A trial's :class:`~kbgrasp.sim.execution.TrialLog` holds the full qpos of every control update;
the video replays them through ``mj_forward`` on the trial's scene and renders each frame
with MuJoCo's renderer from a camera that follows the palm and the knife. PyAV writes
the H.264 stream (it ships its own FFmpeg, so no system codec is needed).
"""

from __future__ import annotations

from pathlib import Path

import av
import mujoco
import numpy as np

from kbgrasp.sim.execution import TrialLog
from kbgrasp.robot.spec import PALM_SITE
from kbgrasp.sim.scene import BOARD_GEOM, KNIFE_BODY, Scene

DEFAULT_SIZE = (480, 360)  # [px] width, height
DEFAULT_FPS = 25
CAMERA_DISTANCE = 0.6  # [m]
CAMERA_ELEVATION = -15.0  # [deg]
CAMERA_SWING = 40.0  # [deg] from the knife's far side (away from the robot) toward its tip
BOARD_ALPHA_IDLE = 0.15  # the cutting board is drawn faint until the stroke that uses it


def camera_azimuth(scene: Scene) -> float:
    """[deg] a view of the knife's far side (the palm is on the side toward the robot),
    swung toward its tip: the fingers wrapping the knife and the blade are in sight, the
    arm is behind them."""
    side = scene.pose.robot_facing_side()
    normal = -side * scene.placement.face_normal_xy  # the face away from the robot
    swing = -np.radians(CAMERA_SWING) * side
    toward = np.array([np.cos(swing) * normal[0] - np.sin(swing) * normal[1],
                       np.sin(swing) * normal[0] + np.cos(swing) * normal[1]])
    return float(np.degrees(np.arctan2(-toward[1], -toward[0])))  # look from there to the knife


def _frames(scene: Scene, log: TrialLog, fps: int) -> list[int]:
    """Indices of the log samples that become frames at ``fps``."""
    times = np.asarray(log.time)
    if times.size == 0:
        return []
    wanted = np.arange(times[0], times[-1] + 1e-9, 1.0 / fps)
    return sorted(set(np.searchsorted(times, wanted).clip(0, times.size - 1).tolist()))


def render_frames(scene: Scene, log: TrialLog, size: tuple[int, int] = DEFAULT_SIZE,
                  fps: int = DEFAULT_FPS, indices: list[int] | None = None) -> list[np.ndarray]:
    """RGB frames (H, W, 3) of the trial at ``fps`` (or at the given sample ``indices``)."""
    model = scene.model
    width, height = size
    if model.vis.global_.offwidth < width or model.vis.global_.offheight < height:
        raise ValueError(f"frame size {width}x{height} exceeds the model's offscreen buffer")
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.distance, camera.elevation, camera.azimuth = CAMERA_DISTANCE, CAMERA_ELEVATION, camera_azimuth(scene)
    palm, knife = model.site(PALM_SITE).id, model.body(KNIFE_BODY).id
    board = model.geom(BOARD_GEOM).id
    board_rgba = model.geom_rgba[board].copy()
    frames = []
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for i in _frames(scene, log, fps) if indices is None else indices:
            alpha = board_rgba[3] if log.stage[i] == "stroke" else BOARD_ALPHA_IDLE
            model.geom_rgba[board] = (*board_rgba[:3], alpha)
            data.qpos[:] = log.qpos[i]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = 0.5 * (data.site_xpos[palm] + data.xpos[knife])
            renderer.update_scene(data, camera)
            frames.append(renderer.render().copy())
    model.geom_rgba[board] = board_rgba
    return frames


def write_mp4(frames: list[np.ndarray], path: str | Path, fps: int = DEFAULT_FPS) -> Path:
    """Encode RGB frames as an H.264 MP4 (yuv420p, so every player opens it)."""
    path = Path(path)
    if not frames:
        raise ValueError("no frames to write")
    height, width = frames[0].shape[:2]
    with av.open(str(path), mode="w") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.width, stream.height = width - width % 2, height - height % 2
        stream.pix_fmt = "yuv420p"
        for frame in frames:
            image = av.VideoFrame.from_ndarray(frame[: stream.height, : stream.width], format="rgb24")
            container.mux(stream.encode(image))
        container.mux(stream.encode())
    return path


def render_trial(scene: Scene, log: TrialLog, path: str | Path, size: tuple[int, int] = DEFAULT_SIZE,
                 fps: int = DEFAULT_FPS) -> Path:
    """Render a logged trial to an MP4 at ``path``."""
    return write_mp4(render_frames(scene, log, size, fps), path, fps)
