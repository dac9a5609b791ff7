"""Procedural kitchen knife built from its bounding box: visual mesh, mass, collision pieces.

The method knows a knife only by its bounding box (:class:`kbgrasp.knife.dims.KnifeDims`);
this module turns that box into a knife the simulator can hold: a thin steel blade with a
straight spine and an edge that runs straight from the heel and then curves up to the tip,
a small steel bolster, and a handle that is the thickest part. Proportions are module
constants, justified in ``docs/knives.md``.

Knife frame (every number here is in it, in metres; the scene and the grasp code rely on it):

* origin at the centre of the bounding box;
* +x along the length toward the tip (the handle's butt is at x = -L/2, the tip at +L/2);
* +z from the cutting edge toward the spine (up when the knife stands edge-down in foam):
  the straight edge is at z = -W/2, the spine at z = +W/2;
* +y across the thickness, completing a right-handed frame; the bbox is y in [-T/2, T/2].

Collision is convex primitives only (never one non-convex mesh): the blade is a row of thin
axis-aligned boxes whose bottoms follow the edge within :data:`EDGE_TOLERANCE_M`, so the
straight heel part of the edge is one flat box face that sits in a foam slot; the bolster
and the handle are one box each. Mass properties come from the exact part meshes (trimesh),
steel for blade and bolster, polymer for the handle.
"""

from __future__ import annotations

import functools

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import shapely.geometry
import trimesh

from kbgrasp.knife.dims import KnifeDims
from kbgrasp.knife.shape import BladeOutline, KnifeShape

# Materials [kg/m^3]: stainless steel for blade and bolster; the handle is a polymer
# (POM 1410, pakkawood ~1300, hardwood 700-900), taken as 1300.
STEEL_DENSITY = 7850.0
HANDLE_DENSITY = 1300.0

# Proportions (docs/knives.md says why).
BLADE_THICKNESS_M = 0.002  # spine thickness of a chef's knife; KnifeDims needs T >= 5 mm
HANDLE_LENGTH_FRACTION = 0.36  # of L, butt to bolster
BOLSTER_LENGTH_FRACTION = 0.03  # of L
STRAIGHT_EDGE_FRACTION = 0.5  # of the blade length, from the heel
EDGE_CURVE_EXPONENT = 2.0  # edge height rises as u**2 from the belly start (u=0) to the tip (u=1)
HANDLE_MAX_HEIGHT_M = 0.026  # handle height is min(W, this)
HANDLE_BUTT_RADIUS_FRACTION = 0.2  # of the handle height: rounded butt corners (visual only)
BOLSTER_THICKNESS_FRACTION = 0.75  # of T, so the handle stays the thickest part

# Discretisation.
EDGE_TOLERANCE_M = 1.5e-3  # max gap between a blade box bottom and the true edge
EDGE_SAMPLES = 64  # polygon points on the curved edge of the visual mesh

PARTS = ("blade", "bolster", "handle")


