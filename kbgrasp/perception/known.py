"""What perception may know besides the pictures: the table and the robot at ``home``.

The robot's geoms come from its own model (``wam_bhand_spec``), posed at its ``home`` key,
each as a world box grown by ROBOT_MARGIN; nothing of the knife's scene is read.
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np

from kbgrasp.robot.spec import wam_bhand_spec
from kbgrasp.sim.scene import TABLE_CENTER_X, TABLE_HALF

ROBOT_MARGIN = 0.02  # [m] the robot's geom boxes grown by this


@lru_cache(maxsize=1)
def robot_boxes() -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) world AABBs (K, 3) of the robot's geoms at ``home``, grown by ROBOT_MARGIN."""
    model = wam_bhand_spec().compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    lo, hi = [], []
    for g in range(model.ngeom):
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        rot = data.geom_xmat[g].reshape(3, 3)
        world_c = data.geom_xpos[g] + rot @ centre
        world_h = np.abs(rot) @ half
        lo.append(world_c - world_h - ROBOT_MARGIN)
        hi.append(world_c + world_h + ROBOT_MARGIN)
    return np.array(lo), np.array(hi)


def clear_of_robot(a: np.ndarray, b: np.ndarray) -> bool:
    """True when the segment from world point ``a`` to ``b`` passes through none of the robot's
    boxes (a camera's line of sight past the arm at ``home``; the slab test on each box)."""
    lo, hi = robot_boxes()
    a, d = np.asarray(a, dtype=float), np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - a) / d, (hi - a) / d
    near = np.where(d == 0, np.where((a > lo) & (a < hi), -np.inf, np.inf), np.minimum(t0, t1)).max(axis=1)
    far = np.where(d == 0, np.where((a > lo) & (a < hi), np.inf, -np.inf), np.maximum(t0, t1)).min(axis=1)
    return not bool(((near <= far) & (far >= 0.0) & (near <= 1.0)).any())


ROBOT_CELL = 0.01  # [m] the robot's boxes rasterized into cells of this size for the lookup


@lru_cache(maxsize=1)
def robot_cells() -> tuple[np.ndarray, np.ndarray]:
    """(origin, occupancy grid): cells touched by a robot box (so up to one cell more than the boxes)."""
    lo, hi = robot_boxes()
    origin = lo.min(axis=0)
    shape = np.ceil((hi.max(axis=0) - origin) / ROBOT_CELL).astype(int) + 1
    grid = np.zeros(shape, dtype=bool)
    for a, b in zip(lo, hi):
        i0 = np.floor((a - origin) / ROBOT_CELL).astype(int)
        i1 = np.floor((b - origin) / ROBOT_CELL).astype(int) + 1
        grid[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]] = True
    return origin, grid


def off_robot(points: np.ndarray) -> np.ndarray:
    """(N,) True where a world point is outside every robot box (a grid lookup, only for the
    points inside the grid's extent: most points, on the table, are nowhere near the robot)."""
    origin, grid = robot_cells()
    points = np.asarray(points, dtype=np.float64)
    out = np.ones(len(points), dtype=bool)
    near = np.ones(len(points), dtype=bool)
    for axis in range(3):  # column by column (a reduction across (N, 3) rows is slower)
        cell = np.floor((points[:, axis] - origin[axis]) / ROBOT_CELL)
        near &= (cell >= 0) & (cell < grid.shape[axis])
    rows = np.flatnonzero(near)
    if len(rows) == 0:
        return out
    idx = np.floor((points[rows] - origin) / ROBOT_CELL).astype(np.int64)
    out[rows[grid[idx[:, 0], idx[:, 1], idx[:, 2]]]] = False
    return out


TABLE_OVERHANG = 0.30  # [m] a knife near the table's edge may stick out this far


def on_table(points: np.ndarray) -> np.ndarray:
    """(N,) True where a point lies over the table top or just beyond its edge (an overhanging
    knife); the floor, 0.75 m down, is removed by its height."""
    hx, hy, _ = TABLE_HALF
    return ((np.abs(points[..., 0] - TABLE_CENTER_X) < hx + TABLE_OVERHANG)
            & (np.abs(points[..., 1]) < hy + TABLE_OVERHANG))
