"""The knife as an MjSpec: compiles, mass/CoM/inertia as computed, attaches, falls and rests."""

import mujoco
import numpy as np
import pytest

from kbgrasp.knife.dims import PRESETS
from kbgrasp.knife.geometry import PARTS, KnifeGeometry, build_knife
from kbgrasp.knife.model import COLLISION_GROUP, FREE_JOINT, SITES, VISUAL_GEOM, VISUAL_GROUP, knife_spec


@pytest.fixture(scope="module", params=["train-1", "train-5", "novel-3"])
def geom(request) -> KnifeGeometry:
    return build_knife(PRESETS[request.param])


def full_inertia(model: mujoco.MjModel, body: int) -> np.ndarray:
    """The compiled body's inertia tensor about its CoM, in the body frame."""
    axes = np.zeros(9)
    mujoco.mju_quat2Mat(axes, model.body_iquat[body])
    axes = axes.reshape(3, 3)
    return axes @ np.diag(model.body_inertia[body]) @ axes.T


def test_compiled_body_mass_com_inertia_match(geom):
    model = knife_spec(geom).compile()
    body = model.body("knife").id
    assert model.body_mass[body] == pytest.approx(geom.mass, rel=0.01)
    np.testing.assert_allclose(model.body_ipos[body], geom.com, atol=0.01 * np.abs(geom.com).max())
    np.testing.assert_allclose(full_inertia(model, body), geom.inertia, atol=0.01 * np.abs(geom.inertia).max())
    assert model.jnt_type[model.joint(FREE_JOINT).id] == mujoco.mjtJoint.mjJNT_FREE


def test_geoms_groups_and_sites(geom):
    model = knife_spec(geom).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    visual = model.geom(VISUAL_GEOM)
    assert (visual.type[0], visual.group[0], visual.contype[0], visual.conaffinity[0]) == (
        mujoco.mjtGeom.mjGEOM_MESH, VISUAL_GROUP, 0, 0)
    for box in geom.collision:
        g = model.geom(box.name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX and g.group[0] == COLLISION_GROUP
        assert g.contype[0] and g.conaffinity[0]
        np.testing.assert_allclose(g.size, box.half_size, atol=1e-12)
        np.testing.assert_allclose(data.geom(box.name).xpos, box.pos, atol=1e-12)
    collision = [model.geom(i).name for i in range(model.ngeom) if model.geom_group[i] == COLLISION_GROUP]
    assert sorted(collision) == sorted(name for part in PARTS for name in geom.collision_names(part))
    expected = {"bbox_center": np.zeros(3), "handle_center": geom.handle_center, "com": geom.com}
    assert set(expected) == set(SITES)
    for site, pos in expected.items():
        np.testing.assert_allclose(data.site(site).xpos, pos, atol=1e-12)
    # The visual mesh compiles to the requested bbox (MuJoCo recentres it; world coords do not move).
    vert = model.mesh_vert[model.mesh_vertadr[0]:model.mesh_vertadr[0] + model.mesh_vertnum[0]]
    world = vert @ data.geom(VISUAL_GEOM).xmat.reshape(3, 3).T + data.geom(VISUAL_GEOM).xpos
    np.testing.assert_allclose([world.min(axis=0), world.max(axis=0)], geom.mesh.bounds, atol=1e-6)


def floor_scene() -> mujoco.MjSpec:
    scene = mujoco.MjSpec()
    scene.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    return scene


@pytest.mark.parametrize("route", ["spec.attach", "frame.attach_body"])
def test_attached_knife_falls_onto_the_floor_and_rests(geom, route):
    scene = floor_scene()
    frame = scene.worldbody.add_frame(pos=[0.1, 0.0, 0.20], quat=[0.9, 0.3, 0.2, 0.1])
    if route == "spec.attach":
        scene.attach(knife_spec(geom), frame=frame, prefix="knife/")
    else:
        frame.attach_body(knife_spec(geom).body("knife"), "knife/", "")
    scene.geom("knife/blade_0").friction = [0.8, 0.005, 0.0001]  # the scene overrides contact by name
    model = scene.compile()
    assert model.geom("knife/blade_0").friction[0] == pytest.approx(0.8)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start_z = data.site("knife/com").xpos[2]

    mujoco.mj_step(model, data, nstep=1500)  # 3 s at the default 2 ms

    assert all(w.number == 0 for w in data.warning)
    assert np.all(np.isfinite(data.qpos))
    assert np.abs(data.qvel).max() < 1e-3
    knife_geoms = [model.geom(f"knife/{box.name}").id for box in geom.collision]
    lowest = min(
        (data.geom_xpos[g] - np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g])[2] for g in knife_geoms
    )
    assert -1e-3 < lowest < 1e-3  # lying on the floor, not sunk into it or hovering
    assert data.site("knife/com").xpos[2] < start_z - 0.1
    floor = model.geom("floor").id
    assert data.ncon >= 3 and all(floor in (c.geom1, c.geom2) for c in data.contact)
