"""Build a family's knife from its bounding box and its drawn proportions (:class:`KnifeShape`).

The parts and their materials are those of :mod:`kbgrasp.knife.geometry` (steel blade and
bolster, polymer handle, mass properties from the exact part meshes, one watertight visual
mesh); what a shape changes is where they are and what they look like:

* the blade's outline follows :class:`kbgrasp.knife.shape.BladeOutline` (a straight edge
  from the heel, then the edge rising and the spine dropping to the tip), optionally with a
  scalloped (serrated-looking) straight edge whose points lie on the edge line;
* the handle is a prism of its cross-section (flat-sided: a rectangle with rounded corners;
  oval: an ellipse T wide; round: a circle of diameter T) with a rounded butt;
* the bolster is a collar as tall as the handle, or absent (the handle meets the blade).

Collision is axis-aligned boxes as for "paper": one box over the straight edge (it sits in
the foam slot), strips over the rest of the blade whose bottoms and tops follow edge and
spine within :data:`~kbgrasp.knife.geometry.EDGE_TOLERANCE_M`, one bolster box, and the
handle as one box (flat-sided) or, for an oval or round section, a stack of centred boxes
with the ellipse's area, as many as keep both outlines within :data:`SECTION_TOLERANCE_M`
of each other.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
import shapely.geometry
import trimesh

from kbgrasp.knife.dims import KnifeDims
from kbgrasp.knife.geometry import (
    EDGE_TOLERANCE_M,
    HANDLE_BUTT_RADIUS_FRACTION,
    PARTS,
    STEEL_DENSITY,
    BOLSTER_THICKNESS_FRACTION,
    CollisionBox,
    KnifeGeometry,
    com_and_inertia,
    _box,
    _slab,
)
from kbgrasp.knife.shape import BladeOutline, KnifeShape

EDGE_SAMPLES = 64  # polygon points on the rising edge
SPINE_SAMPLES = 48  # polygon points on the dropping spine
STRIP_SAMPLES = 4001  # samples of the outline when cutting it into collision strips
MIN_STRIP_HEIGHT_M = 0.5e-3  # a strip thinner than this covers the blade's full height there
SECTION_SAMPLES = 64  # polygon points on an oval or round section (a multiple of 4: the extremes are vertices)
SECTION_TOLERANCE_M = 1.5e-3  # max gap between an oval/round section and its collision boxes
MAX_SECTION_BOXES = 12
FLAT_CORNER_FRACTION = 0.15  # of T: corner radius of a flat-sided section (visual only)
SERRATION_MARGIN_M = 0.005  # plain edge kept at each end of a serrated straight edge
SERRATION_POINTS = 6  # polygon points per scallop


def layout(dims: KnifeDims, shape: KnifeShape) -> tuple[BladeOutline, tuple[float, float], tuple[float, float]]:
    """The blade outline, the handle's x range and its z range [m] for ``shape`` in ``dims``'s box."""
    length, width, thickness = dims.as_m
    butt, tip = -length / 2, length / 2
    handle_end = butt + shape.handle_fraction * length
    heel = handle_end + shape.bolster_fraction * length
    outline = BladeOutline.of(shape, heel, tip, width)
    handle_height = min(width, thickness if shape.section == "round" else max(thickness, shape.handle_height_m))
    handle_top = outline.spine_z - shape.handle_drop * (width - handle_height)
    return outline, (butt, handle_end), (handle_top - handle_height, handle_top)


def balance_ahead_of_heel(dims: KnifeDims, shape: KnifeShape) -> float:
    """[m] how far the centre of mass lies ahead of the heel, from the part outlines (no mesh).

    Exact for blade and bolster; the handle is taken as the full prism of its section, so
    its rounded butt (which only removes material at the back) makes the true balance point
    lie at or ahead of this one.
    """
    outline, (butt, handle_end), (z0, z1) = layout(dims, shape)
    thickness = dims.as_m[2]
    blade_area, blade_x = _area_centroid_x(blade_points(outline, shape))
    masses_x = [
        (STEEL_DENSITY * blade_area * shape.blade_thickness_m, blade_x),
        (shape.handle_density * section_area(shape.section, thickness / 2, (z1 - z0) / 2) * (handle_end - butt),
         (butt + handle_end) / 2),
    ]
    if shape.bolster != "none":
        masses_x.append((STEEL_DENSITY * BOLSTER_THICKNESS_FRACTION * thickness * (outline.heel - handle_end)
                         * (z1 - z0), (handle_end + outline.heel) / 2))
    mass = sum(m for m, _ in masses_x)
    return sum(m * x for m, x in masses_x) / mass - outline.heel


def build_shaped(dims: KnifeDims, shape: KnifeShape, family: str, shape_seed: int) -> KnifeGeometry:
    """The knife of ``dims`` with proportions ``shape`` (drawn by ``family`` from ``shape_seed``)."""
    thickness = dims.as_m[2]
    outline, (butt, handle_end), handle_z = layout(dims, shape)
    heel, tip = outline.heel, outline.tip
    has_bolster = shape.bolster != "none"
    bolster_thickness = BOLSTER_THICKNESS_FRACTION * thickness if has_bolster else 0.0

    parts = {
        "blade": _slab(blade_polygon(outline, shape), shape.blade_thickness_m),
        "handle": handle_mesh(shape.section, (butt, handle_end), handle_z, thickness),
    }
    if has_bolster:
        parts["bolster"] = _slab(shapely.geometry.box(handle_end, handle_z[0], heel, handle_z[1]), bolster_thickness)
    for name, mesh in parts.items():
        mesh.density = shape.handle_density if name == "handle" else STEEL_DENSITY

    part_mass = {name: float(parts[name].mass) if name in parts else 0.0 for name in PARTS}
    mass = sum(part_mass.values())
    com, inertia = com_and_inertia(parts.values(), mass)

    collision = [*blade_boxes(outline, shape.blade_thickness_m / 2)]
    if has_bolster:
        collision.append(_box("bolster", "bolster", (handle_end, -bolster_thickness / 2, handle_z[0]),
                              (heel, bolster_thickness / 2, handle_z[1])))
    collision.extend(handle_boxes(shape.section, (butt, handle_end), handle_z, thickness))
    return KnifeGeometry(
        dims=dims,
        mesh=trimesh.boolean.union([parts[name] for name in PARTS if name in parts]),
        blade_thickness=shape.blade_thickness_m,
        blade_x=(heel, tip),
        straight_edge_x=(heel, outline.belly),
        spine_z=outline.spine_z,
        edge_z=outline.edge_z,
        handle_x=(butt, handle_end),
        handle_z=handle_z,
        handle_thickness=thickness,
        bolster_x=(handle_end, heel),
        bolster_z=handle_z,
        bolster_thickness=bolster_thickness,
        part_mass=MappingProxyType(part_mass),
        mass=mass,
        com=com,
        inertia=inertia,
        collision=tuple(collision),
        family=family,
        shape_seed=shape_seed,
        shape=shape,
        outline=outline,
    )


def blade_points(outline: BladeOutline, shape: KnifeShape) -> np.ndarray:
    """The blade's side outline in x-z, (n, 2): heel, (serrated) straight edge, rising edge, front, spine."""
    o = outline
    points = [(o.heel, o.spine_z), (o.heel, o.edge_z)]
    if shape.serration_pitch_m > 0:
        points += serration_points(o.heel + SERRATION_MARGIN_M, o.belly - SERRATION_MARGIN_M, o.edge_z,
                                   shape.serration_pitch_m, shape.serration_depth_m)
    xs = np.linspace(o.belly, o.tip, EDGE_SAMPLES)
    points += list(zip(xs.tolist(), o.edge(xs).tolist()))
    if o.spine_tip_z > o.edge_tip_z + 1e-9:
        points.append((o.tip, o.spine_tip_z))
    xs = np.linspace(o.tip, o.drop, SPINE_SAMPLES)[1:]
    points += list(zip(xs.tolist(), o.spine(xs).tolist()))
    return np.array(_dedupe(points))


