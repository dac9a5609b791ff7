"""Knife dimensions: the bounding box that names a knife, and the paper's presets.

A knife is known to the method only by its bounding box (Section II of the paper):
length along the blade, width from edge to spine, thickness across the handle, in cm
as in Tables III and IV. The geometry built from these numbers lives in
:mod:`kbgrasp.knife.geometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Bounds of what a kitchen knife can be [cm]. The upper bounds are larger than any
# chef's knife or cleaver; the lower bounds keep a blade, a bolster and a handle
# buildable from the box (a 2 mm blade needs a thicker handle, a handle needs length).
MIN_LENGTH_CM, MAX_LENGTH_CM = 10.0, 50.0
MIN_WIDTH_CM, MAX_WIDTH_CM = 1.0, 15.0
MIN_THICKNESS_CM, MAX_THICKNESS_CM = 0.5, 5.0


@dataclass(frozen=True)
class KnifeDims:
    """A knife's bounding box [cm]: length >= width >= thickness > 0."""

    length_cm: float
    width_cm: float
    thickness_cm: float

    def __post_init__(self) -> None:
        named = {
            "length": self.length_cm,
            "width": self.width_cm,
            "thickness": self.thickness_cm,
        }
        for name, value in named.items():
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"knife {name} must be a finite number of cm, got {value!r}")
            if value <= 0:
                raise ValueError(f"knife {name} must be > 0 cm, got {value:g}")
        if self.width_cm > self.length_cm:
            raise ValueError(
                f"knife width {self.width_cm:g} cm is larger than its length {self.length_cm:g} cm"
            )
        if self.thickness_cm > self.width_cm:
            raise ValueError(
                f"knife thickness {self.thickness_cm:g} cm is larger than its width {self.width_cm:g} cm"
            )
        bounds = {
            "length": (self.length_cm, MIN_LENGTH_CM, MAX_LENGTH_CM),
            "width": (self.width_cm, MIN_WIDTH_CM, MAX_WIDTH_CM),
            "thickness": (self.thickness_cm, MIN_THICKNESS_CM, MAX_THICKNESS_CM),
        }
        for name, (value, low, high) in bounds.items():
            if value > high:
                raise ValueError(
                    f"knife {name} {value:g} cm is larger than a kitchen knife could be (max {high:g} cm)"
                )
            if value < low:
                raise ValueError(f"knife {name} {value:g} cm is too small to build (min {low:g} cm)")

    @property
    def as_cm(self) -> tuple[float, float, float]:
        """(length, width, thickness) [cm], the paper's psi^D."""
        return (self.length_cm, self.width_cm, self.thickness_cm)

    @property
    def as_m(self) -> tuple[float, float, float]:
        """(length, width, thickness) [m]."""
        return (self.length_cm / 100.0, self.width_cm / 100.0, self.thickness_cm / 100.0)


# Table III (training knives) and Table IV (novel knives), numbered as in the paper.
PRESETS: dict[str, KnifeDims] = {
    "train-1": KnifeDims(29.6, 8.4, 2.8),
    "train-2": KnifeDims(30.7, 8.3, 1.8),
    "train-3": KnifeDims(29.6, 5.1, 2.1),
    "train-4": KnifeDims(29.5, 3.4, 1.7),
    "train-5": KnifeDims(25.8, 2.4, 1.6),
    "train-6": KnifeDims(22.1, 2.4, 1.6),
    "novel-1": KnifeDims(29.2, 6.7, 1.7),
    "novel-2": KnifeDims(25.9, 2.5, 1.6),
    "novel-3": KnifeDims(21.1, 3.4, 1.5),
}
TRAINING_KNIVES = tuple(f"train-{i}" for i in range(1, 7))
NOVEL_KNIVES = tuple(f"novel-{i}" for i in range(1, 4))
# The paper's 36 orientations (Section VI-B): every 10 degrees about the vertical.
TRAINING_YAWS_DEG = tuple(float(10 * i) for i in range(36))


def canonical_yaw(yaw_deg: float) -> float:
    """The yaw as one number in [0, 360) [deg]: 720 -> 0, -90 -> 270, -0 -> 0.

    A yaw already in [0, 360) comes back unchanged, bit for bit (``%`` of floats is exact
    there), so every ordinary slot keeps its key and its seeded grasps. A yaw that would
    print as 360 (``359.9999999``) is 0.

    Raises:
        ValueError: the yaw is not a finite number.
    """
    yaw = float(yaw_deg)
    if not math.isfinite(yaw):
        raise ValueError(f"yaw {yaw_deg!r} must be a finite number of degrees")
    yaw %= 360.0
    if yaw == 0.0 or f"{yaw:g}" == "360":
        return 0.0
    return yaw


def parse_knife(text: str) -> KnifeDims:
    """A preset name (``train-1`` ... ``novel-3``) or ``L,W,T`` in cm.

    Raises:
        ValueError: an unknown name, a malformed triple, or dims no knife can have.
    """
    text = text.strip()
    if text in PRESETS:
        return PRESETS[text]
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3:
        presets = ", ".join(PRESETS)
        raise ValueError(f"knife {text!r} is neither a preset ({presets}) nor L,W,T in cm")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"knife dims {text!r} are not three numbers L,W,T in cm") from None
    return KnifeDims(*values)


def knife_label(dims: KnifeDims) -> str:
    """The preset name of ``dims`` if it is one, else ``"L,W,T"``."""
    for name, preset in PRESETS.items():
        if preset == dims:
            return name
    return f"{dims.length_cm:g},{dims.width_cm:g},{dims.thickness_cm:g}"
