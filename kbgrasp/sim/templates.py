"""Task-shaped grasps for a knife: the blade pinch from the top and the side wrap of the handle.

These are the two grasp families of the paper's tasks (Section VI-B, Fig. 8):

* **top pinch** (delivery): the palm faces down over the blade, hand x along the blade,
  F1 and F2 on one face and F3 on the other, fingertips meeting the blade about a
  centimetre below the spine (models/README.md, "Blade pinch and side wrap");
* **side wrap** (tool use): the palm on the handle's side face, hand x along the handle,
  F3 over the handle and F1/F2 under it, fingers pre-curled so the lower ones clear the
  table (ibid.). The palm goes on the face that looks toward the robot (models/README.md, "Reach").

Each template takes the few parameters a sampler varies and returns a :class:`Grasp`.
"""

from __future__ import annotations

import numpy as np

from kbgrasp.sim.grasp import Grasp, quat_from_axes
from kbgrasp.knife.geometry import KnifeGeometry

# Hand geometry the templates depend on (models/barrett_hand.xml).
FINGER_HALF_SPAN = 0.025  # [m] F1/F2 sit this far either side of the palm centre along hand x
FINGER_RADIUS = 0.011  # [m] proximal capsule radius
KNUCKLE_PROTRUSION = 0.011  # [m] F1/F2 spread knuckles stand this far above the palm face
PALM_RADIUS = 0.0445  # [m]
# Fingertip pinch depth: with the fingers pre-curled to 1.35 rad, the distal pads meet the
# blade plane 0.087 m beyond the palm face and reach 0.01 m further (models/README.md, "BarrettHand", steps 1-2).
PINCH_REACH = 0.087  # [m]
PINCH_PRESHAPE = 1.35  # [rad]
WRAP_PRESHAPE = 1.3  # [rad]
CLOSING_SPEED = 2.0  # [rad/s]
STRAIN_TARGET = 0.5  # [N m]


def pinch_x_range(geometry: KnifeGeometry) -> tuple[float, float]:
    """Palm x [m] (knife frame) for which F1 and F2 both land on the blade, clear of the bolster."""
    low = geometry.blade_x[0] + FINGER_HALF_SPAN + FINGER_RADIUS + 0.002
    high = geometry.straight_edge_x[1] + 0.02
    return low, max(low, high)


def default_pinch_x(geometry: KnifeGeometry) -> float:
    """18 mm toward the tip from the centre of mass ("Blade pinch and side wrap"), kept on the blade."""
    low, high = pinch_x_range(geometry)
    return float(np.clip(geometry.com[0] + 0.018, low, high))


def pinch_depth(geometry: KnifeGeometry, exposed: float) -> float:
    """[m] how far below the spine the fingertips meet the blade: 12 mm, less on a blade
    that stands only ``exposed`` above the foam, so the tips stay clear of it."""
    return min(0.012, 0.35 * exposed)


def top_pinch(geometry: KnifeGeometry, exposed: float, x: float | None = None, f3_side: int = 1,
              depth: float | None = None, preshape: float = PINCH_PRESHAPE,
              speed: float = CLOSING_SPEED, strain: float = STRAIN_TARGET) -> Grasp:
    """The delivery grasp: the blade pinched from the top.

    Args:
        exposed: [m] height of blade above the foam (spine minus foam top).
        x: palm centre along the blade [m, knife frame]; default :func:`default_pinch_x`.
        f3_side: +1 puts F3 on the knife's +y face, -1 on the -y face.
        depth: [m] contact depth below the spine; default :func:`pinch_depth`.
    """
    x = default_pinch_x(geometry) if x is None else x
    depth = pinch_depth(geometry, exposed) if depth is None else depth
    y_axis = np.array([0.0, f3_side, 0.0])  # toward F3
    z_axis = np.array([0.0, 0.0, -1.0])  # approach: down
    quat = quat_from_axes(np.cross(y_axis, z_axis), y_axis)
    pos = (x, 0.0, geometry.spine_z + PINCH_REACH - depth)
    return Grasp((preshape,) * 3, (speed,) * 3, pos, tuple(quat), (strain,) * 3)


def wrap_x_range(geometry: KnifeGeometry) -> tuple[float, float]:
    """Palm x [m] for which F1/F2 stay on the handle and clear the bolster."""
    low = geometry.handle_x[0] + FINGER_HALF_SPAN
    high = geometry.bolster_x[0] - FINGER_HALF_SPAN - FINGER_RADIUS - 0.002
    return low, max(low, high)


def side_wrap(geometry: KnifeGeometry, palm_side: int, x: float | None = None, f3_up: bool = True,
              standoff: float = KNUCKLE_PROTRUSION + 0.0005, preshape: float = WRAP_PRESHAPE,
              speed: float = CLOSING_SPEED, strain: float = STRAIN_TARGET) -> Grasp:
    """The tool-use grasp: the handle wrapped from the side.

    Args:
        palm_side: +1 puts the palm on the handle's +y face, -1 on its -y face.
        x: palm centre along the handle [m, knife frame]; default the handle centre.
        f3_up: F3 over the handle (else under it).
        standoff: [m] palm face to the handle face; the F1/F2 knuckles stand 11 mm proud
            of the palm, so this rests the handle on them.
    """
    low, high = wrap_x_range(geometry)
    x = float(np.clip(geometry.handle_center[0], low, high)) if x is None else x
    z_axis = np.array([0.0, -palm_side, 0.0])  # approach: into the side face
    y_axis = np.array([0.0, 0.0, 1.0 if f3_up else -1.0])
    quat = quat_from_axes(np.cross(y_axis, z_axis), y_axis)
    pos = (x, palm_side * (0.5 * geometry.handle_thickness + standoff), geometry.handle_center[2])
    return Grasp((preshape,) * 3, (speed,) * 3, pos, tuple(quat), (strain,) * 3)
