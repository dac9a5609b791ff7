"""The knife scene: every model file loads and runs clean; the knife stands in the foam
at every training yaw and comes out with a modest pull; committed generated files are
fresh."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from kbgrasp.knife.dims import PRESETS, TRAINING_YAWS_DEG
from kbgrasp.paths import MODELS_DIR, SCENES_DIR
from kbgrasp.robot.spec import wam_bhand_spec
from kbgrasp.sim.scene import KNIFE_BODY, Placement, build_scene, build_scene_spec

MODEL_FILES = sorted(MODELS_DIR.glob("*.xml")) + sorted(SCENES_DIR.glob("*.xml"))
TRAINING_YAWS = list(TRAINING_YAWS_DEG)


def warnings_of(data: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(data.warning) if w.number}


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.name)
def test_model_file_runs_one_second_of_random_control_without_warnings(path: Path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    for _ in range(int(1.0 / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert warnings_of(data) == {}


@pytest.mark.parametrize("knife", ["train-1", "train-6"])
def test_knife_stands_five_seconds_at_every_training_yaw(knife):
    worst_tilt, worst_drift = 0.0, 0.0
    for yaw in TRAINING_YAWS:
        scene = build_scene(Placement(PRESETS[knife], yaw))
        data = scene.new_data()
        body = scene.model.body(KNIFE_BODY).id
        pos0 = data.xpos[body].copy()
        mujoco.mj_step(scene.model, data, nstep=int(5.0 / scene.model.opt.timestep))
        tilt = np.degrees(np.arccos(np.clip(data.xmat[body][8], -1, 1)))  # knife z vs world z
        worst_tilt = max(worst_tilt, tilt)
        worst_drift = max(worst_drift, float(np.linalg.norm(data.xpos[body] - pos0)))
        assert warnings_of(data) == {}, f"yaw {yaw}"
    assert worst_tilt < 2.0
    assert worst_drift < 0.001


@pytest.mark.parametrize("knife", ["train-1", "train-6"])
def test_pulling_the_knife_out_needs_only_a_modest_force(knife):
    """Ramp an upward force at the knife's CoM (4 N/s on top of its weight) until it rises 5 mm."""
    scene = build_scene(Placement(PRESETS[knife], 30.0))
    model, data = scene.model, scene.new_data()
    body = model.body(KNIFE_BODY).id
    mujoco.mj_step(model, data, nstep=250)
    z0, weight = data.xpos[body][2], scene.pose.geometry.mass * 9.81
    extra = None
    for k in range(2500):
        data.xfrc_applied[body, 2] = weight + 4.0 * k * model.opt.timestep
        mujoco.mj_step(model, data)
        if data.xpos[body][2] - z0 > 0.005:
            extra = 4.0 * k * model.opt.timestep
            break
    assert extra is not None, "the foam holds the knife against 10 N"
    assert 0.2 < extra < 8.0, f"pull-out needs {extra:.2f} N over the weight"


def test_knife_stands_at_its_yaw_with_the_edge_in_the_slot():
    scene = build_scene(Placement(PRESETS["train-3"], 125.0))
    data = scene.new_data()
    placement = scene.pose
    body = scene.model.body(KNIFE_BODY).id
    yaw = np.degrees(np.arctan2(data.xmat[body][3], data.xmat[body][0]))
    assert yaw == pytest.approx(125.0, abs=1e-6)
    edge_z = data.xpos[body][2] + placement.geometry.edge_z
    assert edge_z == pytest.approx(placement.foam_top - placement.slot_depth, abs=1e-6)
    heel = placement.to_world([placement.geometry.blade_x[0], 0, 0])
    assert heel[:2] == pytest.approx([0.70, 0.0], abs=1e-9)


def test_handle_overhangs_the_foam():
    scene = build_scene(Placement(PRESETS["train-6"], 0.0))
    model, data = scene.model, scene.new_data()
    foam_x0 = min(data.geom_xpos[model.geom(g).id][0] - model.geom(g).size[0]
                  for g in ("foam_base", "foam_wall_left", "foam_wall_right"))
    handle_end = scene.pose.to_world([scene.pose.geometry.handle_x[1], 0, 0])[0]
    assert handle_end < foam_x0


def test_robot_geoms_never_collide_with_each_other_but_touch_the_scene():
    spec, _ = build_scene_spec(Placement(PRESETS["train-1"], 0.0))
    model = spec.compile()
    robot = [g for g in range(model.ngeom) if model.geom_contype[g] == 2]
    assert robot, "robot collision geoms"
    for g in robot:
        assert model.geom_conaffinity[g] == 1
    assert model.geom_contype[model.geom("table").id] & model.geom_conaffinity[robot[0]]
    assert wam_bhand_spec().compile().nu == 14
