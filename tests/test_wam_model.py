"""models/wam.xml: compiles, steps without warnings, matches Barrett's numbers, holds still, tracks, attaches.

Numbers come from Barrett's sources as models/README.md gives them (WAM step 2 limits, steps 4 and 6 drives, step 3
masses) and the raw libbarrett values in tests/wam_dh.py; the documented figures (settling time, drift) are in
models/README.md too.
"""

import mujoco
import numpy as np
import pytest

import wam_dh as dh
from kbgrasp.paths import MODELS_DIR

WAM_XML = MODELS_DIR / "wam.xml"
JOINTS = [f"j{i}" for i in range(1, 8)]

# UM manual / LBcal autotension hard stops [rad] (models/README.md WAM step 2); the model keeps MARGIN inside.
HARD_STOPS = np.array([[-2.6, 2.6], [-2.0, 2.0], [-2.8, 2.8], [-0.9, 3.1], [-4.76, 1.24], [-1.6, 1.6], [-3.0, 3.0]])
MARGIN = 0.05
# models/README.md, WAM steps 4 and 6: reflected rotor inertia, libbarrett kp, JHU URDF effort.
ARMATURE = np.array([0.2052, 0.1888, 0.0669, 0.0346, 0.00323, 0.00323, 0.000317])
LIBBARRETT_KP = np.array([900, 2500, 600, 500, 50, 50, 8.0])
EFFORT = np.array([60, 60, 45, 30, 10, 10, 10.0])
# README step 7: total velocity feedback (actuator kv + joint damping) = TAU * kp on every joint.
TAU = 0.05
SETTLE_TIME = 0.30  # [s] README step 7: 0.1 rad step, within 2 mrad
HAND_MASS = 1.2  # [kg] BH8-280 (Barrett's mass properties; models/README.md, BarrettHand step 4)

DUMMY_HAND = """
<mujoco model="dummy_hand">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="visual"><geom contype="0" conaffinity="0" group="2"/></default>
    <default class="collision"><geom group="3"/></default>
  </default>
  <asset><material name="wam_white" rgba="1 0 0 1"/></asset>
  <worldbody>
    <body name="palm" gravcomp="1">
      <inertial mass="1.2" pos="0 0 0.08" diaginertia="0.00285 0.00285 0.0012"/>
      <geom name="palm" class="collision" type="cylinder" size="0.045 0.04" pos="0 0 0.04"/>
      <geom class="visual" type="cylinder" size="0.045 0.04" pos="0 0 0.04" material="wam_white"/>
      <site name="palm" pos="0 0 0.08"/>
      <body name="finger">
        <joint name="finger" axis="1 0 0" range="0 1"/>
        <inertial mass="0.01" pos="0 0 0.12" diaginertia="1e-6 1e-6 1e-6"/>
      </body>
    </body>
  </worldbody>
  <actuator><position name="finger" joint="finger" kp="1" ctrlrange="0 1"/></actuator>
  <keyframe><key name="home" qpos="0.5" ctrl="0.5"/></keyframe>
</mujoco>
"""


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(WAM_XML))


def _with_dummy_hand() -> mujoco.MjModel:
    arm = mujoco.MjSpec.from_file(str(WAM_XML))
    hand = mujoco.MjSpec.from_string(DUMMY_HAND)
    arm.attach(hand, site=arm.site("attachment_site"), prefix="hand/")
    return arm.compile()


def _halton(n: int, dim: int, skip: int = 20) -> np.ndarray:
    """First n points of the Halton sequence in [0, 1)^dim (radical inverse in the first dim primes)."""
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53][:dim]
    out = np.zeros((n, dim))
    for d, base in enumerate(primes):
        for i in range(n):
            f, r, k = 1.0, 0.0, i + skip
            while k > 0:
                f /= base
                r += f * (k % base)
                k //= base
            out[i, d] = r
    return out


def _warnings(d: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(d.warning) if w.number}


def _random_poses(model, n, seed):
    lo, hi = model.jnt_range[:7].T
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 7))


def test_compiles_with_expected_structure(model):
    assert (model.nq, model.nv, model.nu) == (7, 7, 7)
    assert [model.joint(i).name for i in range(model.njnt)] == JOINTS
    assert [model.actuator(i).name for i in range(model.nu)] == JOINTS
    assert all(model.actuator(j).trnid[0] == model.joint(j).id for j in JOINTS)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.timestep == pytest.approx(0.002)
    assert model.site("attachment_site").bodyid == model.body("link7").id


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_control_one_second_no_warnings(model, seed):
    """Menagerie's smoke test: 1 s of Halton noise across each actuator's ctrlrange."""
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    n = int(round(1.0 / model.opt.timestep))
    lo, hi = model.actuator_ctrlrange.T
    noise = _halton(n, model.nu, skip=20 + 1000 * seed)
    for k in range(n):
        d.ctrl[:] = lo + (hi - lo) * noise[k]
        mujoco.mj_step(model, d)
    assert _warnings(d) == {}, f"MuJoCo warnings: {_warnings(d)}"
    assert np.all(np.isfinite(d.qpos))


