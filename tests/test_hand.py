"""BarrettHand: datasheet behaviour of the model plus its controller.

The hand is fixed 0.5 m above the world origin, palm up, gravity on. Obstacles are
static geoms; contact with them is measured with mj_contactForce.
"""

import mujoco
import numpy as np
import pytest

from kbgrasp.robot.hand import INNER_MAX, BarrettHandController, FingerState
from kbgrasp.paths import MODELS_DIR

DT = 0.002
HAND_Z = 0.5


# A thin rod parallel to x that F3's proximal link meets at about 1 rad.
ROD = dict(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.008, 0.03, 0],
           pos=[0, 0.06, HAND_Z + 0.125], quat=[0.7071068, 0, 0.7071068, 0])


def bench(obstacle: dict | None = None, sphere: list[float] | None = None):
    """The hand palm-up at HAND_Z, an optional static obstacle and a 1 cm sphere."""
    spec = mujoco.MjSpec()
    spec.option.timestep = DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    hand = mujoco.MjSpec.from_file(str(MODELS_DIR / "barrett_hand.xml"))
    spec.worldbody.add_frame(pos=[0, 0, HAND_Z]).attach_body(hand.body("bhand"), "hand/", "")
    if obstacle is not None:
        spec.worldbody.add_geom(name="obstacle", contype=1, conaffinity=3, **obstacle)
    if sphere is not None:
        spec.worldbody.add_geom(name="sphere", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0],
                                pos=sphere, contype=1, conaffinity=3)
    model = spec.compile()
    data = mujoco.MjData(model)
    return model, data, BarrettHandController(model, "hand/")


def run_close(model, data, hand, speeds, strain_targets=(1.0, 1.0, 1.0), seconds=1.5):
    hand.preshape(data, 0.0, [0.0, 0.0, 0.0])
    hand.close(speeds, strain_targets)
    trace = []
    for _ in range(int(seconds / DT)):
        hand.update(data, DT)
        mujoco.mj_step(model, data)
        trace.append((data.time, hand.inner_angles(data), hand.outer_angles(data)))
    return trace


def contact_normal_force(model, data, geom_name: str) -> float:
    gid = model.geom(geom_name).id
    total, wrench = 0.0, np.zeros(6)
    for i in range(data.ncon):
        if gid in (data.contact[i].geom1, data.contact[i].geom2):
            mujoco.mj_contactForce(model, data, i, wrench)
            total += wrench[0]
    return total


def test_hand_mass_matches_datasheet():
    model, _, _ = bench()
    assert model.body("hand/bhand").subtreemass == pytest.approx(1.20, abs=0.01)


def test_free_closing_couples_distal_at_one_third_and_takes_about_one_second():
    model, data, hand = bench()
    trace = run_close(model, data, hand, [2.44] * 3)
    t = np.array([x[0] for x in trace])
    q_in = np.array([x[1] for x in trace])
    q_out = np.array([x[2] for x in trace])
    moving = (q_in[:, 0] > 0.3) & (q_in[:, 0] < 2.2)
    slope = np.polyfit(q_in[moving, 0], q_out[moving, 0], 1)[0]
    assert slope == pytest.approx(1 / 3, abs=0.01)
    t_close = t[np.argmax(q_in[:, 0] >= 0.95 * INNER_MAX)]
    assert 0.9 <= t_close <= 1.2
    assert all(w.number == 0 for w in data.warning)


def test_breakaway_when_the_proximal_link_is_blocked():
    model, data, hand = bench(ROD)
    trace = run_close(model, data, hand, [0.0, 0.0, 2.44])
    q_in = np.array([x[1][2] for x in trace])
    q_out = np.array([x[2][2] for x in trace])
    broke = int(np.argmax(np.abs(3 * q_out - q_in) > 0.03))  # the RCPRG breakaway flag
    assert broke > 0
    assert np.ptp(q_in[broke:]) < 0.02, "the inner link stops after breakaway"
    assert q_out[-1] - q_in[-1] / 3 > 0.3, "the distal link keeps closing"
    assert hand.states()["f3"] is FingerState.HELD


def test_fingertip_force_is_about_fifteen_newtons():
    plate = dict(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.06, 0.005], pos=[0, 0.14, HAND_Z + 0.15])
    model, data, hand = bench(plate)
    run_close(model, data, hand, [0.0, 0.0, 2.44])
    force = contact_normal_force(model, data, "obstacle")
    assert 12.0 <= force <= 20.0


def test_strain_gauge_reading_rises_with_squeeze():
    # F3 breaks away on ROD, then its distal pad squeezes a sphere until the gauge reads
    # the target: a harder squeeze must read higher and push harder.
    readings, forces = [], []
    for target in (0.15, 0.3, 0.45, 0.6):
        model, data, hand = bench(ROD, sphere=[0, 0.0513, HAND_Z + 0.1441])
        run_close(model, data, hand, [0.0, 0.0, 2.44], strain_targets=(1.0, 1.0, target))
        readings.append(hand.strain(data)[2])
        forces.append(contact_normal_force(model, data, "sphere"))
    assert readings == pytest.approx([0.15, 0.3, 0.45, 0.6], abs=0.03)
    assert np.all(np.diff(forces) > 3.0)