@dataclass(frozen=True)
class CollisionBox:
    """One axis-aligned collision box in the knife frame [m].

    Attributes:
        name: the MuJoCo geom name (``blade_0``, ..., ``bolster``, ``handle_0``).
        part: ``"blade"``, ``"bolster"`` or ``"handle"``.
        pos: box centre; the box's axes are the knife frame's.
        half_size: half extents along x, y, z (MuJoCo's box ``size``).
    """

    name: str
    part: str
    pos: tuple[float, float, float]
    half_size: tuple[float, float, float]

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) min and max corners."""
        pos, half = np.array(self.pos), np.array(self.half_size)
        return np.array([pos - half, pos + half])


@dataclass(frozen=True, eq=False)
class KnifeGeometry:
    """A knife built from its bounding box; all lengths in the knife frame [m].

    Attributes:
        dims: the requested bounding box.
        mesh: watertight visual mesh, bbox = dims (shared: copy it before changing it).
        blade_thickness: steel blade thickness along y.
        blade_x: (heel, tip) x of the blade; the heel is the bolster's front face.
        straight_edge_x: x range where the edge is straight at z = -W/2 (goes into the foam slot).
        spine_z: z of the straight spine (+W/2).
        edge_z: z of the straight edge (-W/2).
        handle_x, handle_z: x and z ranges of the handle; its top is the spine line.
        handle_thickness: handle thickness along y (= T, the thickest part).
        bolster_x, bolster_z: x and z ranges of the bolster (same height as the handle).
        bolster_thickness: bolster thickness along y.
        part_mass: mass of each part [kg], keys :data:`PARTS`.
        mass: total mass [kg] (= sum of part_mass).
        com: centre of mass, shape (3,).
        inertia: 3x3 inertia tensor about the com, knife-frame axes [kg m^2].
        collision: convex collision pieces.
        family, shape_seed: the shape it was built as (hidden from a planner).
        shape: the family's drawn proportions; None for "paper" (module constants).
        outline: the blade outline (edge and spine heights) of a family knife; None for "paper".
    """

    dims: KnifeDims
    mesh: trimesh.Trimesh
    blade_thickness: float
    blade_x: tuple[float, float]
    straight_edge_x: tuple[float, float]
    spine_z: float
    edge_z: float
    handle_x: tuple[float, float]
    handle_z: tuple[float, float]
    handle_thickness: float
    bolster_x: tuple[float, float]
    bolster_z: tuple[float, float]
    bolster_thickness: float
    part_mass: Mapping[str, float]
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    collision: tuple[CollisionBox, ...]
    family: str = "paper"
    shape_seed: int = 0
    shape: KnifeShape | None = None
    outline: BladeOutline | None = None

    @property
    def handle_center(self) -> np.ndarray:
        """Centre of the handle's box, shape (3,)."""
        return np.array([sum(self.handle_x) / 2, 0.0, sum(self.handle_z) / 2])

    @property
    def handle_height(self) -> float:
        """Handle extent along z [m]."""
        return self.handle_z[1] - self.handle_z[0]

    def _on_blade(self, x: float | np.ndarray) -> np.ndarray:
        """``x`` as an array, checked to lie within :attr:`blade_x`."""
        x = np.asarray(x, dtype=float)
        heel, tip = self.blade_x
        if np.any(x < heel - 1e-12) or np.any(x > tip + 1e-12):
            raise ValueError(f"x must be within the blade [{heel:.4f}, {tip:.4f}] m")
        return x

    def z_edge(self, x: float | np.ndarray) -> np.ndarray:
        """Height of the cutting edge at ``x`` along the blade [m].

        Raises:
            ValueError: some ``x`` lies outside :attr:`blade_x`.
        """
        x = self._on_blade(x)
        if self.outline is not None:
            return self.outline.edge(x)
        return _edge_height(x, self.straight_edge_x[1], self.blade_x[1], self.edge_z, self.spine_z)

    def z_spine(self, x: float | np.ndarray) -> np.ndarray:
        """Height of the spine at ``x`` along the blade [m] (+W/2 where it is straight).

        Raises:
            ValueError: some ``x`` lies outside :attr:`blade_x`.
        """
        x = self._on_blade(x)
        if self.outline is not None:
            return self.outline.spine(x)
        return np.full_like(x, self.spine_z)

    def proportions(self) -> dict[str, float | str]:
        """The hidden proportions, as shares and millimetres (what ``kbgrasp knife`` prints)."""
        length, width, _ = self.dims.as_m
        blade = self.blade_x[1] - self.blade_x[0]
        result: dict[str, float | str] = {"family": self.family, "shape_seed": self.shape_seed}
        if self.shape is not None:
            result["profile"] = self.shape.profile
            result["section"] = self.shape.section
            result["bolster"] = self.shape.bolster
            result["handle_material"] = self.shape.handle_material
        else:
            result.update(profile="paper", section="flat", bolster="half", handle_material="polymer")
        tip_edge, tip_spine = float(self.z_edge(self.blade_x[1])), float(self.z_spine(self.blade_x[1]))
        result.update({
            "handle_share": (self.handle_x[1] - self.handle_x[0]) / length,
            "bolster_mm": 1000 * (self.bolster_x[1] - self.bolster_x[0]),
            "blade_mm": 1000 * blade,
            "straight_edge_mm": 1000 * (self.straight_edge_x[1] - self.straight_edge_x[0]),
            "tip_height_share": (tip_edge - self.edge_z) / width,
            "front_share": (tip_spine - tip_edge) / width,
            "handle_height_mm": 1000 * self.handle_height,
            "handle_thickness_mm": 1000 * self.handle_thickness,
            "handle_drop_mm": 1000 * (self.spine_z - self.handle_z[1]),
            "blade_thickness_mm": 1000 * self.blade_thickness,
            "serration_pitch_mm": 1000 * self.shape.serration_pitch_m if self.shape is not None else 0.0,
        })
        return result

    def collision_names(self, part: str) -> tuple[str, ...]:
        """Geom names of one part's collision pieces, in order along x."""
        if part not in PARTS:
            raise ValueError(f"unknown knife part {part!r}; parts are {', '.join(PARTS)}")
        return tuple(box.name for box in self.collision if box.part == part)


