"""kbgrasp.robot.urdf: the committed models/wam.urdf never drifts from wam.xml, it loads in yourdfpy, Rerun and MuJoCo,
and the exporter is general enough for the composed arm + hand (meshes, capsules, mimic, refs, offsets, prefixes)."""

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr
import trimesh
import yourdfpy
from hypothesis import given, settings
from hypothesis import strategies as st

from kbgrasp.robot import urdf
from kbgrasp.paths import MODELS_DIR

WAM_XML = MODELS_DIR / "wam.xml"
WAM_URDF = MODELS_DIR / "wam.urdf"
HAND_XML = MODELS_DIR / "barrett_hand.xml"
TOL = 1e-6

# A small model that uses every feature the exporter maps: mesh, capsule, cylinder, sphere, box, materials,
# a joint away from the body origin with a non-zero ref, a slide with a ref, an unlimited hinge, a linear
# joint equality (mimic) with an offset and a ref on both joints, a tendon actuator, "/" in names, sites.
GADGET = """
<mujoco model="gadget">
  <compiler angle="radian" autolimits="true"/>
  <asset>
    <mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.08 0  0 0 0.06"/>
    <material name="red" rgba="1 0 0 1"/>
  </asset>
  <worldbody>
    <body name="root">
      <geom name="plate" type="box" size="0.1 0.08 0.01"/>
      <body name="arm" pos="0.1 0 0.05" euler="0.3 -0.2 0.5">
        <inertial pos="0.02 0.01 0.03" mass="0.5" fullinertia="0.002 0.003 0.004 0.0002 -0.0001 0.0003"/>
        <joint name="hinge" axis="0 1 1" pos="0.02 -0.01 0.03" ref="0.3" range="-1 1"/>
        <geom name="rod" type="capsule" fromto="0 0 0 0.2 0.05 0" size="0.02" contype="0" conaffinity="0"
            group="2" material="red"/>
        <geom name="tet" type="mesh" mesh="tet" pos="0.1 0 0" euler="0 0.4 0" group="3"/>
        <body name="hand/slider" pos="0.2 0.05 0" euler="0 1.2 0">
          <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
          <joint name="hand/slide" type="slide" axis="1 0 0" range="-0.05 0.05" ref="0.01"/>
          <geom name="hand/ball" type="sphere" size="0.02"/>
          <site name="hand/tip" pos="0 0 0.05" euler="0.1 0.2 0.3"/>
          <body name="follower" pos="0.03 0 0.02">
            <inertial pos="0 0 0.01" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
            <joint name="follow" axis="0 0 1" range="-2 2" ref="-0.2"/>
            <geom name="can" type="cylinder" size="0.01 0.03" rgba="0 1 0 1"/>
          </body>
        </body>
      </body>
      <body name="spinner" pos="-0.1 0 0.02">
        <inertial pos="0 0 0" mass="0.1" diaginertia="1e-5 1e-5 1e-5"/>
        <joint name="spin" axis="0 0 1"/>
        <geom name="disk" type="cylinder" size="0.03 0.005"/>
        <site name="spinner"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="pair"><joint joint="hinge" coef="0.5"/><joint joint="spin" coef="-2"/></fixed>
  </tendon>
  <equality>
    <joint name="couple" joint1="follow" joint2="hinge" polycoef="0.1 0.5 0 0 0"/>
  </equality>
  <actuator>
    <motor name="drive" tendon="pair" gear="3" forcerange="-2 2"/>
    <position name="slide" joint="hand/slide" kp="10" forcerange="-5 5"/>
  </actuator>
</mujoco>
"""


def _numbers_or_text(value: str):
    try:
        return np.array([float(x) for x in value.split()])
    except ValueError:
        return value


def _assert_same_xml(a: ET.Element, b: ET.Element, path: str = "") -> None:
    """Same tree, same strings; numbers equal within 1e-9 (robust to last-digit differences across machines)."""
    where = f"{path}/{a.tag}[{a.get('name', '')}]"
    assert a.tag == b.tag, where
    assert set(a.attrib) == set(b.attrib), where
    for key in a.attrib:
        x, y = _numbers_or_text(a.attrib[key]), _numbers_or_text(b.attrib[key])
        if isinstance(x, np.ndarray) and isinstance(y, np.ndarray):
            assert x.shape == y.shape and np.allclose(x, y, rtol=1e-9, atol=1e-9), f"{where} @{key}"
        else:
            assert x == y, f"{where} @{key}: {x!r} != {y!r}"
    assert len(a) == len(b), f"{where}: {len(a)} vs {len(b)} children"
    for ca, cb in zip(a, b):
        _assert_same_xml(ca, cb, where)


