"""From depth images to a knife: its box (L, W, T), where its box centre is, its yaw over 360 deg.

Known: the cameras' calibration, the table (its top is z = 0 of the world frame, its extent)
and the robot at ``home`` (its geoms' boxes from its own model, nothing of the knife's). Not
known: the knife and the foam block it stands in, which is built per knife (its length and
pose follow the knife's). Steps (docs/perception.md says why each is what it is):

1. every camera's depth through an edge-preserving spatial filter (5 x 5, neighbours within 8 mm),
   its valid pixels back-projected to the world frame, one cloud (each point's camera kept);
2. the table removed (points above it by more than 3 sigma of their depth error, on the table),
   and the robot (points inside its geoms' boxes, grown by 2 cm);
3. boards removed: a box lying on the table whose level top holds a 5 cm disk (a height map's
   morphological opening; no knife's top is that wide, the foam's is split by the blade);
4. the points split into connected clusters (5 mm voxels, neighbours linked, scipy.ndimage); the
   object is the largest cluster whose top band is narrow (a knife's top is at most T wide),
   with the narrow pieces that continue its top's line (a handle a gap in the depth cut off);
5. the foam's top is the lowest dense level of that cluster (a z histogram); its footprint the
   cells of that level that survive a morphological opening (the handle's sides crossing the
   level are thin lines, the foam's top is 8 cm wide), boxed by trimesh's oriented bounds;
   points over the footprint below the foam's top (+ margin) are the foam, the rest the knife;
6. the knife's axis: a line through the top of the knife (the spine and the handle's top lie on
   one line, whose points are symmetric about the blade plane), refined on the blade's faces;
7. which end is the handle: the handle's top is T wide, the blade's spine 2-4 mm, so the top
   band of the handle's end zone (each zone's own top) is wider and holds more points;
8. L: the extent of the knife's points along the axis, each end's dropped outline put back (a
   point, or a face); T: across the axis at the handle (two sides seen: between them, the far
   one from a robot-side camera asked for when the others saw one side; one: to the top's far
   rim, or a rounded side mirrored in the blade's plane); W: the top's height above the
   foam (the handle's top face, or the spine's outline where it stands higher) plus the slot's
   depth (the fixture's convention, :func:`kbgrasp.sim.scene.slot_depth`, a known property of the
   foam holder); the box centre halfway between the ends, on the axis, W/2 below the top.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import scipy.ndimage
import scipy.optimize
import trimesh

from kbgrasp.knife.dims import MAX_LENGTH_CM, MIN_LENGTH_CM, KnifeDims
from kbgrasp.knife.geometry import BOLSTER_LENGTH_FRACTION, HANDLE_LENGTH_FRACTION
from kbgrasp.perception.known import clear_of_robot, off_robot, on_table
from kbgrasp.perception.render import Frame, flat_rays, ray_heights
from kbgrasp.sim.cameras import ON_DEMAND, CameraMount
from kbgrasp.sim.scene import Placement, slot_depth

SMOOTH_RADIUS = 2  # [px] the spatial filter's neighbourhood: 5 x 5
SMOOTH_JUMP = 0.008  # [m] neighbours farther in depth than this are another surface
TABLE_MARGIN = 0.003  # [m] above 3 sigma, so the table's rounding to 1 mm stays below
MAY_SLACK = 0.0005  # [m] the raw pre-selection's bound lowered by this (float32 rounding)
MAX_OBJECT_Z = 0.40  # [m] nothing on the table stands higher; above it is the robot
CLUSTER_CELL = 0.005  # [m] voxel of the clustering (neighbouring voxels link: points up to 10 mm apart)
MAX_TOP_WIDTH = 0.06  # [m] a knife's top band is no wider (T <= 5 cm); the field world's board is 8 cm
MIN_POINTS = 60  # an object seen by fewer points is not one
MIN_TOP_Z = 0.03  # [m] the knife's cluster must reach this high
PIECE_LEVEL = 0.02  # [m] a piece cut off the knife (its handle) has its top this near the knife's
PIECE_TURN = 10.0  # [deg] its top band runs along the knife's top within this
PIECE_ACROSS = 0.02  # [m] its points lie this near the knife's top line (T <= 5 cm: half of it, less a margin)
PIECE_GAP = 0.04  # [m] and start at most this far past the knife's end
LEVEL_BIN = 0.002  # [m] z histogram bin for the foam's top
FOAM_CELL = 0.004  # [m] footprint raster cell
FOAM_OPENING = 2  # cells: the opening's iterations (removes lines up to ~2 x 2 cells wide)
FOAM_MARGIN = 0.006  # [m] above the foam top: points below are foam or the blade in its slot
TOP_BAND = 0.003  # [m] the knife's top band (spine and handle top) is this deep
END_FRACTION = 0.25  # of L: the end zones compared for the handle
HANDLE_FRACTION = 0.25  # of L: the handle zone measured for T
BUTT_CLEARANCE = 0.015  # [m] T is measured clear of the butt (its end face lies across the axis)
MIN_FACE_POINTS = 20  # a side face seen by fewer points is not seen
BUTT_ZONE = 0.03  # [m] the points this near the butt place it
BUTT_PERCENTILE = 2.0
END_FACING = 0.5  # cos 60 deg: a camera this square on to the handle's end sees its end face
BOARD_CELL = 0.004  # [m] the height map's cell for wide tops
LEVEL_STEP = 0.003  # [m] neighbouring cells of one level top differ by less
MIN_BOARD_TOP = 0.01  # [m] a wide top lower than this is not looked for
WIDE_TOP = 0.05  # [m] a disk this wide fits in a board's top (8 cm), in no knife's (<= 3 cm) or foam half (4 cm)
BOARD_GROW = 0.006  # [m] a wide top's box grown by this (its walls' noise); the foam is 15 mm away
BOARD_SEARCH = 0.02  # [m] the top's level points are looked for this far past its level cells (the knife: 4 cm or more)
BOARD_RIM = 0.015  # [m] and by this at the top's own level (within BOARD_RIM_DEPTH)
BOARD_RIM_DEPTH = 0.005  # [m]
MAX_MIRRORED = 1.8  # a mirrored T more than this times the top's is a plane misplaced, not a rounded side
MAX_REFINE_DEG = 4.0  # [deg] the blade faces' line turns the top band's by less, or is not taken
ROUNDED_SHARE = 0.97  # and whose top band spans less of the way to the far rim than this
ROUNDED_SPREAD = 0.00115  # [m] a side seen whose points spread wider across the axis (quartiles) is rounded
TIP_ZONE = 0.005  # [m] the tip's last points: a front face if they span more than FRONT_FACE in height
FRONT_FACE = 0.015  # [m]
TIP_OUTLIERS = 5  # an isolated farthest point: the front-face test again behind the 5th farthest
OUTLIER_FRONT_FACE = 0.030  # [m] and for a face this tall (chosen on the training knives and families)
BLADE_ZONE = (0.5, 0.85)  # of L from the butt: the blade's faces that place the plane
HALF_BLADE = 0.00125  # [m] half a blade's thickness (2.5 mm, the families' middle), when one face is seen
ENVELOPE_BIN = 0.01  # [m] along the axis: the highest point per bin is the knife's upper outline
ENVELOPE_PERCENTILE = 75.0  # of the outline: the spine's straight part
SPINE_OFFSET = 0.0  # [m] added to the outline's level
SPINE_ABOVE = 0.003  # [m] the spine is the top when it stands this much above the handle's top face
# [px] lost at the tip (chosen on the training knives and families: their least worst |L|; thin blades lose more)
TIP_DROPPED_PX = 4.5
HANDLE_REACH = 0.035  # [m] across the axis: the handle's far side lies within this (T <= 5 cm, half of it and a margin)
HANDLE_LOOK_MARGIN = 0.01  # [m] the on-demand view's box past the handle zone's ends and above its top
MAX_SIDE_ANGLE = 75.0  # [deg] an on-demand camera farther than this from the handle side's normal sees it edge-on

# Asked of the rig when the standing cameras saw the handle from one side: an on-demand
# camera's picture of the window where the given world points (the handle's box) project.
Look = Callable[[CameraMount, np.ndarray], "Frame | None"]


@dataclass(frozen=True)
class Perceived:
    """What the cameras saw of the knife.

    ``center`` is the box centre in the world frame; ``yaw_deg`` turns the knife frame's +x (toward
    the tip) from the world's +x about +z. ``x, y`` are the yaw axis of :class:`Placement`
    (the vertical through the heel), found from the centre through the paper shape of the perceived
    box (the heel is a shape's property, which no camera sees); the hand is placed from
    ``center`` and the yaw (:meth:`pose`).
    """

    dims: KnifeDims
    center: tuple[float, float, float]
    yaw_deg: float
    x: float
    y: float
    points: np.ndarray = field(repr=False, compare=False)  # (N, 3) the knife's points
    diagnostics: dict[str, Any] = field(default_factory=dict, compare=False)

    def placement(self) -> Placement:
        return Placement(self.dims, self.yaw_deg, self.x, self.y)

    def rotation(self) -> np.ndarray:
        c, s = np.cos(np.radians(self.yaw_deg)), np.sin(np.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(box centre, rotation) of the perceived knife frame in the world."""
        return np.array(self.center), self.rotation()


@dataclass(frozen=True)
class PerceptionFailure:
    """No knife could be made out; ``reason`` says why (the trial fails at stage "perception")."""

    reason: str
    diagnostics: dict[str, Any] = field(default_factory=dict)

    stage = "perception"


def smooth_depth(depth: np.ndarray, radius: int = SMOOTH_RADIUS, jump: float = SMOOTH_JUMP,
                 at: np.ndarray | None = None) -> np.ndarray:
    """An edge-preserving spatial filter: each valid pixel becomes the mean of the valid pixels
    of its (2r+1)^2 neighbourhood whose depth is within ``jump`` of its own (a stereo camera's
    spatial post-filter does the same job); invalid pixels stay invalid. ``at`` (a mask): only
    those pixels are filtered (the others are 0); each is what the whole image's filter gives."""
    valid = depth > 0
    h, w = depth.shape
    depth = depth.astype(np.float32, copy=False)
    pad = np.pad(depth, radius)
    if at is not None:
        v, u = np.nonzero(at & valid)
        out = np.zeros((h, w), dtype=np.float32)
        out[v, u] = _smooth_at(depth, v, u, radius, jump)
        return out
    total = np.zeros((h, w), dtype=np.float32)
    count = np.zeros((h, w), dtype=np.float32)
    near = np.empty((h, w), dtype=bool)
    diff = np.empty((h, w), dtype=np.float32)
    jump32 = np.float32(jump)
    for dv in range(2 * radius + 1):
        for du in range(2 * radius + 1):
            other = pad[dv:dv + h, du:du + w]
            # An invalid neighbour (0) is never within ``jump`` of a valid depth (>= the sensor's
            # minimum range), so one comparison tells both.
            np.subtract(other, depth, out=diff)
            np.abs(diff, out=diff)
            np.less(diff, jump32, out=near)
            total += other * near
            count += near
    return np.where(valid, total / np.maximum(count, np.float32(1.0)), np.float32(0.0)).astype(np.float32)


def _smooth_at(depth: np.ndarray, v: np.ndarray, u: np.ndarray, radius: int = SMOOTH_RADIUS,
               jump: float = SMOOTH_JUMP) -> np.ndarray:
    """:func:`smooth_depth` at the valid pixels (v, u) only, as a vector (the same values: the
    neighbours gathered at once, one row an offset in the loop's order, and summed row by row,
    which is the loop's order of additions)."""
    h, w = depth.shape
    depth = depth.astype(np.float32, copy=False)
    flat = np.pad(depth, radius).ravel()
    stride = w + 2 * radius
    centre = (v + radius) * stride + (u + radius)
    offsets = np.array([dv * stride + du for dv in range(-radius, radius + 1) for du in range(-radius, radius + 1)])
    others = flat[offsets[:, None] + centre[None, :]]
    # An invalid neighbour (0) is never within ``jump`` of a valid depth, so it is never near.
    near = (np.abs(others - flat[centre]) < np.float32(jump)).astype(np.float32)
    others *= near
    return np.add.reduce(others, axis=0) / np.maximum(np.add.reduce(near, axis=0), np.float32(1.0))


def scene_points(frames: list[Frame]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points above the table and off the robot, with each point's depth RMS [m] and the
    index of the frame (camera) that saw it."""
    clouds, sigmas, cams = [], [], []
    for index, frame in enumerate(frames):
        if frame.depth.size == 0:
            continue
        # Heights first, on the whole window (cheap); the filter and the points only where
        # something may stand (most of a window is table).
        cam_pos = frame.mount.world_from_camera[:3, 3]
        u0, v0 = frame.origin
        h, w = frame.depth.shape
        rz = ray_heights(frame.mount)[v0:v0 + h, u0:u0 + w]
        raw = np.float32(cam_pos[2]) + frame.depth * rz
        # The filter moves a pixel's depth by less than SMOOTH_JUMP (it averages neighbours
        # within it), so a pixel kept below (height > 3 sigma + margin after the filter) has a
        # raw height above 3 sigma(z - jump) + margin - jump |ray z|: the table's noisy pixels,
        # most of those above the margin, are never filtered (the kept ones are the same).
        # The bound with the window's least sigma first (cheap, on the whole window: sigma grows
        # with depth), then with each pixel's.
        floor = np.float32(TABLE_MARGIN - MAY_SLACK) + np.float32(SMOOTH_JUMP) * rz
        valid = frame.valid
        if not valid.any():
            continue
        least = 3.0 * frame.mount.sensor.depth_rms(max(float(frame.depth[valid].min()) - SMOOTH_JUMP, 0.0)) - MAY_SLACK
        cand = np.flatnonzero((raw > floor + np.float32(least)) & (raw < MAX_OBJECT_Z + 0.05) & valid)
        depth = frame.depth.ravel()[cand]
        lowest = 3.0 * frame.mount.sensor.depth_rms(np.maximum(depth - np.float32(SMOOTH_JUMP), np.float32(0.0))) \
            + floor.ravel()[cand]
        v, u = np.divmod(cand[raw.ravel()[cand] > lowest], w)
        z = _smooth_at(frame.depth, v, u).astype(np.float64)
        ray = np.take(flat_rays(frame.mount), (v + v0) * frame.mount.sensor.width + (u + u0), axis=0).astype(np.float64)
        height = cam_pos[2] + z * ray[:, 2]
        sigma = frame.mount.sensor.depth_rms(z)
        above = np.flatnonzero((height > 3.0 * sigma + TABLE_MARGIN) & (height < MAX_OBJECT_Z))
        clouds.append(cam_pos + z[above, None] * ray[above])  # rows by index (a boolean mask of (N, 3) costs more)
        sigmas.append(sigma[above])
        cams.append(np.full(len(above), index, dtype=np.int64))
    if not clouds:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
    pts, sigma, cam = np.concatenate(clouds), np.concatenate(sigmas).astype(np.float64), np.concatenate(cams)
    keep = on_table(pts)
    keep[keep] = off_robot(pts[keep])
    return pts[keep], sigma[keep], cam[keep]


def _colmin(a: np.ndarray) -> np.ndarray:
    """``a.min(axis=0)`` of an (N, k) array column by column (numpy's reduction across short
    rows is ~10x slower on these arrays; the same values)."""
    return np.array([a[:, i].min() for i in range(a.shape[1])])


def _colmax(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=0)``, column by column (see :func:`_colmin`)."""
    return np.array([a[:, i].max() for i in range(a.shape[1])])


def _colmean(a: np.ndarray) -> np.ndarray:
    """``a.mean(axis=0)``, column by column (see :func:`_colmin`; numpy sums a column pairwise,
    the rows' reduction in turn: the same to a float's rounding)."""
    return np.array([a[:, i].mean() for i in range(a.shape[1])])


def _all_cols(mask: np.ndarray) -> np.ndarray:
    """``mask.all(axis=1)`` of an (N, k) boolean array, column by column (see :func:`_colmin`)."""
    out = mask[:, 0].copy()
    for i in range(1, mask.shape[1]):
        out &= mask[:, i]
    return out


def _pct(x: np.ndarray, q: float) -> float:
    """``np.percentile(x, q)`` of a 1-D array (its 'linear' method, the same value) without its
    generic machinery, which cost more than the partition on these few-thousand-point arrays."""
    n = len(x)
    virtual = (n - 1) * (q / 100.0)
    lo = int(np.floor(virtual))
    hi = min(lo + 1, n - 1)
    part = np.partition(x, (lo, hi)) if hi > lo else np.partition(x, lo)
    a, b = float(part[lo]), float(part[hi])
    t = virtual - lo
    return b - (b - a) * (1.0 - t) if t >= 0.5 else a + (b - a) * t


def _disk_opening(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """``scipy.ndimage.binary_opening(mask, structure=_disk(radius_cells))``, the same cells, by
    distance transforms (the opening's two passes with a 13 x 13 disk cost ~2 ms): a cell
    survives the erosion when no cell outside the mask lies within the disk (outside the map
    counts as outside), and the dilation holds every cell within the disk of one that survived."""
    pad = int(np.ceil(radius_cells)) + 1
    r2 = radius_cells * radius_cells
    inside = np.pad(mask, pad)
    eroded = scipy.ndimage.distance_transform_edt(inside) ** 2 > r2
    if not eroded.any():
        return np.zeros_like(mask)
    opened = scipy.ndimage.distance_transform_edt(~eroded) ** 2 <= r2
    return opened[pad:-pad, pad:-pad]


def _disk(radius_cells: float) -> np.ndarray:
    r = int(np.floor(radius_cells))
    u, v = np.mgrid[-r:r + 1, -r:r + 1]
    return (u * u + v * v) <= radius_cells * radius_cells


def wide_tops(pts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Boxes lying on the table whose level top is wider than any knife's (a cutting board):
    each as (world-from-rect 3x3 in the plane, extents, top height).

    A height map (the mean height per BOARD_CELL cell) is level where it differs from each
    4-neighbour by less than LEVEL_STEP; the level cells that hold a disk WIDE_TOP across
    (a morphological opening) are a wide top. A knife's top is at most T (3 cm) wide; the
    foam's top is 8 cm wide but split by the blade standing in it into two halves of 4 cm."""
    if len(pts) < MIN_POINTS:
        return []
    lo = _colmin(pts[:, :2])
    cells = np.floor((pts[:, :2] - lo) / BOARD_CELL).astype(np.int64)
    shape = tuple(_colmax(cells) + 1)
    flat = np.ravel_multi_index((cells[:, 0], cells[:, 1]), shape)
    count = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
    total = np.bincount(flat, weights=pts[:, 2], minlength=shape[0] * shape[1]).reshape(shape)
    have = count > 0
    top = np.where(have, total / np.maximum(count, 1), 0.0)  # the mean height per cell (the max is the noise's)
    level = have & (top > MIN_BOARD_TOP)
    pad_top, pad_have = np.pad(top, 1), np.pad(have, 1)
    for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        other = pad_top[1 + du:1 + du + shape[0], 1 + dv:1 + dv + shape[1]]
        other_have = pad_have[1 + du:1 + du + shape[0], 1 + dv:1 + dv + shape[1]]
        level &= ~other_have | (np.abs(other - top) < LEVEL_STEP)
    level = scipy.ndimage.binary_closing(level)  # single cells lost to the noise
    wide = _disk_opening(level, 0.5 * WIDE_TOP / BOARD_CELL)
    labels, n = scipy.ndimage.label(wide)
    out = []
    for label in range(1, n + 1):
        ij = np.argwhere(labels == label)
        if len(ij) * BOARD_CELL ** 2 < WIDE_TOP ** 2:
            continue
        xy = lo + (ij + 0.5) * BOARD_CELL
        to_rect, extents = _oriented_bounds(xy, ij)
        out.append((np.linalg.inv(to_rect), np.asarray(extents) + BOARD_CELL,
                    float(np.median(top[ij[:, 0], ij[:, 1]]))))
    return out


def without_wide_tops(pts: np.ndarray) -> tuple[np.ndarray, int]:
    """(N,) True for the points outside every :func:`wide_tops` box (its rectangle grown by
    BOARD_GROW, up to its top + BOARD_GROW), and how many boxes there were."""
    boxes = wide_tops(pts)
    keep = np.ones(len(pts), dtype=bool)
    for rect, extents, top in boxes:
        local = (pts[:, :2] - rect[:2, 2]) @ rect[:2, :2]
        # The level cells stop a cell or two short of the top's edges (a cell over an edge
        # holds wall points too): the top's extent is that of its points at its level.
        near = _all_cols(np.abs(local) <= 0.5 * extents + BOARD_SEARCH) & (np.abs(pts[:, 2] - top) < LEVEL_STEP)
        if near.sum() >= MIN_POINTS:
            lo_r, hi_r = np.percentile(local[near], 0.5, axis=0), np.percentile(local[near], 99.5, axis=0)
        else:
            lo_r, hi_r = -0.5 * extents, 0.5 * extents
        inside = _all_cols((local >= lo_r - BOARD_GROW) & (local <= hi_r + BOARD_GROW)) \
            & (pts[:, 2] < top + BOARD_GROW)
        # The top's rim, noisier than its middle, farther out: at its own level only (the
        # foam's top is 2 cm lower, the knife 5 cm away across the board's long sides).
        rim = _all_cols((local >= lo_r - BOARD_RIM) & (local <= hi_r + BOARD_RIM)) \
            & (np.abs(pts[:, 2] - top) < BOARD_RIM_DEPTH)
        keep &= ~(inside | rim)
    return keep, len(boxes)


def _clusters(pts: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected clusters: points in 26-neighbouring CLUSTER_CELL voxels are one object."""
    cells = np.floor((pts - _colmin(pts)) / CLUSTER_CELL).astype(np.int64)
    grid = np.zeros(_colmax(cells) + 1, dtype=bool)
    grid[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    labels, n = scipy.ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    return n, labels[cells[:, 0], cells[:, 1], cells[:, 2]] - 1


def _pieces_on_its_line(pts: np.ndarray, labels: np.ndarray, best: int,
                        narrow: dict[int, tuple[np.ndarray, np.ndarray, float]]) -> list[int]:
    """The narrow-topped clusters that continue the object ``best`` along its top's line: a
    handle cut off from the blade by a gap in its points wider than the clustering links (the
    depth dropped at the bolster's edges). A piece is joined when its top stands within
    PIECE_LEVEL of the object's, its top band runs within PIECE_TURN of the object's line, its
    points lie within PIECE_ACROSS of that line, and its nearest point lies past the object's
    end by at most PIECE_GAP (a board's remnant or another knife lies beside it, not on it)."""
    centre, axis, top = narrow[best]
    normal = np.array([-axis[1], axis[0]])
    along = (pts[labels == best, :2] - centre) @ axis
    lo, hi = float(along.min()), float(along.max())
    joined = []
    for label, (_, a, t) in narrow.items():
        if label == best or abs(t - top) > PIECE_LEVEL or abs(float(a @ axis)) < np.cos(np.radians(PIECE_TURN)):
            continue
        xy = pts[labels == label, :2] - centre
        if np.abs(xy @ normal).max() > PIECE_ACROSS:
            continue
        s = xy @ axis
        if max(float(s.min()) - hi, lo - float(s.max())) <= PIECE_GAP:  # past an end, or beside the object on its line
            joined.append(label)
    return joined


def _foam_top(z: np.ndarray) -> float:
    """The lowest dense level of the object: the foam block's top face."""
    bins = np.arange(0.0, z.max() + LEVEL_BIN, LEVEL_BIN)
    counts, edges = np.histogram(z, bins)
    counts = scipy.ndimage.gaussian_filter1d(counts.astype(float), 1.0)
    dense = np.flatnonzero(counts >= 0.35 * counts.max())
    peak = dense[0]
    while peak + 1 < len(counts) and counts[peak + 1] > counts[peak]:
        peak += 1
    level = 0.5 * (edges[peak] + edges[peak + 1])
    near = z[np.abs(z - level) < 2 * LEVEL_BIN]
    return float(np.median(near)) if len(near) else float(level)


def _foam_footprint(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The foam top's rectangle: (world-from-rect 3x3 in the plane, extents), or None."""
    lo = _colmin(xy) - 3 * FOAM_CELL
    cells = np.floor((xy - lo) / FOAM_CELL).astype(int)
    grid = np.zeros(_colmax(cells) + 4, dtype=bool)
    grid[cells[:, 0], cells[:, 1]] = True
    grid = scipy.ndimage.binary_closing(grid, iterations=1)
    opened = scipy.ndimage.binary_opening(grid, iterations=FOAM_OPENING)
    labels, n = scipy.ndimage.label(opened)
    if n == 0:
        return None
    sizes = scipy.ndimage.sum(opened, labels, range(1, n + 1))
    keep = labels == 1 + int(np.argmax(sizes))
    kept = keep[cells[:, 0], cells[:, 1]]
    if kept.sum() < 10:
        return None
    to_rect, extents = _oriented_bounds(xy[kept], cells[kept])
    return np.linalg.inv(to_rect), extents


def _in_foam(points: np.ndarray, sigma: np.ndarray, rect: np.ndarray, extents: np.ndarray, foam_z: float) -> np.ndarray:
    """(N,) True for the points over the foam's top (its rectangle ``rect``, ``extents``, grown
    by 4 mm) and below its top + FOAM_MARGIN (+ 2 sigma): the foam, or the blade in its slot."""
    local = (points[:, :2] - rect[:2, 2]) @ rect[:2, :2]
    return _all_cols(np.abs(local) <= 0.5 * extents + 0.004) & (points[:, 2] < foam_z + FOAM_MARGIN + 2.0 * sigma)


def _oriented_bounds(xy: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's ``oriented_bounds_2D(xy)`` (the exact minimum-area rectangle) from the points
    that can lie on its convex hull: a point whose grid cell (``cells``, integer (N, 2)) has
    all 8 neighbours occupied never does (in any direction some neighbour's points lie
    strictly farther), so only the points of the region's border cells are handed to qhull,
    whose cost grows with the points (~1 ms for 2000). The same hull, the same rectangle."""
    cells = cells - _colmin(cells) + 1
    occupied = np.zeros(tuple(_colmax(cells) + 2), dtype=bool)
    occupied[cells[:, 0], cells[:, 1]] = True
    interior = scipy.ndimage.binary_erosion(occupied, structure=_SQUARE)
    border = ~interior[cells[:, 0], cells[:, 1]]
    return trimesh.bounds.oriented_bounds_2D(xy[border])


_SQUARE = np.ones((3, 3), dtype=bool)


def _width_from_height(height: float) -> float:
    """W whose spine stands ``height`` above the foam top: W - slot_depth(W) = height."""
    f = lambda w: w - slot_depth(SimpleNamespace(width_cm=100.0 * w)) - height  # noqa: E731
    return float(scipy.optimize.brentq(f, 0.0, 1.0))


def _mode(z: np.ndarray, bin_m: float = 0.001) -> float:
    bins = np.arange(z.min() - 2 * bin_m, z.max() + 3 * bin_m, bin_m)
    counts, edges = np.histogram(z, bins)
    counts = scipy.ndimage.gaussian_filter1d(counts.astype(float), 1.5)
    i = int(np.argmax(counts))
    return float(0.5 * (edges[i] + edges[i + 1]))


def _outer_mode(v: np.ndarray, bin_m: float = 0.0005) -> float:
    """The outermost dense level of distances from the plane: a flat face's distance (its
    points spread about it by the depth noise), a rounded side's widest point (where the
    distances of its surface points pile up). The highest peak among the outer half."""
    bins = np.arange(0.0, v.max() + 3 * bin_m, bin_m)
    counts, edges = np.histogram(v, bins)
    counts = scipy.ndimage.gaussian_filter1d(counts.astype(float), 2.0)
    far = edges[:-1] >= 0.5 * _pct(v, 90)
    i = int(np.flatnonzero(far)[np.argmax(counts[far])])
    return float(0.5 * (edges[i] + edges[i + 1]))


def _dropped_width(frames: list[Frame], point: np.ndarray, outward: np.ndarray | None = None,
                   pixels: float | None = None) -> float:
    """[m] the outline the sensor drops at a world point: ``pixels`` (default 1 +
    edge_drop_extra) at its depth in the nearest camera; nothing if ``outward`` (the end's
    direction in the table plane) faces a camera within 60 degrees (it sees the end's face)."""
    widths = []
    for frame in frames:
        s = frame.mount.sensor
        if outward is not None:
            to_cam = frame.mount.world_from_camera[:2, 3] - point[:2]
            if outward @ to_cam > END_FACING * np.linalg.norm(to_cam):
                return 0.0
        _, z = frame.mount.project(point[None])
        widths.append((1.0 + s.edge_drop_extra if pixels is None else pixels) * float(z[0]) / s.focal_px)
    return min(widths)


def _thickness(side: np.ndarray, top: np.ndarray, frames: list[Frame], at: np.ndarray,
               diag: dict[str, Any], plane: float | None = None, two_sides: bool = True) -> float:
    """T from the handle's points across the axis: ``side`` (below the top band: its side faces)
    and ``top`` (its top face). Both sides seen (``two_sides``: cameras on both sides of the
    knife saw them): the distance between the two faces (their medians). One side seen: from
    that face to the top face's far rim, which the sensor drops by (1 + edge_drop_extra) pixels
    (put back)."""
    pos, neg = side[side > 0], side[side < 0]
    if two_sides and min(len(pos), len(neg)) >= MIN_FACE_POINTS and np.median(pos) - np.median(neg) > 0.004:
        diag["thickness_from"] = "two faces"
        return _outer_mode(pos) + _outer_mode(-neg)
    if len(top) < 10:
        return float(_pct(side, 99) - _pct(side, 1)) if len(side) >= 10 else 0.0
    if len(pos) >= len(neg):  # the +side face is seen: the far rim is the top's most negative
        face = _outer_mode(pos) if len(pos) >= MIN_FACE_POINTS else _pct(top, 99)
        rim = _pct(top, 1)
    else:
        face = -_outer_mode(-neg) if len(neg) >= MIN_FACE_POINTS else _pct(top, 1)
        rim = _pct(top, 99)
    seen = pos if len(pos) >= len(neg) else -neg
    spread = float(_pct(seen, 75) - _pct(seen, 25)) if len(seen) >= MIN_FACE_POINTS else 0.0
    # How much of the way from the seen side to the far rim the top band spans: all of it on a
    # flat top (its near rim is the side face), less where a rounded side bulges out past it.
    share = float(_pct(top, 99) - _pct(top, 1)) / max(abs(face - rim), 1e-6)
    diag.update(face_spread=spread, top_share=share)
    from_top = abs(face - rim) + _dropped_width(frames, at)
    mirrored = 2.0 * abs(face - plane) if plane is not None else 0.0
    if spread > ROUNDED_SPREAD and share < ROUNDED_SHARE and from_top < mirrored < MAX_MIRRORED * from_top:
        # A rounded side (an oval or round section: its points spread across the axis, a flat
        # face's do not, and it bulges past the top band): the top's far rim lies inside the
        # handle's widest point; the seen side's widest point mirrored in the plane instead.
        diag["thickness_from"] = "one face and the plane"
        return mirrored
    diag["thickness_from"] = "one face and the top"
    return from_top


def _other_side_view(look: Look, seen_from: set[int], origin: np.ndarray, axis: np.ndarray, normal: np.ndarray,
                     handle_centre: np.ndarray, along: tuple[float, float], z: tuple[float, float],
                     diag: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """The points (and their depth RMS) an on-demand camera on the handle's unseen side sees of
    the handle's box (``along`` the axis from ``origin``, HANDLE_REACH across it, ``z`` high):
    of the cameras on that side whose line to the handle clears the robot's boxes, the one
    nearest the side's normal (within MAX_SIDE_ANGLE); None if there is none or it sees nothing."""
    best, best_angle = None, MAX_SIDE_ANGLE
    for mount in ON_DEMAND:
        pos = np.asarray(mount.pos)
        side = int(np.sign((pos[:2] - origin) @ normal))
        if side in seen_from or side == 0:
            continue
        d = pos[:2] - handle_centre[:2]
        angle = float(np.degrees(np.arccos(min(1.0, abs(d @ normal) / np.linalg.norm(d)))))
        if angle < best_angle and clear_of_robot(pos, handle_centre):
            best, best_angle = mount, angle
    if best is None:
        diag["other_side"] = "none on that side in sight"
        return None
    corners = np.array([[*(origin + a * axis + c * normal), h] for a in along for c in (-HANDLE_REACH, HANDLE_REACH)
                        for h in z])
    frame = look(best, corners)
    diag["other_side"] = best.name
    if frame is None or frame.depth.size == 0:
        return None
    pts, sigma, _ = scene_points([frame])
    return pts, sigma


def estimate(frames: list[Frame], look: Look | None = None) -> Perceived | PerceptionFailure:
    """The knife in ``frames`` (see the module's steps), or why none could be made out.
    ``look``: asked for an on-demand camera's view of the handle when the cameras of ``frames``
    saw it from one side only (its points then give T from both sides). An on-demand camera's
    frame with depth in ``frames`` (what :func:`kbgrasp.perception.perceive_frames` returns) is
    that view, taken instead of asking; the others come only from the standing cameras."""
    given = {f.mount.name: f for f in frames if f.mount.on_demand and f.depth.size}
    frames = [f for f in frames if not f.mount.on_demand]
    if given:
        look = lambda mount, corners: given.get(mount.name)  # noqa: E731 - the view already taken
    pts, sigma, cam = scene_points(frames)
    diag: dict[str, Any] = {"points_above_table": int(len(pts))}
    if len(pts) < MIN_POINTS:
        return PerceptionFailure(f"no object on the table in view ({len(pts)} points above it)", diag)
    keep, boards = without_wide_tops(pts)
    pts, sigma, cam = pts[keep], sigma[keep], cam[keep]
    diag["wide_tops_removed"] = boards
    if len(pts) < MIN_POINTS:
        return PerceptionFailure(f"no object on the table in view but a wide box ({len(pts)} points beside it)", diag)
    n, labels = _clusters(pts)
    best, best_top, highest = -1, -np.inf, 0.0
    sizes = np.bincount(labels, minlength=n)
    narrow: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}  # label: (top band's centre, its axis, its top)
    for label in np.flatnonzero(sizes >= MIN_POINTS):  # the noise's many small clusters never scanned
        member = labels == label
        z = pts[member, 2]
        top = _pct(z, 98)
        highest = max(highest, top)
        # A knife's top (its spine and its handle's top) is at most T wide; a board's or a
        # box's top is wider: the minor extent of the top band tells them apart.
        band = pts[member][z > top - 0.005, :2]
        if len(band) < 3 or top < MIN_TOP_Z:
            continue
        centre = _colmean(band)
        centred = band - centre
        major, minor = np.linalg.svd(centred, full_matrices=False)[2]
        across = centred @ minor
        if float(_pct(across, 99) - _pct(across, 1)) > MAX_TOP_WIDTH:
            continue
        narrow[int(label)] = (centre, major, top)
        if member.sum() > best_top:  # the largest such object (the knife and its foam)
            best, best_top = label, member.sum()
    if best < 0:
        return PerceptionFailure("no knife standing on the table in view "
                                 f"({n} objects, highest {highest * 1000:.0f} mm, none with a top narrow enough)",
                                 diag)
    member = labels == best
    joined = _pieces_on_its_line(pts, labels, best, narrow)
    if joined:
        member |= np.isin(labels, joined)
        diag["pieces_joined"] = len(joined)
    obj, obj_sigma, obj_cam = pts[member], sigma[member], cam[member]
    diag["object_points"] = int(len(obj))

    foam_z = _foam_top(obj[:, 2])
    diag["foam_top"] = foam_z
    level = np.abs(obj[:, 2] - foam_z) < np.maximum(0.004, 2.0 * obj_sigma)
    footprint = _foam_footprint(obj[level, :2]) if level.sum() >= 10 else None
    if footprint is None:
        return PerceptionFailure("no foam block under the object (no level top face found)", diag)
    rect, extents = footprint
    knife_mask = ~_in_foam(obj, obj_sigma, rect, extents, foam_z)
    knife, knife_cam = obj[knife_mask], obj_cam[knife_mask]
    diag["foam_extents"] = tuple(float(e) for e in extents)
    diag["knife_points"] = int(len(knife))
    if len(knife) < MIN_POINTS:
        return PerceptionFailure(f"only the foam block is in view ({len(knife)} points above it)", diag)

    # Axis: the top band (spine + handle top) and everything else by a first principal axis.
    z_top = _mode(knife[:, 2][knife[:, 2] > _pct(knife[:, 2], 80)])
    band = knife[:, 2] > z_top - TOP_BAND
    xy = knife[:, :2]
    centre0 = _colmean(xy[band])
    _, _, vt = np.linalg.svd(xy - _colmean(xy), full_matrices=False)
    axis = vt[0]
    normal = np.array([-axis[1], axis[0]])
    along = (xy - centre0) @ axis
    across = (xy - centre0) @ normal
    # Refit the line on the top band (the top is symmetric about the blade plane).
    top_xy = xy[band]
    _, _, vt = np.linalg.svd(top_xy - _colmean(top_xy), full_matrices=False)
    axis = vt[0] if vt[0] @ axis >= 0 else -vt[0]
    normal = np.array([-axis[1], axis[0]])
    origin = _colmean(top_xy)
    along = (xy - origin) @ axis
    across = (xy - origin) @ normal
    lo_end, hi_end = float(along.min()), float(along.max())
    length = hi_end - lo_end

    # Handle end: the end zone whose own top band (within TOP_BAND of that zone's top) is wider
    # across the axis x fuller: a handle's top is T wide, a blade's spine 2-4 mm (each zone's
    # own top, as a cleaver's handle sits below its spine).
    zone = END_FRACTION * length
    score = []
    for in_zone in (along < lo_end + zone, along > hi_end - zone):
        z = knife[in_zone, 2]
        if len(z) <= 10:
            score.append(0.0)
            continue
        own = z > _pct(z, 98) - TOP_BAND
        a = across[in_zone][own]
        score.append(float(np.std(a)) * len(a) if len(a) > 2 else 0.0)
    handle_low = score[0] >= score[1]
    diag["handle_scores"] = tuple(score)
    # The axis refined on the blade's faces: each camera's points of the blade (below the top
    # band, away from both ends) lie on one flat face, a long straight line in the table plane
    # (the top band's line tilts where a tall blade's face and a handle's top mix in it).
    from_butt0 = (along - lo_end) if handle_low else (hi_end - along)
    blade0 = (from_butt0 > BLADE_ZONE[0] * length) & (from_butt0 < BLADE_ZONE[1] * length) & ~band
    directions, weights = [], []
    for k in range(len(frames)):
        sel = blade0 & (knife_cam == k)
        if sel.sum() >= 4 * MIN_FACE_POINTS:
            face_xy = xy[sel]
            _, sv, vt = np.linalg.svd(face_xy - _colmean(face_xy), full_matrices=False)
            if sv[0] > 5.0 * sv[1]:  # a long thin line of points, not a face seen end-on
                directions.append(vt[0] if vt[0] @ axis >= 0 else -vt[0])
                weights.append(float(sel.sum()))
    refined = np.average(directions, axis=0, weights=weights) if directions else axis
    refined = refined / np.linalg.norm(refined)
    if directions and refined @ axis < np.cos(np.radians(MAX_REFINE_DEG)):
        directions = []  # a face seen too obliquely to be straight; the top band's line stays
    if directions:
        axis = refined
        normal = np.array([-axis[1], axis[0]])
        along = (xy - origin) @ axis
        across = (xy - origin) @ normal
        lo_end, hi_end = float(along.min()), float(along.max())
        length = hi_end - lo_end
    diag["axis_from"] = "blade faces" if directions else "top band"
    tip_dir = axis if handle_low else -axis
    # The ends' outline, which the sensor drops (1 pixel at a depth edge and the next with
    # probability edge_drop_extra), put back at each end's range: at the handle's end unless a
    # camera looks at its end face (seen whole, only its rim is lost); at the tip TIP_DROPPED_PX,
    # its last millimetres being lower than a few pixels.
    butt_i, tip_i = (int(np.argmin(along)), int(np.argmax(along)))
    if not handle_low:
        butt_i, tip_i = tip_i, butt_i
    butt_out = _dropped_width(frames, knife[butt_i], outward=-tip_dir)
    # The tip: a point (its last millimetres lower than a few pixels: TIP_DROPPED_PX) or a
    # front face (a cleaver's square nose, a blunt bread knife: dropped like the butt's outline).
    t = along * (1.0 if handle_low else -1.0)  # from the butt's side toward the tip
    t_tip = float(t.max())
    near_tip = knife[t > t_tip - TIP_ZONE, 2]
    front = float(_pct(near_tip, 98) - _pct(near_tip, 2)) if len(near_tip) >= 5 else 0.0
    near_end = t[t > t_tip - BUTT_ZONE]
    if len(near_tip) < 5 and len(near_end) >= TIP_OUTLIERS:
        # The farthest point stands alone: a few noisy points of a face seen end-on stick out
        # past it (a cleaver's nose taken for a point came out a centimetre long). The test
        # again behind the TIP_OUTLIERS-th farthest point, for a face twice as tall (a pointed
        # tip's last centimetre spans up to 21 mm there; a cleaver's nose 50 mm or more).
        t_ref = float(np.partition(near_end, len(near_end) - TIP_OUTLIERS)[len(near_end) - TIP_OUTLIERS])
        behind = knife[t > t_ref - TIP_ZONE, 2]
        span = float(_pct(behind, 98) - _pct(behind, 2))
        front = span if span > OUTLIER_FRONT_FACE else 0.0
    diag.update(tip_front_m=front, tip_zone_points=int(len(near_tip)))
    if front > FRONT_FACE:
        # A face, placed as the butt's is: a high percentile of the points near it.
        tip_out = _dropped_width(frames, knife[tip_i], outward=tip_dir)
        t_face = _pct(near_end, 100.0 - BUTT_PERCENTILE)
        if handle_low:
            hi_end = t_face
        else:
            lo_end = -t_face
    else:
        tip_out = _dropped_width(frames, knife[tip_i], pixels=TIP_DROPPED_PX)
    diag.update(tip_out_m=tip_out, tip_camera=int(knife_cam[tip_i]))
    # The butt is a face; where a camera looks at it, its noisiest points stick out along the
    # axis: its end is a low percentile of the points near it, not their extreme.
    if handle_low:
        near_butt = along[along < lo_end + BUTT_ZONE]
        lo_end = _pct(near_butt, BUTT_PERCENTILE)
    else:
        near_butt = along[along > hi_end - BUTT_ZONE]
        hi_end = _pct(near_butt, 100.0 - BUTT_PERCENTILE)
    lo_end -= butt_out if handle_low else tip_out
    hi_end += tip_out if handle_low else butt_out
    length = hi_end - lo_end
    yaw = float(np.degrees(np.arctan2(tip_dir[1], tip_dir[0]))) % 360.0
    from_butt = (along - lo_end) if handle_low else (hi_end - along)

    # T: the handle's extent across the axis.
    # (Clear of the butt by BUTT_CLEARANCE: its end face, when a camera sees it, lies across the axis.)
    handle_zone = (from_butt > BUTT_CLEARANCE) & (from_butt < HANDLE_FRACTION * length)
    if handle_zone.sum() < 10:
        return PerceptionFailure("the handle is not in view", diag)
    # The knife's plane of symmetry (the blade's), across the axis: each camera sees the blade's
    # face on its side; cameras on both sides: halfway between the faces they see; on one side:
    # that face less half a blade (HALF_BLADE).
    cam_xy = np.array([f.mount.world_from_camera[:2, 3] for f in frames])
    cam_side = np.sign((cam_xy - origin) @ normal)
    blade = (from_butt > BLADE_ZONE[0] * length) & (from_butt < BLADE_ZONE[1] * length) & ~band
    faces: dict[int, list[float]] = {}
    for k in range(len(frames)):
        sel = blade & (knife_cam == k)
        if sel.sum() >= MIN_FACE_POINTS:
            faces.setdefault(int(cam_side[k]), []).append(float(np.median(across[sel])))
    if 1 in faces and -1 in faces:
        plane: float | None = 0.5 * (float(np.mean(faces[1])) + float(np.mean(faces[-1])))
    elif faces:
        side = next(iter(faces))
        plane = float(np.mean(faces[side])) - side * HALF_BLADE
    else:
        plane = None
    diag["plane_offset"] = plane
    # Both sides of the handle are seen only by cameras on both sides of the knife (one camera's
    # view of a rounded handle spans its near side and, past the top, a shoulder of the far one).
    side_cams = np.unique(knife_cam[handle_zone & ~band])
    seen_sides = {int(cam_side[k]) for k in side_cams}
    two_sides = len(seen_sides) == 2
    side_across = across[handle_zone & ~band]
    handle_centre = _colmean(knife[handle_zone])
    extra_points = np.zeros((0, 3))
    if not two_sides and look is not None:
        # The far side from an on-demand camera on it (drawn over the handle only).
        zone_start = lo_end if handle_low else hi_end - HANDLE_FRACTION * length
        zone_end = lo_end + HANDLE_FRACTION * length if handle_low else hi_end
        seen_from = seen_sides or {int(cam_side[k]) for k in np.unique(knife_cam[handle_zone])}
        extra = _other_side_view(look, seen_from, origin, axis, normal, handle_centre,
                                 (zone_start - HANDLE_LOOK_MARGIN, zone_end + HANDLE_LOOK_MARGIN),
                                 (foam_z, z_top + HANDLE_LOOK_MARGIN), diag)
        if extra is not None:
            p3, s3 = extra
            foam3 = _in_foam(p3, s3, rect, extents, foam_z)
            along3 = (p3[:, :2] - origin) @ axis
            across3 = (p3[:, :2] - origin) @ normal
            from_butt3 = (along3 - lo_end) if handle_low else (hi_end - along3)
            keep3 = (~foam3 & (from_butt3 > BUTT_CLEARANCE) & (from_butt3 < HANDLE_FRACTION * length)
                     & (np.abs(across3) < HANDLE_REACH) & (p3[:, 2] < z_top + HANDLE_LOOK_MARGIN))
            side3 = keep3 & (p3[:, 2] <= z_top - TOP_BAND)
            diag["other_side_points"] = int(side3.sum())
            if side3.sum() >= MIN_FACE_POINTS:
                side_across = np.concatenate([side_across, across3[side3]])
                extra_points = p3[keep3]
                two_sides = True
    thickness = _thickness(side_across, across[handle_zone & band], frames,
                           handle_centre, diag, plane, two_sides)

    # W: the knife's top above the foam (+ the slot's depth). The top is the handle's top
    # face (dense, seen from above: z_top) unless the spine stands higher (a cleaver's or a
    # chef's handle sits below its spine): the upper envelope of the blade along the axis.
    bins = np.floor(from_butt / ENVELOPE_BIN).astype(np.int64)
    ok = (bins >= 0) & (from_butt < length)
    order = np.argsort(bins[ok], kind="stable")
    env = []
    if ok.any():
        b_sorted, z_sorted = bins[ok][order], knife[ok, 2][order]
        starts = np.flatnonzero(np.r_[True, np.diff(b_sorted) > 0])
        counts = np.diff(np.r_[starts, len(b_sorted)])
        maxima = np.maximum.reduceat(z_sorted, starts)
        env = maxima[counts >= 3]
    spine = _pct(env, ENVELOPE_PERCENTILE) + SPINE_OFFSET if len(env) else z_top
    top = spine if spine > z_top + SPINE_ABOVE else z_top
    diag.update(spine_z=spine, top_from="spine" if top == spine else "handle top")
    width = _width_from_height(top - foam_z)
    centre_xy = origin + 0.5 * (lo_end + hi_end) * axis
    centre = (float(centre_xy[0]), float(centre_xy[1]), float(top - 0.5 * width))
    diag.update(z_top=z_top, length_raw=length, thickness_raw=thickness)

    length_cm = float(np.clip(100 * length, MIN_LENGTH_CM, MAX_LENGTH_CM))
    width_cm = float(np.clip(100 * width, 1.0, length_cm))
    thickness_cm = float(np.clip(100 * thickness, 0.5, width_cm))
    try:
        dims = KnifeDims(length_cm, width_cm, thickness_cm)
    except ValueError as exc:
        return PerceptionFailure(f"the object is no knife: {exc}", diag)
    heel_x = (HANDLE_LENGTH_FRACTION + BOLSTER_LENGTH_FRACTION - 0.5) * dims.length_cm / 100.0  # the paper shape's heel
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    x = centre[0] + c * heel_x
    y = centre[1] + s * heel_x
    points = np.concatenate([knife, extra_points]) if len(extra_points) else knife
    return Perceived(dims, centre, yaw, float(x), float(y), points, diag)
