"""Flange forward kinematics: the DH oracle, the MJCF, the generated URDF (yourdfpy) and MuJoCo's import of it agree.

The oracle is tests/wam_dh.py (Barrett's LB7 standard-DH table, models/README.md WAM step 1). It is itself checked
against the reference poses of models/README.md, "Forward-kinematics reference poses", which give positions in the
DH base frame (add 0.346 m for the mount face).
"""

import mujoco
import numpy as np
import pytest
import yourdfpy

import wam_dh as dh
from kbgrasp.paths import MODELS_DIR

TOL = 1e-6  # [m] and rotation-matrix entries
N_RANDOM = 60
HALF_PI = np.pi / 2

# models/README.md, "Forward-kinematics reference poses": q -> flange position in the DH base frame (x, y, z)
# and rotation rows.
REFERENCE_POSES = [
    ((0, 0, 0, 0, 0, 0, 0), (0, 0, 0.9109), np.eye(3)),
    ((0, HALF_PI, 0, 0, 0, 0, 0), (0.9109, 0, 0), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
    ((0, 0, 0, HALF_PI, 0, 0, 0), (0.4059, 0, 0.5950), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
    ((0, HALF_PI, 0, HALF_PI, 0, 0, 0), (0.5950, 0, -0.4059), [[-1, 0, 0], [0, 1, 0], [0, 0, -1]]),
    ((HALF_PI, HALF_PI, 0, 0, 0, 0, 0), (0, 0.9109, 0), [[0, -1, 0], [0, 0, 1], [-1, 0, 0]]),
    ((0, -2, 0, 3.13, 0, 0, 0), (-0.21164, 0, 0.00672), [[0.42666, 0, 0.90441], [0, 1, 0], [-0.90441, 0, 0.42666]]),
    ((0.5, -0.6, 0.7, 1.2, -0.4, 0.8, 0.3), (-0.23320, 0.12383, 0.72272),
     [[0.35661, -0.68924, 0.63070], [-0.06906, 0.65378, 0.75352], [-0.93170, -0.31227, 0.18554]]),
    ((-1.0, 0.9, -1.2, 2.0, 1.0, -1.1, 2.5), (-0.07224, -0.56300, 0.22638),
     [[0.64315, -0.05091, -0.76405], [-0.37239, 0.85106, -0.37017], [0.66909, 0.52260, 0.52840]]),
]


@pytest.fixture(scope="module")
def mjcf():
    m = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "wam.xml"))
    return m, mujoco.MjData(m)


@pytest.fixture(scope="module")
def configs(mjcf):
    m, _ = mjcf
    lo, hi = m.jnt_range.T
    rng = np.random.default_rng(20261212)
    return np.vstack([rng.uniform(lo, hi, size=(N_RANDOM, 7)), [np.clip(q, lo, hi) for q, _, _ in REFERENCE_POSES]])


def _mjcf_flange(m, d, q):
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    site = d.site("attachment_site")
    T = np.eye(4)
    T[:3, :3] = site.xmat.reshape(3, 3)
    T[:3, 3] = site.xpos
    return T


@pytest.mark.parametrize("q, pos, rot", REFERENCE_POSES)
def test_dh_oracle_reproduces_fact_sheet_reference_poses(q, pos, rot):
    T = dh.flange_pose(np.array(q, dtype=float))
    np.testing.assert_allclose(T[:3, 3] - [0, 0, dh.BASE_HEIGHT], pos, atol=1e-5)
    np.testing.assert_allclose(T[:3, :3], rot, atol=1e-5)


def test_dh_oracle_is_vectorised():
    q = np.random.default_rng(0).uniform(-1, 1, size=(5, 7))
    batch = dh.flange_pose(q)
    assert batch.shape == (5, 4, 4)
    for k in range(5):
        np.testing.assert_allclose(batch[k], dh.flange_pose(q[k]), atol=1e-15)
    with pytest.raises(ValueError, match="7 columns"):
        dh.flange_pose(np.zeros(6))


def test_mjcf_flange_matches_dh(mjcf, configs):
    m, d = mjcf
    oracle = dh.flange_pose(configs)
    err = max(np.abs(_mjcf_flange(m, d, q) - T).max() for q, T in zip(configs, oracle))
    assert err < TOL, f"max |MJCF - DH| = {err:.2e}"