def test_joint_limits_are_hard_stops_minus_margin(model):
    np.testing.assert_allclose(model.jnt_range, HARD_STOPS + [MARGIN, -MARGIN], atol=1e-12)
    assert np.all(model.jnt_limited)
    np.testing.assert_allclose(model.actuator_ctrlrange, model.jnt_range, atol=1e-12)
    assert np.all(model.actuator_ctrllimited)


def test_drives_match_fact_sheet(model):
    np.testing.assert_allclose(model.dof_armature, ARMATURE)
    kp = model.actuator_gainprm[:, 0]
    np.testing.assert_allclose(kp, LIBBARRETT_KP)
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -kp)  # position servos
    np.testing.assert_allclose(model.actuator_forcerange, np.c_[-EFFORT, EFFORT])
    np.testing.assert_allclose(model.jnt_actfrcrange, np.c_[-EFFORT, EFFORT])
    assert np.all(model.jnt_actgravcomp)
    kv_total = -model.actuator_biasprm[:, 2] + model.dof_damping
    np.testing.assert_allclose(kv_total, TAU * kp, rtol=1e-9)


def test_masses_and_inertias_are_lb7_in_body_frames(model):
    moving = [model.body(f"link{i}").id for i in range(1, 8)]
    assert model.body_mass[moving].sum() == pytest.approx(19.46, abs=0.005)
    assert model.body("base").mass[0] == pytest.approx(9.97)
    for b, (mass, com, inertia) in zip(moving, dh.link_inertials()):
        assert model.body_mass[b] == pytest.approx(mass, rel=1e-12)
        np.testing.assert_allclose(model.body_ipos[b], com, atol=1e-12)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.body_iquat[b])
        R = R.reshape(3, 3)
        full = R @ np.diag(model.body_inertia[b]) @ R.T
        np.testing.assert_allclose(full, inertia, atol=1e-12)
        eig = np.linalg.eigvalsh(inertia)
        assert eig.min() > 0, f"link {b} inertia not positive definite"
        assert eig.max() <= eig.sum() - eig.max() + 1e-15, "triangle inequality"


def test_moving_links_are_gravity_compensated(model):
    for i in range(1, 8):
        assert model.body_gravcomp[model.body(f"link{i}").id] == 1.0


def _drift(model, q, seconds=1.0):
    d = mujoco.MjData(model)
    d.qpos[:7] = q
    d.ctrl[:7] = q
    mujoco.mj_forward(model, d)
    site = model.site("attachment_site").id
    start = d.site_xpos[site].copy()
    mujoco.mj_step(model, d, nstep=int(round(seconds / model.opt.timestep)))
    return np.linalg.norm(d.site_xpos[site] - start)


def test_arm_holds_still_under_gravity_compensation(model):
    """ctrl = qpos at rest: the flange moves < 1 mm in 1 s at random poses."""
    drifts = [_drift(model, q) for q in _random_poses(model, 10, seed=3)]
    assert max(drifts) < 1e-3, f"drifts [m]: {np.round(drifts, 6)}"


def test_without_gravity_compensation_the_arm_sags(model):
    """The check above can fail: with gravcomp off the servo alone leaves mm-scale sag."""
    m = mujoco.MjModel.from_xml_path(str(WAM_XML))
    m.body_gravcomp[:] = 0
    drifts = [_drift(m, q) for q in _random_poses(m, 10, seed=3)]
    assert max(drifts) > 1e-3


def _settle(m, q0, j, amp, tol=2e-3, horizon=1.0):
    d = mujoco.MjData(m)
    d.qpos[:7] = q0
    d.ctrl[:7] = q0
    mujoco.mj_forward(m, d)
    mujoco.mj_step(m, d, nstep=100)
    target = q0[j] + amp
    d.ctrl[j] = target
    n = int(round(horizon / m.opt.timestep))
    err = np.empty(n)
    for k in range(n):
        mujoco.mj_step(m, d)
        err[k] = d.qpos[j] - target
    outside = np.flatnonzero(np.abs(err) > tol)
    settle = (outside[-1] + 1) * m.opt.timestep if outside.size else 0.0
    overshoot = max(0.0, float(np.max(np.sign(amp) * err))) / abs(amp)
    return settle, overshoot