def blade_polygon(outline: BladeOutline, shape: KnifeShape) -> shapely.geometry.Polygon:
    """:func:`blade_points` as a polygon (checked simple)."""
    polygon = shapely.geometry.Polygon(blade_points(outline, shape))
    if not polygon.is_valid:
        raise AssertionError(f"blade outline is not a simple polygon: {shape}")
    return polygon


def _area_centroid_x(points: np.ndarray) -> tuple[float, float]:
    """Area and centroid x of a simple polygon (shoelace)."""
    x, z = points[:, 0], points[:, 1]
    x1, z1 = np.roll(x, -1), np.roll(z, -1)
    cross = x * z1 - x1 * z
    area = cross.sum() / 2
    return abs(float(area)), float(((x + x1) * cross).sum() / (6 * area))


def section_area(section: str, half_y: float, half_z: float) -> float:
    """Area of :func:`section_polygon` (the rounded corners' arcs as drawn, 4 segments each)."""
    return float(section_polygon(section, half_y, half_z).area)


def serration_points(x0: float, x1: float, edge_z: float, pitch: float, depth: float) -> list[tuple[float, float]]:
    """Scallops between x0 and x1: points on the edge line, gullets ``depth`` above it."""
    count = int((x1 - x0) // pitch)
    points: list[tuple[float, float]] = []
    t = np.linspace(0.0, 1.0, SERRATION_POINTS + 1)[:-1]
    for i in range(count):
        start = x0 + i * pitch
        points += [(start + pitch * ti, edge_z + depth * math.sin(math.pi * ti)) for ti in t]
    if count:
        points.append((x0 + count * pitch, edge_z))
    return points


def _dedupe(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out = [points[0]]
    for p in points[1:]:
        if abs(p[0] - out[-1][0]) > 1e-9 or abs(p[1] - out[-1][1]) > 1e-9:
            out.append(p)
    if abs(out[0][0] - out[-1][0]) <= 1e-9 and abs(out[0][1] - out[-1][1]) <= 1e-9:
        out.pop()
    return out


def blade_boxes(outline: BladeOutline, half_t: float) -> list[CollisionBox]:
    """One box over the straight edge, then strips whose bottoms and tops follow edge and spine."""
    o = outline
    boxes = [_box("blade_0", "blade", (o.heel, -half_t, o.edge_z), (o.belly, half_t, o.spine_z))]
    xs = np.linspace(o.belly, o.tip, STRIP_SAMPLES)
    edge, spine = o.edge(xs), o.spine(xs)
    band = 2 * EDGE_TOLERANCE_M
    i = 0
    while i < len(xs) - 1:
        j = i + 1
        while j + 1 < len(xs) and edge[j + 1] - edge[i] <= band and spine[i] - spine[j + 1] <= band:
            j += 1
        # Edge rises and spine falls monotonically, so their ranges over the strip are their end values.
        bottom, top = (edge[i] + edge[j]) / 2, (spine[i] + spine[j]) / 2
        if top - bottom < MIN_STRIP_HEIGHT_M:
            bottom, top = edge[i], spine[i]
        boxes.append(_box(f"blade_{len(boxes)}", "blade", (xs[i], -half_t, bottom), (xs[j], half_t, top)))
        i = j
    return boxes


def section_polygon(section: str, half_y: float, half_z: float) -> shapely.geometry.Polygon:
    """The handle's cross-section in (y, z), centred: rounded rectangle or ellipse."""
    if section == "flat":
        radius = min(FLAT_CORNER_FRACTION * 2 * half_y, 0.5 * min(half_y, half_z))
        return shapely.geometry.box(-half_y + radius, -half_z + radius, half_y - radius, half_z - radius).buffer(
            radius, quad_segs=4)
    theta = np.linspace(0.0, 2 * np.pi, SECTION_SAMPLES, endpoint=False)
    return shapely.geometry.Polygon(np.column_stack([half_y * np.cos(theta), half_z * np.sin(theta)]))


def section_steps(half_y: float, half_z: float, tolerance: float = SECTION_TOLERANCE_M) -> list[tuple[float, float]]:
    """(half_y, half_z) of centred boxes approximating an ellipse, the fewest within ``tolerance``.

    The corners sit at evenly spaced angles on the ellipse scaled by the factor (at least 1,
    each corner clipped to the section's extents) that gives the boxes' union the ellipse's
    area: the boxes lie as much outside the true section as inside it, and no point of either
    boundary is more than ``tolerance`` from the other.
    """
    theta = np.linspace(0.0, np.pi / 2, 721)
    boundary = np.column_stack([half_y * np.cos(theta), half_z * np.sin(theta)])
    for count in range(1, MAX_SECTION_BOXES + 1):
        corners = (np.arange(count) + 0.5) * (np.pi / 2) / count
        unit = np.column_stack([half_y * np.cos(corners), half_z * np.sin(corners)])

        def steps_at(scale: float) -> np.ndarray:
            return np.minimum(scale * unit, [half_y, half_z])

        low, high = 1.0, 1.5
        for _ in range(60):  # bisection on the union's area (a staircase: sum of its steps)
            mid = 0.5 * (low + high)
            steps = steps_at(mid)
            area = 4 * float(np.sum(steps[:, 0] * np.diff(np.concatenate([[0.0], steps[:, 1]]))))
            low, high = (mid, high) if area < np.pi * half_y * half_z else (low, mid)
        steps = steps_at(low)
        outside = np.maximum(boundary[:, None, :] - steps[None, :, :], 0.0)
        gap = np.linalg.norm(outside, axis=2).min(axis=1).max()  # true boundary outside every box
        proud = np.linalg.norm(steps[:, None, :] - boundary[None, :, :], axis=2).min(axis=1).max()  # box corners
        if max(gap, proud) <= tolerance:
            break
    return [tuple(step) for step in steps.tolist()]


def handle_mesh(section: str, handle_x: tuple[float, float], handle_z: tuple[float, float],
                thickness: float) -> trimesh.Trimesh:
    """The handle: a prism of its section along x, its butt corners rounded in x-z."""
    (x0, x1), (z0, z1) = handle_x, handle_z
    zc = (z0 + z1) / 2
    polygon = section_polygon(section, thickness / 2, (z1 - z0) / 2)
    # extrude_polygon extrudes the XY polygon along +Z; map (u, v, w) -> (x0 + w, u, zc + v).
    to_knife = np.array([[0.0, 0.0, 1.0, x0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, zc], [0.0, 0.0, 0.0, 1.0]])
    prism = trimesh.creation.extrude_polygon(polygon, x1 - x0, transform=to_knife)
    radius = HANDLE_BUTT_RADIUS_FRACTION * (z1 - z0)
    side = (
        shapely.geometry.box(x0 + radius, z0 + radius, x1 + radius, z1 - radius)
        .buffer(radius, quad_segs=8)
        .intersection(shapely.geometry.box(x0, z0, x1, z1))
    )
    return trimesh.boolean.intersection([prism, _slab(side, thickness + 0.002)])


def handle_boxes(section: str, handle_x: tuple[float, float], handle_z: tuple[float, float],
                 thickness: float) -> list[CollisionBox]:
    """One box for a flat-sided handle, a stack of centred boxes on the ellipse otherwise."""
    (x0, x1), (z0, z1) = handle_x, handle_z
    if section == "flat":
        return [_box("handle_0", "handle", (x0, -thickness / 2, z0), (x1, thickness / 2, z1))]
    zc = (z0 + z1) / 2
    steps = section_steps(thickness / 2, (z1 - z0) / 2)
    return [_box(f"handle_{k}", "handle", (x0, -hy, zc - hz), (x1, hy, zc + hz)) for k, (hy, hz) in enumerate(steps)]
