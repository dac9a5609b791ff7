"""Seeded synthetic data: the 2-D study of Section VI-A and a knife-shaped grasp set.

Neither generator was tuned to the results: the geometry below was fixed before any run.
"""

from __future__ import annotations

import numpy as np

from kbgrasp.som.layout import PsiLayout, canonical_quat

# 2-D study: 7 dense square regions (30 uniform points each), one at the centre of the
# unit square and six on a hexagon of radius STUDY_RADIUS around it, and 4 sparse corner
# squares (4 points each). These values were fixed before the first run and are kept;
# benchmarks/som.py reports how the results move with the radius.
STUDY_SIDE = 0.12
STUDY_RADIUS = 0.25
STUDY_DENSE_POINTS = 30
STUDY_CORNER_POINTS = 4


def study_centres(radius: float = STUDY_RADIUS) -> np.ndarray:
    """Centres of the 11 regions: 7 dense (hexagon + centre), then the 4 corners."""
    angles = np.deg2rad(np.arange(0, 360, 60))
    hexagon = np.column_stack([0.5 + radius * np.cos(angles), 0.5 + radius * np.sin(angles)])
    h = STUDY_SIDE / 2
    corners = np.array([(h, h), (1 - h, h), (h, 1 - h), (1 - h, 1 - h)])
    return np.vstack([[(0.5, 0.5)], hexagon, corners])


def study_2d(seed: int = 0, radius: float = STUDY_RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """Points (N x 2) in the unit square and region labels 0..10 (7..10 are the corners)."""
    rng = np.random.default_rng(seed)
    counts = [STUDY_DENSE_POINTS] * 7 + [STUDY_CORNER_POINTS] * 4
    labels = np.repeat(np.arange(len(counts)), counts)
    offsets = rng.uniform(-STUDY_SIDE / 2, STUDY_SIDE / 2, size=(labels.size, 2))
    return study_centres(radius)[labels] + offsets, labels


# Knife-shaped grasp set: the 6 training knives of Table III [cm], 36 yaws, 2 tasks.
TABLE_III_DIMS_CM = np.array([
    [29.6, 8.4, 2.8], [30.7, 8.3, 1.8], [29.6, 5.1, 2.1],
    [29.5, 3.4, 1.7], [25.8, 2.4, 1.6], [22.1, 2.4, 1.6],
])
KNIFE_YAWS_DEG = np.arange(36) * 10.0
# The rows knife_like writes: 1 task bit (delivery 0, tool use 1), dims [cm], the knife's
# quaternion, 16 grasp numbers with the palm quaternion at G[9:13]. It is the layout of
# kbgrasp.psi.LAYOUT (tests/test_som_network.py checks that they are equal).
KNIFE_LAYOUT = PsiLayout(slice(0, 1), slice(1, 4), slice(4, 8), slice(8, 24), slice(9, 13),
                         (("delivery", (0.0,)), ("tool-use", (1.0,))))
# Per-task grasp templates in the knife frame (G's order: finger start angles, closing
# velocities, palm position, palm quaternion, gauge targets); the position and spread
# depend on the knife box, the rest is constant per task, plus seeded noise.
_VELOCITY = {0: 1.0, 1: 1.5}          # closing velocity [rad/s]
_GAUGE = {0: 0.3, 1: 0.6}             # strain-gauge target [N m]
# Palm orientations: 160 deg about x (top, tilted) and 90 deg about x (side). Both keep w
# well away from 0, so noise cannot flip the canonical w >= 0 sign of psi^G's quaternion,
# which layer 4 compares with the plain Euclidean distance (docs/paper-notes.md).
_HAND_QUAT = {0: (np.cos(np.deg2rad(80)), np.sin(np.deg2rad(80)), 0.0, 0.0),
              1: (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)}
_NOISE = np.array([0.01] * 3 + [0.02] * 3 + [0.002] * 3 + [0.01] * 4 + [0.01] * 3)


def _grasp_template(task: np.ndarray, dims_cm: np.ndarray) -> np.ndarray:
    """Noise-free psi^G for each (task bit, knife box) row."""
    L, W, T = dims_cm[:, 0] / 100, dims_cm[:, 1] / 100, dims_cm[:, 2] / 100
    tool = task == 1
    spread = np.where(tool, 0.4 + 5.0 * T, 0.2 + 2.0 * W)            # initial joint angle [rad]
    hand = np.where(tool[:, None],
                    np.stack([-0.3 * L, 0.03 + T / 2, np.zeros_like(L)], axis=1),   # handle, from the side
                    np.stack([0.2 * L, np.zeros_like(L), 0.03 + W / 2], axis=1))    # blade, from the top
    quat = np.array([_HAND_QUAT[int(t)] for t in (0, 1)])[task.astype(int)]
    vel = np.where(tool, _VELOCITY[1], _VELOCITY[0])
    gauge = np.where(tool, _GAUGE[1], _GAUGE[0])
    return np.column_stack([np.repeat(spread[:, None], 3, 1), np.repeat(vel[:, None], 3, 1),
                            hand, quat, np.repeat(gauge[:, None], 3, 1)])


def knife_like(n_trials: int = 1, seed: int = 0) -> np.ndarray:
    """Synthetic psi rows shaped like the paper's knife data: 6 knives x 36 yaws x 2 tasks x trials.

    ``n_trials = 1`` gives the 432-row set. Rows follow :data:`KNIFE_LAYOUT`; the
    grasp part is a per-task template in the knife frame (so it does not depend on the yaw)
    with Gaussian noise, not a simulated grasp.
    """
    rng = np.random.default_rng(seed)
    task, knife, yaw, _ = (a.ravel() for a in np.meshgrid(
        np.arange(2), np.arange(len(TABLE_III_DIMS_CM)), np.arange(KNIFE_YAWS_DEG.size), np.arange(n_trials),
        indexing="ij"))
    dims = TABLE_III_DIMS_CM[knife]
    half = np.deg2rad(KNIFE_YAWS_DEG[yaw]) / 2
    quat = canonical_quat(np.column_stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)]))
    n_grasp = KNIFE_LAYOUT.grasp.stop - KNIFE_LAYOUT.grasp.start
    grasp = _grasp_template(task, dims) + rng.normal(size=(task.size, n_grasp)) * _NOISE
    hq = KNIFE_LAYOUT.hand_quat
    grasp[:, hq] = canonical_quat(grasp[:, hq])
    return np.column_stack([task.astype(float), dims, quat, grasp])
