"""The robot's depth cameras as data: a named sensor, where each camera is mounted, its calibration.

Fixed RGB-D cameras modelled on the Intel RealSense D435 (docs/perception.md gives every
number with its source). Two stand on the far side of the table, 45 degrees either side of the
line from the table's far edge to the robot, looking down at the field the knives stand in:
two views 90 degrees apart in azimuth see any knife's blade face at 45 degrees or more (one
camera alone sees a thin blade edge-on at some yaws); from the far side the arm at ``home``
(its hand about 0.5 m above the table) is behind what they look at, never in front. Two more
stand on the robot's side, either side of the arm, and are drawn only on demand (one of them,
over the handle only) when the far pair sees the handle from one side.

Frames: MuJoCo's camera looks along its -z with +x right and +y up; the OpenCV camera frame
(x right, y down, z forward), in which the intrinsics are written, is MuJoCo's rotated 180
degrees about x. ``world_from_camera`` maps OpenCV camera coordinates to the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np


@dataclass(frozen=True)
class DepthSensor:
    """A stereo depth sensor's numbers (RealSense D435 at 1280 x 720 by default)."""

    name: str = "RealSense D435 (1280x720)"
    width: int = 1280  # [px] the D435's largest depth mode
    height: int = 720  # [px]
    fovy_deg: float = 58.0  # vertical FOV of the D435 depth imagers (58 +-1 deg)
    baseline: float = 0.050  # [m] between the two IR imagers
    subpixel: float = 0.08  # [px] RMS disparity error in practice
    min_range: float = 0.28  # [m] Min-Z at 1280 x 720
    max_range: float = 3.0  # [m] beyond this the error grows quickly; no depth
    depth_unit: float = 0.001  # [m] the depth stream's unit
    edge_jump: float = 0.010  # [m] a neighbour this much nearer or farther marks a depth edge
    edge_drop_extra: float = 0.5  # probability of dropping the pixel next to an edge pixel too

    @property
    def focal_px(self) -> float:
        """fx = fy = (H/2) / tan(fovy/2) [px], as MuJoCo renders a fovy camera."""
        return 0.5 * self.height / math.tan(math.radians(0.5 * self.fovy_deg))

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(0.5 * self.width / self.focal_px))

    def depth_rms(self, z: np.ndarray | float) -> np.ndarray | float:
        """[m] RMS depth error at range z [m]: z^2 s / (f B), growing with the square of range."""
        return np.square(z) * self.subpixel / (self.focal_px * self.baseline)

    def left_band_px(self, z: np.ndarray | float) -> np.ndarray | float:
        """[px] the left band without depth (the left imager is the reference): f B / z."""
        return self.focal_px * self.baseline / np.asarray(z)


D435 = DepthSensor()


@dataclass(frozen=True)
class CameraMount:
    """One fixed camera: its name in the model, where it stands and where it looks (world, [m])."""

    name: str
    pos: tuple[float, float, float]
    target: tuple[float, float, float]
    sensor: DepthSensor = D435
    # Rendered only when the estimator asks for it (the standing cameras saw the handle from one
    # side), over the handle only; otherwise never drawn (and its sensor draws no noise).
    on_demand: bool = False

    @cached_property
    def axes(self) -> np.ndarray:
        """(3, 3) columns: MuJoCo's camera x (right), y (up), z (backward) in the world frame."""
        forward = np.subtract(self.target, self.pos)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        return np.column_stack([right, up, -forward])

    @property
    def xyaxes(self) -> list[float]:
        return [*self.axes[:, 0], *self.axes[:, 1]]

    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) K of the OpenCV pinhole model: fx = fy, principal point at the image centre."""
        f = self.sensor.focal_px
        return np.array([[f, 0.0, 0.5 * self.sensor.width], [0.0, f, 0.5 * self.sensor.height], [0.0, 0.0, 1.0]])

    @cached_property
    def world_from_camera(self) -> np.ndarray:
        """(4, 4) the OpenCV camera frame (x right, y down, z forward) in the world frame."""
        rot = self.axes @ np.diag([1.0, -1.0, -1.0])
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = rot, self.pos
        return out

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel (u, v) and depth z of world points (N, 3)."""
        cam = (np.asarray(points, float) - self.world_from_camera[:3, 3]) @ self.world_from_camera[:3, :3]
        uv = cam[:, :2] / cam[:, 2:3] * self.sensor.focal_px + [0.5 * self.sensor.width, 0.5 * self.sensor.height]
        return uv, cam[:, 2]


# The far side of the table, 45 degrees either side of the x axis, 0.75 m up, looking at the
# middle of the field (x 0.45-0.95 m, |y| <= 0.45 m): 0.8-1.5 m from any knife point.
# Then the robot's side: one post either side of the arm at the table's long edges, 0.8 m up,
# looking across the field (0.75-1.6 m from its points). A knife's two sides are both seen when
# the cameras' azimuths around it leave no gap of 180 deg; the far pair leaves one toward the
# robot (a knife lying across the line to the robot shows them one side), and the robot's side
# closes it. The arm at ``home`` stands in the plane y = 0 (|y| < 0.2 m), so each of these sees
# its own half of the field and past the middle without the arm in the way; the one whose line
# to the handle clears the arm's boxes and sees the handle's side most squarely is the one drawn.
CAMERAS: tuple[CameraMount, ...] = (
    CameraMount("depth_left", pos=(1.30, 0.60, 0.75), target=(0.70, 0.0, 0.05)),
    CameraMount("depth_right", pos=(1.30, -0.60, 0.75), target=(0.70, 0.0, 0.05)),
    CameraMount("depth_robot_left", pos=(0.10, 0.60, 0.80), target=(0.70, 0.0, 0.05), on_demand=True),
    CameraMount("depth_robot_right", pos=(0.10, -0.60, 0.80), target=(0.70, 0.0, 0.05), on_demand=True),
)
STANDING: tuple[CameraMount, ...] = tuple(m for m in CAMERAS if not m.on_demand)  # drawn for every perception
ON_DEMAND: tuple[CameraMount, ...] = tuple(m for m in CAMERAS if m.on_demand)  # drawn when the estimator asks


def camera(name: str) -> CameraMount:
    for mount in CAMERAS:
        if mount.name == name:
            return mount
    raise ValueError(f"unknown camera {name!r}; cameras are {', '.join(m.name for m in CAMERAS)}")


def add_cameras(spec: mujoco.MjSpec, mounts: tuple[CameraMount, ...] = CAMERAS) -> None:
    """Add the depth cameras to a scene's spec (world-fixed; they change no physics)."""
    for mount in mounts:
        spec.worldbody.add_camera(name=mount.name, pos=list(mount.pos), xyaxes=mount.xyaxes,
                                  fovy=mount.sensor.fovy_deg)
