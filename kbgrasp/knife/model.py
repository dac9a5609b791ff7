"""A procedural knife as a MuJoCo model piece (MjSpec) that a scene attaches.

:func:`knife_spec` makes a spec with one free body (``knife`` by default) whose frame is the
knife frame of :mod:`kbgrasp.knife.geometry` (origin at the bbox centre, +x to the tip,
+z edge to spine). It holds:

* geom ``visual``: the watertight visual mesh, group 2, contype = conaffinity = 0;
* collision boxes in group 3 named by part (``blade_0`` ... , ``bolster``, ``handle_0``);
  :meth:`KnifeGeometry.collision_names` lists them per part;
* an explicit inertial (mass, com, full inertia computed from the part meshes), so the
  geoms' own masses play no part and the compiled body matches :class:`KnifeGeometry`;
* sites ``bbox_center`` (origin), ``handle_center`` and ``com``; the free joint ``free``.

No contact parameters are set: the scene sets friction, solref, condim... on the attached
geoms by name. A default class would not serve as a hook, because MjSpec copies a class's
values into an element when the element is created, not at compile time.

Attaching (MuJoCo 4.0.1; both ways compile, and both prefix every name, mesh included)::

    frame = scene.worldbody.add_frame(pos=..., quat=...)
    scene.attach(knife_spec(geom), frame=frame, prefix="knife/")
    # or: frame.attach_body(knife_spec(geom).body("knife"), "knife/", "")
    scene.geom("knife/blade_0").friction = ...

Attaching is by reference: the knife spec then belongs to the scene and cannot be compiled
alone, so build a fresh one per attachment. The free joint requires the frame to be in the
world body (a free body cannot hang off a moving one).
"""

from __future__ import annotations

import mujoco

from kbgrasp.knife.geometry import KnifeGeometry

VISUAL_GROUP = 2
COLLISION_GROUP = 3
VISUAL_GEOM = "visual"
FREE_JOINT = "free"
SITES = ("bbox_center", "handle_center", "com")

_PART_RGBA = {
    "blade": (0.75, 0.78, 0.80, 1.0),
    "bolster": (0.55, 0.57, 0.60, 1.0),
    "handle": (0.12, 0.10, 0.09, 1.0),
}
_SITE_SIZE = (0.003, 0.003, 0.003)


def knife_spec(geom: KnifeGeometry, name: str = "knife") -> mujoco.MjSpec:
    """A spec holding the knife as one free body named ``name``, in the knife frame."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    mesh = spec.add_mesh(name=f"{name}_visual")
    mesh.uservert = geom.mesh.vertices.flatten()
    mesh.userface = geom.mesh.faces.flatten()

    body = spec.worldbody.add_body(name=name)
    body.add_freejoint(name=FREE_JOINT)
    body.explicitinertial = True
    body.mass = geom.mass
    body.ipos = geom.com
    inertia = geom.inertia
    body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]

    body.add_geom(
        name=VISUAL_GEOM,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=mesh.name,
        group=VISUAL_GROUP,
        contype=0,
        conaffinity=0,
        rgba=_PART_RGBA["blade"],
    )
    for box in geom.collision:
        body.add_geom(
            name=box.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=box.pos,
            size=box.half_size,
            group=COLLISION_GROUP,
            rgba=_PART_RGBA[box.part],
        )
    for site, pos in zip(SITES, ((0.0, 0.0, 0.0), geom.handle_center, geom.com)):
        body.add_site(name=site, pos=pos, size=_SITE_SIZE)
    return spec
