#!/usr/bin/env bash
# Record one smoke trial, screenshot it mid-grasp in the headless Rerun viewer, render the
# same instant with MuJoCo from the same eye, and check that the viewer puts every body
# (hand and knife included) and the knife's mesh vertices where MuJoCo has them.
#   scripts/screenshot_rrd.sh [OUT_DIR]     # default docs/img
# Needs software Vulkan for the viewer: apt-get install -y mesa-vulkan-drivers libvulkan1
# Writes OUT_DIR/recording_viewer.png (whole viewer), recording_scene.png (its 3D view) and
# mujoco_scene.png, and prints the pose differences; exits 1 if they exceed 1e-5 m / rad.
source "$(dirname "$0")/_venv.sh"
cd "$ROOT"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
exec "$ROOT/.venv/bin/python" - "${1:-docs/img}" <<'PY'
import sys
import tempfile
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image

from kbgrasp.sim import protocols

from kbgrasp.recording.rerun import rerun as recording
from kbgrasp.sim.execution import TrialLog, execute
from kbgrasp.knife.dims import PRESETS
from kbgrasp.sim.scene import KNIFE_BODY, Placement, build_scene
from kbgrasp.sim.smoke import scripted_grasp
from kbgrasp.tasks import Task

TOLERANCE = 1e-5  # [m] and [rad]; the viewer holds float32 poses
out = Path(sys.argv[1])
out.mkdir(parents=True, exist_ok=True)

scene = build_scene(Placement(PRESETS["train-3"], 40.0))
log = TrialLog()
result = execute(scene, scripted_grasp(scene.pose, Task.TOOL_USE), protocols.smoke, log=log)
trial = "train-3/yaw040/tool-use/a1"
lift = [i for i, s in enumerate(log.stage) if s == "lift"]
i = lift[len(lift) // 2]  # mid-grasp: half way through the lift out of the foam
print(f"trial {trial}: {'success' if result.success else result.reason}; sample {i}, t = {log.time[i]:.3f} s")

model = scene.model
data = mujoco.MjData(model)
data.qpos[:] = log.qpos[i]
mujoco.mj_forward(model, data)
knife = model.body(KNIFE_BODY).id
visual = model.geom("knife/visual").id

with tempfile.TemporaryDirectory() as tmp:
    rrd = Path(tmp) / "trial.rrd"
    with recording.RrdWriter(rrd) as writer:
        writer.log_trial(trial, scene, log, result, {"knife": "train-3", "yaw_deg": 40.0, "task": "tool-use",
                                                       "attempt": 1})
    with recording.HeadlessViewer(rrd) as viewer:
        viewer.show(trial, log.time[i])
        poses = viewer.body_poses(trial, model)
        mesh = viewer.world_transforms([recording.geom_entity(trial, model, visual)])
        viewer.screenshot(out / "recording_viewer.png")
        viewer.screenshot(out / "recording_scene.png", view="scene")

worst_pos = max(np.linalg.norm(pose[:3, 3] - data.xpos[b]) for b, pose in poses.items())
worst_rot = max(np.linalg.norm(pose[:3, :3] - data.xmat[b].reshape(3, 3)) for b, pose in poses.items())
print(f"{len(poses)} moving bodies: worst position {worst_pos:.2e} m, worst rotation-matrix entry "
      f"difference {worst_rot:.2e}")
for name in (KNIFE_BODY, "hand/bhand"):
    b = model.body(name).id
    print(f"  {name}: viewer {np.round(poses[b][:3, 3], 5)} MuJoCo {np.round(data.xpos[b], 5)} m")
v0, nv = model.mesh_vertadr[model.geom_dataid[visual]], model.mesh_vertnum[model.geom_dataid[visual]]
verts = model.mesh_vert[v0:v0 + nv].astype(float)
world_mujoco = verts @ data.geom_xmat[visual].reshape(3, 3).T + data.geom_xpos[visual]
(pose,) = mesh.values()
world_viewer = verts @ pose[:3, :3].T + pose[:3, 3]
worst_vert = np.abs(world_viewer - world_mujoco).max()
print(f"knife mesh: {nv} vertices, worst vertex difference {worst_vert:.2e} m")

# MuJoCo's picture of the same instant from the eye of the blueprint's 3D view.
eye, target = np.array(recording.EYE_POSITION), np.array(recording.EYE_TARGET)
forward = (target - eye) / np.linalg.norm(target - eye)
camera = mujoco.MjvCamera()
camera.type = mujoco.mjtCamera.mjCAMERA_FREE
camera.lookat[:] = target
camera.distance = float(np.linalg.norm(target - eye))
camera.azimuth = float(np.degrees(np.arctan2(forward[1], forward[0])))
camera.elevation = float(np.degrees(np.arcsin(forward[2])))
with mujoco.Renderer(model, 720, 1280) as renderer:
    renderer.update_scene(data, camera)
    Image.fromarray(renderer.render()).save(out / "mujoco_scene.png")
print(f"wrote {', '.join(str(out / n) for n in ('recording_viewer.png', 'recording_scene.png', 'mujoco_scene.png'))}")
sys.exit(0 if max(worst_pos, worst_rot, worst_vert) < TOLERANCE else 1)
PY
