"""A grasp G: the paper's 16 numbers (Section IV-A), and where it puts the hand.

G = (finger initial inner angles (3) [rad], finger closing speeds (3) [rad/s],
     palm position (3) [m] and orientation (4, w x y z) in the knife frame,
     strain-gauge targets (3) [N m]).

The palm pose is that of the hand's ``palm`` site (centre of the palm face; +z is the
approach direction, +y points to F3) expressed in the knife frame of
:mod:`kbgrasp.knife.geometry` (origin at the bounding-box centre, +x to the tip, +z to
the spine). Because it is relative to the knife, a grasp transfers across yaws: the
same G grasps the knife at any yaw. Fingers are listed F1, F2, F3; the spread is 0 for
every grasp here (F1 and F2 side by side, opposite F3).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from kbgrasp.psi import GRASP_WIDTH, canonical_quat


@dataclass(frozen=True)
class Grasp:
    finger_q0: tuple[float, float, float]
    finger_speed: tuple[float, float, float]
    palm_pos: tuple[float, float, float]
    palm_quat: tuple[float, float, float, float]
    strain_target: tuple[float, float, float]

    def as_vector(self) -> np.ndarray:
        """The 16 numbers in the paper's order (the psi^G columns of :mod:`kbgrasp.psi`)."""
        return np.concatenate([self.finger_q0, self.finger_speed, self.palm_pos,
                               canonical_quat(np.array(self.palm_quat)), self.strain_target])

    @classmethod
    def from_vector(cls, g: np.ndarray) -> Grasp:
        g = np.asarray(g, dtype=float)
        if g.shape != (GRASP_WIDTH,):
            raise ValueError(f"a grasp has {GRASP_WIDTH} numbers, got shape {g.shape}")
        if not np.all(np.isfinite(g)):
            raise ValueError("a grasp must be finite numbers")
        quat = g[9:13]
        norm = np.linalg.norm(quat)
        if norm < 1e-6:
            raise ValueError("the grasp's palm quaternion is zero")
        return cls(tuple(g[0:3]), tuple(g[3:6]), tuple(g[6:9]), tuple(quat / norm), tuple(g[13:16]))

    @property
    def palm_rotation(self) -> np.ndarray:
        """(3, 3) palm axes in the knife frame (columns x, y, z)."""
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, np.asarray(self.palm_quat, dtype=float))
        return mat.reshape(3, 3)

    @property
    def approach(self) -> np.ndarray:
        """Approach direction in the knife frame: the palm's +z."""
        return self.palm_rotation[:, 2]


def quat_from_axes(x_axis: np.ndarray, y_axis: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of the frame with these x and y axes (z = x cross y)."""
    x = np.asarray(x_axis, float) / np.linalg.norm(x_axis)
    y = np.asarray(y_axis, float) - np.dot(y_axis, x) * x
    y /= np.linalg.norm(y)
    mat = np.column_stack([x, y, np.cross(x, y)])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.flatten())
    return canonical_quat(quat)


def pose_in_frame(pos: np.ndarray, mat: np.ndarray, frame_pos: np.ndarray, frame_mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A world pose (pos, 3x3 mat) expressed in another world frame: position and rotation."""
    return frame_mat.T @ (pos - frame_pos), frame_mat.T @ mat


def rotation_angle(mat_a: np.ndarray, mat_b: np.ndarray) -> float:
    """Angle [rad] of the rotation taking a to b."""
    cos = (np.trace(mat_a.T @ mat_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))