def _edge_height(x: np.ndarray, belly_x: float, tip_x: float, edge_z: float, spine_z: float) -> np.ndarray:
    """The edge profile: flat at edge_z up to belly_x, then rising as u**p to spine_z at the tip."""
    u = np.clip((x - belly_x) / (tip_x - belly_x), 0.0, 1.0)
    return edge_z + (spine_z - edge_z) * u**EDGE_CURVE_EXPONENT


def _edge_x(z: np.ndarray, belly_x: float, tip_x: float, edge_z: float, spine_z: float) -> np.ndarray:
    """Inverse of :func:`_edge_height` on the curved part: x where the edge reaches height z."""
    u = ((z - edge_z) / (spine_z - edge_z)) ** (1.0 / EDGE_CURVE_EXPONENT)
    return belly_x + u * (tip_x - belly_x)


def _slab(profile: shapely.geometry.Polygon, thickness: float) -> trimesh.Trimesh:
    """Extrude an x-z profile into a slab of the given y thickness, centred on y = 0."""
    # extrude_polygon works in the XY plane along +Z; rotating +90 deg about x maps
    # (x, y, z) -> (x, -z, y), i.e. profile y -> knife z and extrusion -> knife y.
    to_knife = trimesh.transformations.rotation_matrix(math.pi / 2, [1.0, 0.0, 0.0])
    return trimesh.creation.extrude_polygon(profile, thickness, transform=to_knife, mid_plane=True)


def _blade_boxes(
    heel: float, belly: float, tip: float, edge_z: float, spine_z: float, half_t: float
) -> list[CollisionBox]:
    """Blade as thin boxes: one over the straight edge, then strips whose bottoms track the curve."""
    boxes = [_box("blade_0", "blade", (heel, -half_t, edge_z), (belly, half_t, spine_z))]
    # Strip boundaries where the edge has risen by 2 * tolerance; each strip's bottom is the
    # mean of its end heights, so it is within the tolerance of the edge over the strip.
    steps = math.ceil((spine_z - edge_z) / (2 * EDGE_TOLERANCE_M))
    z_bounds = np.linspace(edge_z, spine_z, steps + 1)
    x_bounds = _edge_x(z_bounds, belly, tip, edge_z, spine_z)
    for i in range(steps):
        bottom = (z_bounds[i] + z_bounds[i + 1]) / 2
        lo, hi = (x_bounds[i], -half_t, bottom), (x_bounds[i + 1], half_t, spine_z)
        boxes.append(_box(f"blade_{i + 1}", "blade", lo, hi))
    return boxes


def _box(name: str, part: str, lo: tuple[float, ...], hi: tuple[float, ...]) -> CollisionBox:
    """The box spanning corners ``lo`` and ``hi``."""
    lo_a, hi_a = np.array(lo, dtype=float), np.array(hi, dtype=float)
    pos, half = (lo_a + hi_a) / 2, (hi_a - lo_a) / 2
    return CollisionBox(name, part, tuple(pos.tolist()), tuple(half.tolist()))


