"""The layout of a grasp candidate psi = (psi^T, psi^D, psi^O, psi^G), Section IV-A.

- psi^T: task bits. One bit, delivery = 0, tool use = 1 (Section IV-A's rule: T bits
  encode 2^T tasks). Section VI-B writes the same two tasks as (0,0)' and (0,1)'; the
  leading 0 carries no information, so we drop it (docs/paper-notes.md).
- psi^D: bounding-box dims (length, width, thickness) [cm].
- psi^O: knife orientation in the robot base frame, unit quaternion (w, x, y, z),
  sign chosen so that w >= 0 (q and -q are the same rotation; see :func:`canonical_quat`,
  which lives in :mod:`kbgrasp.som.layout` with the network's view of this layout, LAYOUT).
- psi^G: 16 grasp numbers: finger initial joint positions (3) [rad], finger closing
  velocities (3) [rad/s], hand position (3) [m] and orientation (4, w x y z) relative to
  the knife's bounding-box centre in the knife frame, strain-gauge targets (3) [N m].
"""

from __future__ import annotations

import numpy as np

from kbgrasp.som.layout import PsiLayout, canonical_quat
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
HAND_QUAT_IN_G = slice(GRASP_FIELDS.index("hand_qw"), GRASP_FIELDS.index("hand_qz") + 1)

# The layout the network and the codebook (kbgrasp.som) are given: they import nothing of
# kbgrasp, so the columns and the task bits of each task name come from here.
LAYOUT = PsiLayout(SLICE_T, SLICE_D, SLICE_O, SLICE_G, HAND_QUAT_IN_G,
                   tuple((task.value, bits) for task, bits in TASK_CODES.items()))


def yaw_quat(yaw_deg: float) -> np.ndarray:
    """Canonical quaternion (w, x, y, z) of a rotation by ``yaw_deg`` about +z."""
    half = np.deg2rad(yaw_deg) / 2.0
    return canonical_quat(np.array([np.cos(half), 0.0, 0.0, np.sin(half)]))


def task_code(task: Task) -> np.ndarray:
    return np.array(TASK_CODES[Task(task)], dtype=float)


# What the build feeds the network as psi^O (``kbgrasp build --pose``; docs/paper-notes.md):
# "psi", the paper's orientation in the robot base frame; "bearing", the same rotation
# taken relative to the bearing from the base to the knife's yaw axis (rotating the whole
# placement about the base's vertical then leaves psi^O unchanged); "position", the paper's
# orientation followed by the position of the knife's yaw axis on the table, (x, y) [m] in
# the base frame times POSITION_WEIGHT [1/m] (psi^O then has 6 numbers, psi 26: LAYOUT_POSITION).
# In the paper's world the bearing is 0 and the position the same for every knife, so the
# three select the same codes there.
POSE_VARIANTS = ("psi", "bearing", "position")

# The weight of the position in psi^O [1/m]: lambda * |p - p'| is added in quadrature to the
# quaternion chord, in eq 1 (layer 3) and in eq 13. Chosen on the field world's training
# placements by 4-fold cross-validation (kbgrasp.evaluation.pose_weight; docs/paper-notes.md,
# the last section: 76/144 at 1/m, 75/144 at 0, 0.5 and 2, fewer at 4 and 8), never on the
# Table IV knives.
POSITION_WEIGHT = 1.0
POSITION_WIDTH = 2  # (x, y) of the yaw axis; its height is the table's, the same for every knife

SLICE_O_POSITION = slice(SLICE_O.start, SLICE_O.stop + POSITION_WIDTH)
SLICE_G_POSITION = slice(SLICE_O_POSITION.stop, SLICE_O_POSITION.stop + GRASP_WIDTH)
PSI_POSITION_WIDTH = PSI_WIDTH + POSITION_WIDTH  # 26
LAYOUT_POSITION = PsiLayout(SLICE_T, SLICE_D, SLICE_O_POSITION, SLICE_G_POSITION, HAND_QUAT_IN_G,
                            tuple((task.value, bits) for task, bits in TASK_CODES.items()))


def check_pose(pose: str) -> str:
    """``pose`` if it is a variant of :data:`POSE_VARIANTS`.

    Raises:
        ValueError: an unknown pose variant.
    """
    if pose not in POSE_VARIANTS:
        raise ValueError(f"unknown pose variant {pose!r} (the variants are {', '.join(POSE_VARIANTS)})")
    return pose


def layout_of(pose: str = "psi") -> PsiLayout:
    """The layout of a row of pose variant ``pose``: LAYOUT (24 columns) or LAYOUT_POSITION (26)."""
    return LAYOUT_POSITION if check_pose(pose) == "position" else LAYOUT


def pose_orientation(yaw_deg: float, x: float, y: float, pose: str = "psi",
                     weight: float = POSITION_WEIGHT) -> np.ndarray:
    """psi^O of a knife at yaw ``yaw_deg`` whose yaw axis stands at (x, y) [m], for ``pose``
    (4 numbers; 6 for "position": the quaternion, then ``weight`` * (x, y)).

    Raises:
        ValueError: an unknown pose variant.
    """
    if check_pose(pose) == "psi":
        return yaw_quat(yaw_deg)
    if pose == "bearing":
        return yaw_quat(yaw_deg - float(np.degrees(np.arctan2(y, x))))
    return np.concatenate([yaw_quat(yaw_deg), float(weight) * np.array([x, y], dtype=float)])


def variant_row(psi: np.ndarray, yaw_deg: float, x: float, y: float, pose: str = "psi",
                weight: float = POSITION_WEIGHT) -> np.ndarray:
    """A 24-D psi row (T, D, O, G) in pose variant ``pose``: its O block replaced by
    :func:`pose_orientation` (26 numbers for "position"; a copy for every variant)."""
    psi = np.asarray(psi, dtype=float)
    o = pose_orientation(yaw_deg, x, y, pose, weight)
    return np.concatenate([psi[:SLICE_O.start], o, psi[SLICE_O.stop:]])