def test_mjcf_link_frames_match_dh_frames(mjcf, configs):
    """Body i is DH frame i-1 turned by q_i about z (and, for link5, moved d5 along z): models/README.md WAM step 1."""
    m, d = mjcf
    frames = dh.dh_transforms(configs)
    for q, F in zip(configs, frames):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for i in range(7):
            c, s = np.cos(q[i]), np.sin(q[i])
            R = F[i, :3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
            p = F[i, :3, 3] + F[i, :3, 2] * dh.BODY_SHIFT[i]
            body = d.body(f"link{i + 1}")
            np.testing.assert_allclose(body.xpos, p, atol=TOL)
            np.testing.assert_allclose(body.xmat.reshape(3, 3), R, atol=TOL)


def test_urdf_flange_and_links_match_mjcf_and_dh(mjcf, configs):
    m, d = mjcf
    robot = yourdfpy.URDF.load(str(MODELS_DIR / "wam.urdf"), build_scene_graph=True, load_meshes=False)
    assert robot.actuated_joint_names == [f"j{i}" for i in range(1, 8)]
    oracle = dh.flange_pose(configs)
    err_dh = err_mjcf = 0.0
    for q, T in zip(configs, oracle):
        robot.update_cfg(q)
        flange = robot.get_transform("attachment_site", "base")
        err_dh = max(err_dh, np.abs(flange - T).max())
        err_mjcf = max(err_mjcf, np.abs(flange - _mjcf_flange(m, d, q)).max())
        for i in range(1, 8):
            link = robot.get_transform(f"link{i}", "base")
            body = d.body(f"link{i}")
            np.testing.assert_allclose(link[:3, 3], body.xpos, atol=TOL)
            np.testing.assert_allclose(link[:3, :3], body.xmat.reshape(3, 3), atol=TOL)
    assert err_dh < TOL, f"max |URDF - DH| = {err_dh:.2e}"
    assert err_mjcf < TOL, f"max |URDF - MJCF| = {err_mjcf:.2e}"


def test_mujoco_import_of_urdf_matches_mjcf(mjcf, configs):
    m, d = mjcf
    mu = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "wam.urdf"))
    du = mujoco.MjData(mu)
    # fusestatic="false" from the <mujoco> extension tag keeps the base and the attachment_site link.
    assert {mu.body(i).name for i in range(mu.nbody)} >= {"base", "attachment_site"} | {f"link{i}" for i in range(1, 8)}
    adr = [mu.joint(f"j{i}").qposadr[0] for i in range(1, 8)]
    for q in configs:
        du.qpos[adr] = q
        mujoco.mj_kinematics(mu, du)
        T = _mjcf_flange(m, d, q)
        np.testing.assert_allclose(du.body("attachment_site").xpos, T[:3, 3], atol=TOL)
        np.testing.assert_allclose(du.body("attachment_site").xmat.reshape(3, 3), T[:3, :3], atol=TOL)
    # Same inertials after the round trip.
    for i in range(1, 8):
        a, b = m.body(f"link{i}"), mu.body(f"link{i}")
        assert b.mass[0] == pytest.approx(a.mass[0], rel=1e-9)
        np.testing.assert_allclose(b.ipos, a.ipos, atol=1e-9)
        np.testing.assert_allclose(np.sort(b.inertia), np.sort(a.inertia), rtol=1e-6)


def test_ik_gives_up_early_on_an_unreachable_target():
    """A target out of reach stalls against the joint limits; the solve stops there (issue 10:
    the iterations left would only repeat the error) and says it failed."""
    from kbgrasp.robot.spec import arm_qpos_adr
    from kbgrasp.sim.ik import PalmIK

    ik = PalmIK()
    home = ik.model.key_qpos[ik.model.key("home").id][arm_qpos_adr(ik.model)]
    result = ik.solve(np.array([2.0, 0.0, 0.3]), np.array([0.0, 1.0, 0.0, 0.0]), home)
    assert not result.success
    assert result.iterations < ik.max_iterations
