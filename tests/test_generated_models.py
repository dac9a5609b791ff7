"""Generated model files (scripts/make_models.py) are fresh, and the arm+hand URDF has the
MJCF's kinematics in yourdfpy (tests/test_urdf_export.py loads it in Rerun)."""

import mujoco
import numpy as np
import pytest
import yourdfpy

from kbgrasp.paths import MODELS_DIR, SCENES_DIR
from kbgrasp.robot.spec import write_wam_bhand_xml
from kbgrasp.sim.scene import write_scene_xml
from kbgrasp.robot.urdf import build_urdf

WAM_BHAND_URDF = MODELS_DIR / "wam_bhand.urdf"


@pytest.mark.parametrize("writer, committed", [
    (write_wam_bhand_xml, MODELS_DIR / "wam_bhand.xml"),
    (write_scene_xml, SCENES_DIR / "knife_scene.xml"),
], ids=["wam_bhand.xml", "knife_scene.xml"])
def test_generated_mjcf_is_fresh(tmp_path, writer, committed):
    fresh = writer(tmp_path / committed.name)
    assert fresh.read_text() == committed.read_text(), "run scripts/make_models.py"


def test_wam_bhand_urdf_is_fresh():
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "wam_bhand.xml"))
    assert build_urdf(model, mesh_dir="wam_bhand_meshes").xml == WAM_BHAND_URDF.read_text()


def test_wam_bhand_urdf_fingertips_match_the_mjcf():
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "wam_bhand.xml"))
    data = mujoco.MjData(model)
    robot = yourdfpy.URDF.load(str(WAM_BHAND_URDF), build_scene_graph=True, load_meshes=False)
    rng = np.random.default_rng(1)
    for _ in range(10):
        cfg = {}
        for name in robot.actuated_joint_names:
            joint = model.joint(name)
            value = rng.uniform(*joint.range)
            cfg[name] = value
            data.qpos[joint.qposadr[0]] = value
        data.qpos[model.joint("hand/f2_spread").qposadr[0]] = data.qpos[model.joint("hand/f1_spread").qposadr[0]]
        mujoco.mj_kinematics(model, data)
        robot.update_cfg(cfg)
        for body in ("hand/f1_dist", "hand/f2_dist", "hand/f3_dist"):
            transform = robot.get_transform(body, robot.base_link)
            assert np.abs(transform[:3, 3] - data.body(body).xpos).max() < 1e-6