@pytest.mark.parametrize("loaded", [False, True], ids=["bare", "hand_1.2kg"])
def test_step_of_0p1_rad_settles_in_documented_time(model, loaded):
    m = _with_dummy_hand() if loaded else model
    home = model.key("home").qpos
    for j in range(7):
        for amp in (0.1, -0.1):
            settle, overshoot = _settle(m, home, j, amp)
            assert settle < SETTLE_TIME, f"j{j + 1} step {amp:+}: settled in {settle:.3f} s"
            assert overshoot < 0.12, f"j{j + 1} step {amp:+}: overshoot {overshoot:.0%}"


def test_uniform_lag_keeps_joint_path_and_feedforward_removes_lag(model):
    """Same kv/kp on every joint: a slow joint-space move lags by TAU but stays on its path; ctrl = q_d +
    TAU * qdot_d (README step 7) tracks it with no lag."""
    m = _with_dummy_hand()
    q0 = model.key("home").qpos.copy()
    q1 = q0 + np.array([0.4, -0.3, 0.3, -0.4, 0.5, -0.4, 0.6])
    T, dt = 2.0, m.opt.timestep
    t = np.arange(int(round(T / dt)) + 1) * dt
    s = t / T
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    dshape = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qd = q0 + np.outer(shape, q1 - q0)
    vd = np.outer(dshape, q1 - q0)
    results = {}
    for ff in (False, True):
        d = mujoco.MjData(m)
        d.qpos[:7] = q0
        d.ctrl[:7] = q0
        mujoco.mj_forward(m, d)
        lag, off_path = 0.0, 0.0
        for k in range(len(t)):
            d.ctrl[:7] = qd[k] + (TAU * vd[k] if ff else 0.0)
            mujoco.mj_step(m, d)
            q = d.qpos[:7]
            lag = max(lag, np.abs(q - qd[k]).max())
            u = np.clip(np.dot(q - q0, q1 - q0) / np.dot(q1 - q0, q1 - q0), 0, 1)
            off_path = max(off_path, np.abs(q - (q0 + u * (q1 - q0))).max())
        results[ff] = (lag, off_path)
    lag, off_path = results[False]
    assert lag > 0.01 and off_path < 2e-3, results
    lag_ff, _ = results[True]
    assert lag_ff < 2e-3, results


def test_home_and_rest_keyframes(model):
    d = mujoco.MjData(model)
    for name in ("home", "rest"):
        key = model.key(name)
        np.testing.assert_array_equal(key.qpos, key.ctrl)
        assert np.all(key.qpos >= model.jnt_range[:, 0]) and np.all(key.qpos <= model.jnt_range[:, 1])
        mujoco.mj_resetDataKeyframe(model, d, key.id)
        mujoco.mj_forward(model, d)
        assert d.ncon == 0, f"{name}: self-contact"
    # home: flange 0.557 m ahead of J1 and 0.58 m above the mount face, pointing straight down.
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    mujoco.mj_forward(model, d)
    site = model.site("attachment_site").id
    np.testing.assert_allclose(d.site_xpos[site], [0.557, 0.0, 0.580], atol=2e-3)
    assert d.site_xmat[site].reshape(3, 3)[:, 2] @ [0, 0, -1] > 0.9999


def test_no_self_contact_at_zero_and_excludes_present(model):
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    assert d.ncon == 0
    pairs = {tuple(sorted((model.body(model.exclude_signature[i] >> 16).name,
                           model.body(model.exclude_signature[i] & 0xFFFF).name))) for i in range(model.nexclude)}
    assert pairs == {("link1", "link3"), ("link4", "link6"), ("link5", "link7")}


def test_visual_and_collision_classes(model):
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.endswith("_visual"):
            assert model.geom_group[g] == 2 and model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0, name
        else:
            assert name.endswith("_collision"), name
            assert model.geom_group[g] == 3 and model.geom_contype[g] == 1, name


def test_a_hand_spec_attaches_at_the_flange():
    m = _with_dummy_hand()
    assert m.nq == 8 and m.nu == 8
    assert m.body("hand/palm").parentid[0] == m.body("link7").id
    assert [m.key(i).name for i in range(m.nkey)] == ["home", "rest", "hand/home"]
    assert m.body_mass[m.body("link1").id :].sum() == pytest.approx(19.46 + HAND_MASS + 0.01, abs=0.005)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    flange = d.site("attachment_site")
    # The hand's +z is the flange's +z: its palm site sits 0.08 m out along the flange axis.
    np.testing.assert_allclose(d.site("hand/palm").xpos, flange.xpos + 0.08 * flange.xmat.reshape(3, 3)[:, 2],
                               atol=1e-12)
    assert d.ncon == 0
