"""The layout of a grasp candidate psi = (psi^T, psi^D, psi^O, psi^G), Section IV-A.

- psi^T: task bits. One bit, delivery = 0, tool use = 1 (Section IV-A's rule: T bits
  encode 2^T tasks). Section VI-B writes the same two tasks as (0,0)' and (0,1)'; the
  leading 0 carries no information, so we drop it (docs/paper-notes.md).
- psi^D: bounding-box dims (length, width, thickness) [cm].
- psi^O: knife orientation in the robot base frame, unit quaternion (w, x, y, z),
  sign chosen so that w >= 0 (q and -q are the same rotation; see :func:`canonical_quat`).
- psi^G: 16 grasp numbers: finger initial joint positions (3) [rad], finger closing
  velocities (3) [rad/s], hand position (3) [m] and orientation (4, w x y z) relative to
  the knife's bounding-box centre in the knife frame, strain-gauge targets (3) [N m].
"""

from __future__ import annotations

import numpy as np

from kbgrasp.tasks import Task

TASK_BITS = 1
TASK_CODES: dict[Task, tuple[float, ...]] = {Task.DELIVERY: (0.0,), Task.TOOL_USE: (1.0,)}

DIMS_WIDTH = 3
QUAT_WIDTH = 4
GRASP_WIDTH = 16
PSI_WIDTH = TASK_BITS + DIMS_WIDTH + QUAT_WIDTH + GRASP_WIDTH  # 24

SLICE_T = slice(0, TASK_BITS)
SLICE_D = slice(SLICE_T.stop, SLICE_T.stop + DIMS_WIDTH)
SLICE_O = slice(SLICE_D.stop, SLICE_D.stop + QUAT_WIDTH)
SLICE_G = slice(SLICE_O.stop, SLICE_O.stop + GRASP_WIDTH)

# Names of the 16 grasp numbers, in order (the columns of psi^G).
GRASP_FIELDS = (
    "f1_q0", "f2_q0", "f3_q0",                 # initial inner-joint positions [rad]
    "f1_qd", "f2_qd", "f3_qd",                 # closing inner-joint velocities [rad/s]
    "hand_x", "hand_y", "hand_z",              # palm site in the knife frame [m]
    "hand_qw", "hand_qx", "hand_qy", "hand_qz",  # palm orientation in the knife frame
    "f1_sg", "f2_sg", "f3_sg",                 # strain-gauge targets [N m]
)
assert len(GRASP_FIELDS) == GRASP_WIDTH


def canonical_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) (w, x, y, z) on the w >= 0 hemisphere.

    Ties at w = 0 are broken by the first non-zero of (x, y, z) being positive, so
    that every rotation has exactly one canonical form.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    flip = q[..., 0] < 0
    tie = np.isclose(q[..., 0], 0.0)
    if np.any(tie):
        rest = q[..., 1:]
        first = np.take_along_axis(rest, np.argmax(np.abs(rest) > 1e-12, axis=-1)[..., None], axis=-1)[..., 0]
        flip = np.where(tie, first < 0, flip)
    # + 0.0 turns -0.0 into 0.0, so equal rotations are equal bytes in an export.
    return np.where(flip[..., None], -q, q) + 0.0


def yaw_quat(yaw_deg: float) -> np.ndarray:
    """Canonical quaternion (w, x, y, z) of a rotation by ``yaw_deg`` about +z."""
    half = np.deg2rad(yaw_deg) / 2.0
    return canonical_quat(np.array([np.cos(half), 0.0, 0.0, np.sin(half)]))


def task_code(task: Task) -> np.ndarray:
    return np.array(TASK_CODES[Task(task)], dtype=float)