def com_and_inertia(parts: Iterable[trimesh.Trimesh], mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass [m] and inertia about it [kg m^2] of the knife's part meshes (their
    densities set) whose masses sum to ``mass``, both read-only."""
    parts = list(parts)
    com = sum(mesh.mass * mesh.center_mass for mesh in parts) / mass
    at_com = trimesh.transformations.translation_matrix(com)
    inertia = sum(mesh.moment_inertia_frame(at_com) for mesh in parts)
    com.setflags(write=False)
    inertia.setflags(write=False)
    return com, inertia


def check_shape_seed(shape_seed: object) -> int:
    """The seed as an int, if it is a non-negative integer (not a bool, not a float).

    Raises:
        ValueError: anything else.
    """
    if isinstance(shape_seed, bool) or not isinstance(shape_seed, (int, np.integer)) or shape_seed < 0:
        raise ValueError(f"shape seed {shape_seed!r} is not a non-negative integer")
    return int(shape_seed)


def build_knife(dims: KnifeDims, family: str = "paper", shape_seed: int = 0) -> KnifeGeometry:
    """Build the knife for a bounding box: mesh, mass properties and collision pieces.

    The same (dims, family, seed) give the same knife, so it is built once per process and
    shared (the mesh booleans cost about a third of a scene build): treat the result as
    read-only.

    ``family`` and ``shape_seed`` choose a shape within the box: "paper" is the one shape
    scaled to its box, whatever the seed; the families of :mod:`kbgrasp.knife.families`
    draw their proportions from the seed (same family, dims and seed: the same knife).

    Raises:
        ValueError: an unknown family, dims the family cannot have, or a shape seed that is
            not a non-negative integer.
    """
    return _build_knife(dims, family, check_shape_seed(shape_seed))


@functools.lru_cache(maxsize=64)
def _build_knife(dims: KnifeDims, family: str, shape_seed: int) -> KnifeGeometry:
    if family != "paper":
        from kbgrasp.knife.families import family_shape
        from kbgrasp.knife.shaped import build_shaped

        return build_shaped(dims, family_shape(family, dims, shape_seed), family, shape_seed)
    length, width, thickness = dims.as_m
    butt, tip = -length / 2, length / 2
    edge_z, spine_z = -width / 2, width / 2

    bolster_back = butt + HANDLE_LENGTH_FRACTION * length
    heel = bolster_back + BOLSTER_LENGTH_FRACTION * length
    belly = heel + STRAIGHT_EDGE_FRACTION * (tip - heel)
    handle_height = min(width, HANDLE_MAX_HEIGHT_M)
    handle_z = (spine_z - handle_height, spine_z)
    bolster_thickness = BOLSTER_THICKNESS_FRACTION * thickness

    curve_x = np.linspace(belly, tip, EDGE_SAMPLES)
    curve_z = _edge_height(curve_x, belly, tip, edge_z, spine_z)
    blade_profile = shapely.geometry.Polygon(
        [(heel, edge_z), *zip(curve_x, curve_z), (heel, spine_z)]
    )
    radius = HANDLE_BUTT_RADIUS_FRACTION * handle_height
    handle_profile = (
        shapely.geometry.box(butt + radius, handle_z[0] + radius, bolster_back + radius, handle_z[1] - radius)
        .buffer(radius, quad_segs=8)
        .intersection(shapely.geometry.box(butt, handle_z[0], bolster_back, handle_z[1]))
    )
    parts = {
        "blade": _slab(blade_profile, BLADE_THICKNESS_M),
        "bolster": _slab(shapely.geometry.box(bolster_back, handle_z[0], heel, handle_z[1]), bolster_thickness),
        "handle": _slab(handle_profile, thickness),
    }
    parts["blade"].density = parts["bolster"].density = STEEL_DENSITY
    parts["handle"].density = HANDLE_DENSITY

    part_mass = {name: float(mesh.mass) for name, mesh in parts.items()}
    mass = sum(part_mass.values())
    com, inertia = com_and_inertia(parts.values(), mass)

    half_t = BLADE_THICKNESS_M / 2
    collision = (
        *_blade_boxes(heel, belly, tip, edge_z, spine_z, half_t),
        _box("bolster", "bolster", (bolster_back, -bolster_thickness / 2, handle_z[0]),
             (heel, bolster_thickness / 2, handle_z[1])),
        _box("handle_0", "handle", (butt, -thickness / 2, handle_z[0]),
             (bolster_back, thickness / 2, handle_z[1])),
    )
    return KnifeGeometry(
        dims=dims,
        mesh=trimesh.boolean.union(list(parts.values())),
        blade_thickness=BLADE_THICKNESS_M,
        blade_x=(heel, tip),
        straight_edge_x=(heel, belly),
        spine_z=spine_z,
        edge_z=edge_z,
        handle_x=(butt, bolster_back),
        handle_z=handle_z,
        handle_thickness=thickness,
        bolster_x=(bolster_back, heel),
        bolster_z=handle_z,
        bolster_thickness=bolster_thickness,
        part_mass=MappingProxyType(part_mass),
        mass=mass,
        com=com,
        inertia=inertia,
        collision=collision,
        shape_seed=int(shape_seed),
    )
