"""Barrett WAM 7-DOF kinematics and dynamics straight from Barrett's own numbers (the test oracle).

This module is deliberately independent of MuJoCo: it holds the libbarrett ``wam7w.conf`` values
(BarrettTechnology/libbarrett, the revision with alpha7 = 0; models/README.md, "Sources" and WAM steps 1, 3) and
computes from them

* the flange pose by standard (Spong) DH, ``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, with DH frame 0
  placed :data:`BASE_HEIGHT` above the mounting face, vectorised over configurations;
* each link's mass, centre of mass and inertia re-expressed in the MuJoCo body frames of ``models/wam.xml``
  (joint at the body origin, hinge about local z), so tests can check the MJCF against Barrett rather than
  against a hand-copied table.

Frames: "base" is the mounting-face frame (z up along J1). All lengths in [m], angles in [rad],
masses in [kg], inertias in [kg m^2] about the centre of mass.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "A",
    "ALPHA",
    "BASE_HEIGHT",
    "BODY_SHIFT",
    "D",
    "LB7_COM",
    "LB7_INERTIA",
    "LB7_MASS",
    "NUM_JOINTS",
    "dh_transforms",
    "flange_pose",
    "link_inertials",
]

NUM_JOINTS = 7

# Standard DH table, libbarrett config/wam7w.conf "kinematics.moving" (models/README.md, WAM step 1). No theta offsets.
A = np.array([0.0, 0.0, 0.045, -0.045, 0.0, 0.0, 0.0])
ALPHA = np.array([-np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
D = np.array([0.0, 0.0, 0.55, 0.0, 0.30, 0.0, 0.0609])

# DH frame 0 (intersection of the J1 and J2 axes) above the base mounting face (JHU base_yaw origin).
BASE_HEIGHT = 0.346

# How far each MuJoCo body origin sits along its own joint axis from DH frame i-1 (models/README.md WAM step 1): link5's
# origin is moved d5 = 0.30 out to the wrist centre; a shift along the joint axis commutes with the joint.
BODY_SHIFT = np.array([0.0, 0.0, 0.0, 0.0, 0.30, 0.0, 0.0])

# libbarrett wam7w.conf "dynamics.moving" ("from inertial specifications Sept 2008"), each in DH frame i
# (at the distal joint of link i), inertia about the CoM.
LB7_MASS = np.array([10.7677, 3.8749, 1.8023, 2.17266212, 0.35655692, 0.40915886, 0.07548270])
LB7_COM = np.array(
    [
        [-4.43e-3, 121.89e-3, -0.66e-3],
        [-2.37e-3, 31.06e-3, 15.42e-3],
        [-38.26e-3, 207.51e-3, 0.03e-3],
        [0.00553408, 0.00006822, 0.11927695],
        [0.00005483, 0.02886286, 0.00148493],
        [-0.00005923, -0.01686123, 0.02419052],
        [0.00014836, 0.00007252, -0.00335185],
    ]
)
LB7_INERTIA = np.array(
    [
        [[134880.33e-6, -2130.41e-6, -124.85e-6], [-2130.41e-6, 113283.69e-6, 685.55e-6],
         [-124.85e-6, 685.55e-6, 90463.30e-6]],
        [[21409.58e-6, 271.72e-6, 24.61e-6], [271.72e-6, 13778.75e-6, -1819.20e-6],
         [24.61e-6, -1819.20e-6, 15589.06e-6]],
        [[59110.77e-6, -2496.12e-6, 7.38e-6], [-2496.12e-6, 3245.50e-6, -17.67e-6],
         [7.38e-6, -17.67e-6, 59270.43e-6]],
        [[0.01067491, 0.00004503, -0.00135557], [0.00004503, 0.01058659, -0.00011002],
         [-0.00135557, -0.00011002, 0.00282036]],
        [[0.00037112, -0.00000008, -0.00000003], [-0.00000008, 0.00019434, -0.00001613],
         [-0.00000003, -0.00001613, 0.00038209]],
        [[0.00054889, 0.00000019, -0.00000010], [0.00000019, 0.00023846, -0.00004430],
         [-0.00000010, -0.00004430, 0.00045133]],
        [[0.00003911, 0.00000019, 0.0], [0.00000019, 0.00003877, 0.0], [0.0, 0.0, 0.00007614]],
    ]
)


def _dh(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH link transform(s) ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``; theta of shape (n,) -> (n, 4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


def dh_transforms(q: np.ndarray) -> np.ndarray:
    """Poses of DH frames 0..7 in the base (mounting-face) frame.

    Args:
        q: joint angles [rad], shape (7,) or (n, 7).

    Returns:
        Homogeneous transforms, shape (8, 4, 4) or (n, 8, 4, 4); index 0 is DH frame 0
        (:data:`BASE_HEIGHT` above the mounting face), index 7 the flange (toolplate = identity).
    """
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    if q.shape[-1] != NUM_JOINTS:
        raise ValueError(f"q must have {NUM_JOINTS} columns, got shape {q.shape}")
    out = np.empty((q.shape[0], NUM_JOINTS + 1, 4, 4))
    T = np.broadcast_to(np.eye(4), (q.shape[0], 4, 4)).copy()
    T[:, 2, 3] = BASE_HEIGHT
    out[:, 0] = T
    for i in range(NUM_JOINTS):
        T = T @ _dh(q[:, i], D[i], A[i], ALPHA[i])
        out[:, i + 1] = T
    return out[0] if single else out


def flange_pose(q: np.ndarray) -> np.ndarray:
    """Flange (toolplate) pose in the base frame, shape (4, 4) or (n, 4, 4); q in [rad]."""
    return dh_transforms(q)[..., -1, :, :]


def _rx(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def link_inertials() -> list[tuple[float, np.ndarray, np.ndarray]]:
    """LB7 link dynamics re-expressed in the MuJoCo body frames of ``models/wam.xml``.

    Body i's frame is DH frame i-1 rotated by Rz(q_i) and moved :data:`BODY_SHIFT` [i] along z, so DH frame i
    is reached from it by ``Tz(d_i - shift_i) Tx(a_i) Rx(alpha_i)``. A CoM c_i maps to ``p + R c_i`` and an
    inertia I_i to ``R I_i R^T``.

    Returns:
        Per link (1..7): (mass [kg], CoM in the body frame [m] (3,), inertia about the CoM in body axes (3, 3)).
    """
    out = []
    for i in range(NUM_JOINTS):
        R = _rx(ALPHA[i])
        p = np.array([A[i], 0.0, D[i] - BODY_SHIFT[i]])
        out.append((float(LB7_MASS[i]), p + R @ LB7_COM[i], R @ LB7_INERTIA[i] @ R.T))
    return out
