"""BarrettHand finger control: the BH8-280's coupled closing and TorqueSwitch breakaway.

The real hand closes each finger with one motor. While the clutch is engaged the distal
(outer) joint follows the inner joint at 1/3; when the inner link meets enough
resistance the clutch breaks away, the inner link stops and the motor drives only the
fingertip, 4x faster per motor turn (1/93.75 = 1/125 + 1/375), until it stalls
(models/README.md, "BarrettHand" step 6: Barrett's wiki and libbarrett). The worm drive is
not backdrivable, so a stopped finger holds where it stopped.

:class:`BarrettHandController` emulates this on the position actuators of
``models/barrett_hand.xml``: it advances each finger's joint targets at the commanded
velocity and, per finger, switches

    COUPLED --(inner torque > breakaway)--> BROKEN --(distal stalls)--> HELD
    COUPLED --(strain gauge >= target, or distal stalls)----------------> HELD

Frozen targets are the stall-and-hold behaviour measured to hold a knife (models/README.md,
"Finger clutch (TorqueSwitch) emulation"); call :meth:`update` every physics
step while :attr:`closing` is true (targets move by v * dt per step, so a coarser rate
would overshoot the breakaway torque).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import mujoco
import numpy as np

FINGERS = ("f1", "f2", "f3")
INNER_MAX = 2.4435  # [rad] 140 deg
OUTER_MAX = 0.8378  # [rad] 48 deg
MAX_CLOSING_SPEED = 2.44  # [rad/s] open to closed in 1.0 s (Barrett's spec; models/README.md, BarrettHand step 5)
# A finger asked to close slower than this closes at this speed: a grasp measured on a
# finger that touched at once records a closing speed near 0, which would never close.
MIN_CLOSING_SPEED = 0.5  # [rad/s]

# Clutch thresholds. No published breakaway torque exists (the firmware sets it). 1.3 N m is the
# value found to hold a knife (models/README.md, "Finger clutch (TorqueSwitch) emulation"); with it a
# fingertip pushes a rigid plate with about 17 N (tests/test_hand.py), near the datasheet's 15 N active force.
BREAKAWAY_TORQUE = 1.3  # [N m] inner joint
# The firmware acts on a filtered strain signal; without it a contact impact's spike
# would stop a finger before it squeezes.
STRAIN_FILTER_TIME = 0.03  # [s] first-order low-pass
DISTAL_STALL_TORQUE = 0.6  # [N m] outer joint (the strain gauge's reading)


class FingerState(enum.Enum):
    OPEN = "open"  # holding its preshape
    COUPLED = "coupled"  # closing, distal = inner / 3
    BROKEN = "broken"  # inner stopped, distal closing at 4x
    HELD = "held"  # both stopped; targets frozen


@dataclass
class _Finger:
    inner_act: int
    outer_act: int
    inner_qadr: int
    outer_qadr: int
    inner_dadr: int
    outer_dadr: int
    strain_adr: int
    inner_kp: float  # [N m/rad] servo stiffness, to set a frozen target's holding torque
    outer_kp: float
    state: FingerState = FingerState.OPEN
    speed: float = 0.0  # [rad/s] commanded inner closing speed
    strain_target: float = DISTAL_STALL_TORQUE  # [N m]
    inner_target: float = 0.0
    outer_target: float = 0.0
    strain_filtered: float = 0.0  # [N m]


class BarrettHandController:
    """Drives a BarrettHand's actuators like its firmware closes the fingers.

    Args:
        model: a compiled model containing ``models/barrett_hand.xml``.
        prefix: the name prefix the hand got when it was attached (e.g. ``"hand/"``).
    """

    def __init__(self, model: mujoco.MjModel, prefix: str = "") -> None:
        self.prefix = prefix
        self._spread_act = model.actuator(prefix + "spread").id
        self._spread_target = 0.0
        self.fingers: dict[str, _Finger] = {}
        for f in FINGERS:
            inner = model.joint(f"{prefix}{f}_inner")
            outer = model.joint(f"{prefix}{f}_outer")
            sensor = model.sensor(f"{prefix}{f}_strain")
            self.fingers[f] = _Finger(
                inner_act=model.actuator(f"{prefix}{f}_inner").id,
                outer_act=model.actuator(f"{prefix}{f}_outer").id,
                inner_qadr=int(inner.qposadr[0]),
                outer_qadr=int(outer.qposadr[0]),
                inner_dadr=int(inner.dofadr[0]),
                outer_dadr=int(outer.dofadr[0]),
                strain_adr=int(sensor.adr[0]),
                inner_kp=float(model.actuator_gainprm[model.actuator(f"{prefix}{f}_inner").id, 0]),
                outer_kp=float(model.actuator_gainprm[model.actuator(f"{prefix}{f}_outer").id, 0]),
            )

    # -- commands ---------------------------------------------------------------

    def preshape(self, data: mujoco.MjData, spread: float, inner: np.ndarray | list[float]) -> None:
        """Set the spread [rad] and each finger's inner angle [rad] (distal at 1/3); fingers go OPEN."""
        self._spread_target = float(np.clip(spread, 0.0, np.pi))
        data.ctrl[self._spread_act] = self._spread_target
        for finger, q in zip(self.fingers.values(), inner, strict=True):
            finger.state = FingerState.OPEN
            finger.inner_target = float(np.clip(q, 0.0, INNER_MAX))
            finger.outer_target = min(finger.inner_target / 3.0, OUTER_MAX)
            self._write(data, finger)

    def close(self, speeds: np.ndarray | list[float], strain_targets: np.ndarray | list[float]) -> None:
        """Start closing each finger at ``speeds`` [rad/s] until its strain gauge reads
        ``strain_targets`` [N m] (capped at the stall torque) or it stalls."""
        for finger, v, sg in zip(self.fingers.values(), speeds, strain_targets, strict=True):
            finger.speed = float(np.clip(v, MIN_CLOSING_SPEED, MAX_CLOSING_SPEED))
            finger.strain_filtered = 0.0
            finger.strain_target = float(np.clip(sg, 0.0, DISTAL_STALL_TORQUE))
            finger.state = FingerState.COUPLED

    @property
    def closing(self) -> bool:
        """True while any finger still moves under :meth:`update`."""
        return any(f.state in (FingerState.COUPLED, FingerState.BROKEN) for f in self.fingers.values())

    def states(self) -> dict[str, FingerState]:
        return {name: f.state for name, f in self.fingers.items()}

    # -- the per-step clutch ----------------------------------------------------------

    def update(self, data: mujoco.MjData, dt: float) -> None:
        """Advance the closing fingers by one step of ``dt`` [s] and apply the clutch logic."""
        alpha = min(dt / STRAIN_FILTER_TIME, 1.0)
        for finger in self.fingers.values():
            finger.strain_filtered += alpha * (data.sensordata[finger.strain_adr] - finger.strain_filtered)
            if finger.state is FingerState.COUPLED:
                self._update_coupled(data, finger, dt)
            elif finger.state is FingerState.BROKEN:
                self._update_broken(data, finger, dt)

    def _update_coupled(self, data: mujoco.MjData, finger: _Finger, dt: float) -> None:
        strain = finger.strain_filtered
        if strain >= finger.strain_target or strain >= DISTAL_STALL_TORQUE:
            self._freeze_inner(data, finger, data.actuator_force[finger.inner_act])
            self._hold(data, finger, strain)
            return
        if data.actuator_force[finger.inner_act] > BREAKAWAY_TORQUE or finger.inner_target >= INNER_MAX:
            finger.state = FingerState.BROKEN
            self._freeze_inner(data, finger, BREAKAWAY_TORQUE)
            return
        finger.inner_target = min(finger.inner_target + finger.speed * dt, INNER_MAX)
        finger.outer_target = min(finger.inner_target / 3.0, OUTER_MAX)
        self._write(data, finger)

    def _update_broken(self, data: mujoco.MjData, finger: _Finger, dt: float) -> None:
        strain = finger.strain_filtered
        at_limit = data.qpos[finger.outer_qadr] >= OUTER_MAX - 1e-3 or finger.outer_target >= OUTER_MAX
        if strain >= finger.strain_target or at_limit:
            self._hold(data, finger, min(strain, finger.strain_target))
            return
        # After breakaway the motor drives only the fingertip: 4x the coupled distal rate.
        finger.outer_target = min(finger.outer_target + 4.0 * finger.speed / 3.0 * dt, OUTER_MAX)
        self._write(data, finger)

    def _freeze_inner(self, data: mujoco.MjData, finger: _Finger, torque: float) -> None:
        """Stop the inner link where it is, pushing on with ``torque`` [N m] (at most the
        breakaway torque: the clutch slips above it)."""
        torque = float(np.clip(torque, 0.0, BREAKAWAY_TORQUE))
        finger.inner_target = min(data.qpos[finger.inner_qadr] + torque / finger.inner_kp, INNER_MAX)
        self._write(data, finger)

    def _hold(self, data: mujoco.MjData, finger: _Finger, strain: float) -> None:
        """Stop the distal link where it is, keeping ``strain`` [N m] on it (worm drives
        do not backdrive, so a held finger stays put)."""
        finger.state = FingerState.HELD
        torque = float(np.clip(strain, 0.0, DISTAL_STALL_TORQUE))
        finger.outer_target = min(data.qpos[finger.outer_qadr] + torque / finger.outer_kp, OUTER_MAX)
        self._write(data, finger)

    def _write(self, data: mujoco.MjData, finger: _Finger) -> None:
        data.ctrl[finger.inner_act] = finger.inner_target
        data.ctrl[finger.outer_act] = finger.outer_target

    # -- readings -------------------------------------------------------------------

    def strain(self, data: mujoco.MjData) -> np.ndarray:
        """Strain-gauge readings [N m], torque about each distal joint (F1, F2, F3)."""
        return np.array([data.sensordata[f.strain_adr] for f in self.fingers.values()])

    def inner_angles(self, data: mujoco.MjData) -> np.ndarray:
        return np.array([data.qpos[f.inner_qadr] for f in self.fingers.values()])

    def outer_angles(self, data: mujoco.MjData) -> np.ndarray:
        return np.array([data.qpos[f.outer_qadr] for f in self.fingers.values()])