def _export(m: mujoco.MjModel, directory: Path, name: str) -> Path:
    out = urdf.build_urdf(m, mesh_dir=f"{name}_meshes")
    for rel, data in out.meshes.items():
        (directory / rel).parent.mkdir(parents=True, exist_ok=True)
        (directory / rel).write_bytes(data)
    path = directory / f"{name}.urdf"
    path.write_text(out.xml)
    return path


def _random_q(m: mujoco.MjModel, rng) -> dict[str, float]:
    """Joint values within limits, by joint name; mimic followers satisfy their equality."""
    q = {}
    for j in range(m.njnt):
        lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-math.pi, math.pi)
        q[m.joint(j).name] = float(rng.uniform(lo, hi))
    for e in range(m.neq):
        if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and m.eq_obj2id[e] >= 0:
            j1, j2 = m.eq_obj1id[e], m.eq_obj2id[e]
            q10, q20 = m.qpos0[m.jnt_qposadr[j1]], m.qpos0[m.jnt_qposadr[j2]]
            c0, c1 = m.eq_data[e, :2]
            q[m.joint(j1).name] = float(q10 + c0 + c1 * (q[m.joint(j2).name] - q20))
    return q


def _check_fk(m: mujoco.MjModel, urdf_path: Path, n: int = 20, seed: int = 0) -> float:
    """Every body's link frame and every site link: MuJoCo (MJCF) vs yourdfpy vs MuJoCo's URDF import."""
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    mu = mujoco.MjModel.from_xml_path(str(urdf_path))
    d, du = mujoco.MjData(m), mujoco.MjData(mu)
    off = urdf.link_frame_offsets(m)
    root = robot.base_link
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n):
        q = _random_q(m, rng)
        for name, value in q.items():
            d.qpos[m.joint(name).qposadr[0]] = value
            du.qpos[mu.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(m, d)
        mujoco.mj_kinematics(mu, du)
        robot.update_cfg({name: q[name] for name in robot.actuated_joint_names})
        frames = {}
        for b in range(1, m.nbody):
            R = d.xmat[b].reshape(3, 3)
            frames[m.body(b).name] = (d.xpos[b] + R @ off[b], R)
        for s in range(m.nsite):
            name = m.site(s).name
            frames[name if name not in frames else f"{name}_site"] = (d.site_xpos[s], d.site_xmat[s].reshape(3, 3))
        for link, (p, R) in frames.items():
            T = robot.get_transform(link, root)  # the root link (base or world) sits at the world origin
            worst = max(worst, np.abs(T[:3, 3] - p).max(), np.abs(T[:3, :3] - R).max())
            worst = max(worst, np.abs(du.body(link).xpos - p).max(), np.abs(du.body(link).xmat.reshape(3, 3) - R).max())
    return worst


def test_committed_wam_urdf_equals_fresh_export():
    m = mujoco.MjModel.from_xml_path(str(WAM_XML))
    fresh = urdf.build_urdf(m, mesh_dir="wam_meshes")
    assert fresh.meshes == {}
    committed = WAM_URDF.read_text()
    if committed != fresh.xml:  # tolerate only last-digit float noise; anything else means regenerate
        _assert_same_xml(ET.fromstring(committed), ET.fromstring(fresh.xml))


def test_wam_urdf_content():
    robot = ET.parse(WAM_URDF).getroot()
    assert robot.get("name") == "wam"
    compiler = robot.find("mujoco/compiler")
    assert compiler.get("discardvisual") == "false" and compiler.get("fusestatic") == "false"
    joints = {j.get("name"): j for j in robot.findall("joint")}
    m = mujoco.MjModel.from_xml_path(str(WAM_XML))
    for i in range(1, 8):
        j = joints[f"j{i}"]
        assert j.get("type") == "revolute"
        limit = j.find("limit")
        np.testing.assert_allclose([float(limit.get("lower")), float(limit.get("upper"))], m.joint(f"j{i}").range)
        assert float(limit.get("effort")) == m.actuator(f"j{i}").forcerange[1]
        assert float(limit.get("velocity")) == urdf.DEFAULT_VELOCITY
    assert joints["link7_to_attachment_site"].get("type") == "fixed"
    # capsules -> cylinder + 2 spheres, in both visual and collision
    link3 = next(link for link in robot.findall("link") if link.get("name") == "link3")
    names = {c.get("name") for c in link3.findall("collision")}
    assert {"link3_tube_collision", "link3_tube_collision_end1", "link3_tube_collision_end2"} <= names


@pytest.mark.parametrize("name, expected", [
    ("wam", {"/wam/visual_geometries/link7/link7_visual",
             "/wam/collision_geometries/cylinder/link4/link4_forearm_collision"}),
    ("wam_bhand", {"/wam_bhand/visual_geometries/link7/link7_visual"}),
])
def test_committed_urdf_loads_in_rerun(tmp_path, name, expected):
    from rerun.chunk import RrdReader

    previous = rr.strict_mode() if hasattr(rr, "strict_mode") else False
    rr.set_strict_mode(True)
    try:
        rec = rr.RecordingStream("kbgrasp_urdf_test")
        rrd = tmp_path / f"{name}.rrd"
        rec.save(str(rrd))
        rec.log_file_from_path(str(WAM_URDF.with_name(f"{name}.urdf")), static=True)
        rec.disconnect()
    finally:
        rr.set_strict_mode(previous)
    paths = {c.entity_path for c in RrdReader(str(rrd)).stream().to_chunks()}
    assert expected <= paths
    if name == "wam_bhand":
        assert any("f3_dist" in p for p in paths)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # yourdfpy mesh loading calls a deprecated trimesh API
def test_gadget_exports_every_feature_and_agrees_everywhere(tmp_path):
    m = mujoco.MjModel.from_xml_string(GADGET)
    path = _export(m, tmp_path, "gadget")
    stl = tmp_path / "gadget_meshes" / "tet.stl"
    assert stl.exists()
    root = ET.parse(path).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert joints["hinge"].get("type") == "revolute"
    assert joints["hand/slide"].get("type") == "prismatic"
    assert joints["spin"].get("type") == "continuous"
    assert joints["spin"].find("limit").get("lower") is None
    mimic = joints["follow"].find("mimic")
    # q_follow - (-0.2) = 0.1 + 0.5 (q_hinge - 0.3)  ->  q_follow = 0.5 q_hinge - 0.25
    assert mimic.get("joint") == "hinge"
    assert float(mimic.get("multiplier")) == pytest.approx(0.5)
    assert float(mimic.get("offset")) == pytest.approx(-0.25)
    # effort through the tendon: |gear| * max|force| * |coef|
    assert float(joints["hinge"].find("limit").get("effort")) == pytest.approx(3 * 2 * 0.5)
    assert float(joints["spin"].find("limit").get("effort")) == pytest.approx(3 * 2 * 2)
    assert float(joints["hand/slide"].find("limit").get("effort")) == pytest.approx(5)
    assert float(joints["follow"].find("limit").get("effort")) == 0.0
    links = {link.get("name"): link for link in root.findall("link")}
    assert {"hand/tip", "spinner_site"} <= set(links)  # site named like a body gets a suffix
    arm = links["arm"]
    assert [v.get("name") for v in arm.findall("visual")] == ["rod", "rod_end1", "rod_end2"]
    assert [c.get("name") for c in arm.findall("collision")] == ["tet"]
    assert arm.find("visual/material").get("name") == "red"
    plate = links["root"]  # colliding geom in a visible group: both visual and collision
    assert plate.find("visual") is not None and plate.find("collision") is not None
    # full inertia rotated back into the link frame
    I = arm.find("inertial/inertia")
    np.testing.assert_allclose([float(I.get(k)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")],
                               [0.002, 0.003, 0.004, 0.0002, -0.0001, 0.0003], atol=1e-12)
    np.testing.assert_allclose([float(x) for x in arm.find("inertial/origin").get("xyz").split()],
                               np.array([0.02, 0.01, 0.03]) - [0.02, -0.01, 0.03], atol=1e-12)

    assert _check_fk(m, path) < TOL
    loaded = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=True,
                                build_collision_scene_graph=True, load_collision_meshes=True)
    assert "follow" not in loaded.actuated_joint_names
    assert loaded.collision_scene.geometry["tet"].vertices.shape == (4, 3)
    stl_mesh = trimesh.load(stl, force="mesh")  # the STL holds MuJoCo's compiled (re-centred) vertices
    np.testing.assert_allclose(np.sort(stl_mesh.vertices, axis=0), np.sort(m.mesh_vert[:4], axis=0), atol=1e-6)
    mu = mujoco.MjModel.from_xml_path(str(path))
    assert mu.neq == 1 and mu.nmesh == 1
    rr.set_strict_mode(True)
    try:
        rec = rr.RecordingStream("kbgrasp_urdf_test")
        rec.save(str(tmp_path / "g.rrd"))
        rec.log_file_from_path(str(path), static=True)
        rec.disconnect()
    finally:
        rr.set_strict_mode(False)


def test_world_link_when_the_root_is_not_a_single_fixed_body(tmp_path):
    m = mujoco.MjModel.from_xml_string(GADGET.replace('<body name="root">', '<body name="root" pos="0 0 0.5">'))
    path = _export(m, tmp_path, "moved")
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    assert robot.base_link == "world"
    assert _check_fk(m, path) < TOL


@pytest.mark.skipif(not HAND_XML.exists(), reason="models/barrett_hand.xml not written yet")
def test_arm_plus_hand_exports_and_agrees(tmp_path):
    arm = mujoco.MjSpec.from_file(str(WAM_XML))
    hand = mujoco.MjSpec.from_file(str(HAND_XML))
    arm.attach(hand, site=arm.site("attachment_site"), prefix="hand/")
    m = arm.compile()
    path = _export(m, tmp_path, "wam_bhand")
    assert _check_fk(m, path, n=10) < TOL


@pytest.mark.parametrize(
    "xml, message",
    [
        ('<worldbody><body><freejoint/><geom size="0.1"/></body></worldbody>', "free and ball"),
        ('<worldbody><body><joint type="ball"/><geom size="0.1"/></body></worldbody>', "free and ball"),
        ('<worldbody><body name="b"><joint axis="1 0 0"/><joint axis="0 1 0"/><geom size="0.1"/></body></worldbody>',
         "2 joints"),
        ('<worldbody><body><joint type="slide"/><geom size="0.1"/></body></worldbody>', "unlimited"),
        ('<worldbody><body name="b"><geom name="e" type="ellipsoid" size="0.1 0.2 0.3"/></body></worldbody>',
         "ELLIPSOID"),
        ('<worldbody><body><joint name="a"/><geom size="0.1"/><body><joint name="b"/><geom size="0.1"/></body>'
         '</body></worldbody><equality><joint joint1="b" joint2="a" polycoef="0 1 0.5 0 0"/></equality>',
         "non-linear"),
    ],
)
def test_what_urdf_cannot_express_raises(xml, message):
    m = mujoco.MjModel.from_xml_string(f"<mujoco>{xml}</mujoco>")
    with pytest.raises(ValueError, match=message):
        urdf.build_urdf(m)


def test_unknown_velocity_override_raises():
    m = mujoco.MjModel.from_xml_path(str(WAM_XML))
    with pytest.raises(ValueError, match="j9"):
        urdf.build_urdf(m, velocities={"j9": 1.0})
    out = urdf.build_urdf(m, velocities={"j7": 1.0})
    j7 = next(j for j in ET.fromstring(out.xml).findall("joint") if j.get("name") == "j7")
    assert float(j7.find("limit").get("velocity")) == 1.0


angles = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(angles, st.floats(-math.pi / 2, math.pi / 2), angles)
def test_rpy_round_trip(roll, pitch, yaw):
    def rot(axis, a):
        c, s = math.cos(a), math.sin(a)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        R = np.eye(3)
        R[i, i] = R[j, j] = c
        R[i, j], R[j, i] = -s, s
        return R

    R = rot(2, yaw) @ rot(1, pitch) @ rot(0, roll)
    r, p, y = urdf._rpy(R)
    np.testing.assert_allclose(rot(2, y) @ rot(1, p) @ rot(0, r), R, atol=1e-9)


def test_make_urdf_script_writes_a_urdf(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "wam.urdf"
    script = Path(__file__).resolve().parents[1] / "scripts" / "make_urdf.py"
    res = subprocess.run([sys.executable, str(script), str(WAM_XML), str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    _assert_same_xml(ET.parse(out).getroot(), ET.parse(WAM_URDF).getroot())
