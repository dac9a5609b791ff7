"""Rerun recordings: real trials logged, the .rrd read back, every value checked against
MuJoCo (a replay of the logged qpos) or the TrialLog it came from."""

import time
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from kbgrasp.sim import protocols

from kbgrasp.recording import rerun as recording
from kbgrasp.sim.execution import TrialLog, execute
from kbgrasp.sim.grasp import Grasp
from kbgrasp.knife.dims import PRESETS
from kbgrasp.robot.spec import ARM_JOINTS, HAND_PREFIX, arm_qpos_adr
from kbgrasp.sim.scene import KNIFE_BODY, Placement, build_scene
from kbgrasp.sim.smoke import scripted_grasp
from kbgrasp.tasks import Task
from conftest import require

HOLD = "train-3/yaw040/tool-use/a1"  # a smoke grasp that holds
MISS = "train-1/yaw000/delivery/a1"  # a grasp 15 cm above the blade: fails at close


@pytest.fixture(scope="module", autouse=True)
def strict():
    rr.set_strict_mode(True)  # a logging mistake raises instead of warning
    yield
    rr.set_strict_mode(False)


def _run(knife: str, yaw: float, task: Task, lift: float = 0.0):
    scene = build_scene(Placement(PRESETS[knife], yaw))
    grasp = scripted_grasp(scene.pose, task)
    if lift:
        grasp = Grasp(grasp.finger_q0, grasp.finger_speed, (grasp.palm_pos[0], 0.0, grasp.palm_pos[2] + lift),
                      grasp.palm_quat, grasp.strain_target)
    log = TrialLog()
    result = execute(scene, grasp, protocols.smoke, log=log)
    return scene, log, result, {"knife": knife, "yaw_deg": yaw, "task": task.value, "attempt": 1}


@pytest.fixture(scope="module")
def trials():
    return {HOLD: _run("train-3", 40.0, Task.TOOL_USE), MISS: _run("train-1", 0.0, Task.DELIVERY, lift=0.15)}


@pytest.fixture(scope="module")
def rrd(trials, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "trials.rrd"
    costs = []
    with recording.RrdWriter(path) as writer:
        for trial_id, trial in trials.items():
            start = time.perf_counter()
            writer.log_trial(trial_id, *trial)
            costs.append(time.perf_counter() - start)
    return path, costs


@pytest.fixture(scope="module")
def chunks(rrd):
    return RrdReader(rrd[0]).stream().to_chunks()


def rows(chunks, entity: str, column: str, timeline: str | None = None) -> tuple[np.ndarray, list]:
    """(times [ns], values per row) of ``column`` on ``entity``, over all its chunks in time order."""
    times, values = [], []
    for chunk in chunks:
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if column not in batch.schema.names:
            continue
        if timeline is None:
            assert chunk.is_static, f"{entity}: expected static data"
            times += [0] * batch.num_rows
        else:
            times += batch.column(timeline).cast(pa.int64()).to_numpy().tolist()
        values += batch.column(column).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[i] for i in order]


def replay(model: mujoco.MjModel, qpos: np.ndarray) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    return data


def test_logging_is_cheap(rrd):
    _, costs = rrd
    assert max(costs) < 0.5, f"log_trial took {costs} s"


def test_the_file_holds_one_recording_with_a_timeline_per_trial(rrd, trials):
    reader = RrdReader(rrd[0])
    assert [r.recording_id for r in reader.recordings()] == ["trials"]
    assert len(reader.blueprints()) == 1, "the default blueprint is in the file"
    assert recording.recorded_trials(rrd[0]) == list(trials)


def test_body_translations_are_mujocos_pose_of_the_logged_qpos(chunks, trials):
    scene, log, _, _ = trials[HOLD]
    model = scene.model
    knife = model.body(KNIFE_BODY).id
    times, translations = rows(chunks, recording.body_entity(HOLD, model, knife), "Transform3D:translation", HOLD)
    assert len(translations) == len(log.qpos)
    assert np.abs(times - np.asarray(log.time) * 1e9).max() <= 1, "one row per sample, at its sim time"
    lifted = log.stage.index("hold") + 10  # the knife is in the hand, out of the foam
    for k in (0, lifted, len(log.qpos) - 1):
        data = replay(model, log.qpos[k])
        assert np.allclose(translations[k][0], data.xpos[knife], atol=1e-6, rtol=0)
    start, end = np.array(translations[0][0]), np.array(translations[-1][0])
    assert end[2] - start[2] > 0.1, "the logged knife rose with the lift"


def test_quaternions_are_mujocos_wxyz_reordered_to_xyzw(chunks, trials):
    scene, log, _, _ = trials[HOLD]
    model = scene.model
    k = len(log.qpos) // 2
    data = replay(model, log.qpos[k])
    checked = 0
    for body in recording.moving_bodies(model):
        _, quats = rows(chunks, recording.body_entity(HOLD, model, body), "Transform3D:quaternion", HOLD)
        w, x, y, z = data.xquat[body]
        assert np.allclose(quats[k][0], [x, y, z, w], atol=1e-6, rtol=0), model.body(body).name
        _, trans = rows(chunks, recording.body_entity(HOLD, model, body), "Transform3D:translation", HOLD)
        assert np.allclose(trans[k][0], data.xpos[body], atol=1e-6, rtol=0), model.body(body).name
        checked += 1
    assert checked == 17  # the arm's 7 links, the hand's 9 bodies, the knife


def test_knife_mesh_is_mujocos_recentred_mesh_at_mujocos_geom_pose(chunks, trials):
    scene, log, _, _ = trials[HOLD]
    model = scene.model
    geom = model.geom("knife/visual").id
    mesh = model.geom_dataid[geom]
    path = recording.geom_entity(HOLD, model, geom)
    _, verts = rows(chunks, path, "Mesh3D:vertex_positions", HOLD)
    _, faces = rows(chunks, path, "Mesh3D:triangle_indices", HOLD)
    assert len(verts) == 1, "the mesh is logged once"
    verts = np.array(verts[0])
    assert len(verts) == model.mesh_vertnum[mesh]
    assert len(faces[0]) == model.mesh_facenum[mesh]
    # Body pose (per sample) x geom pose (logged with the mesh) must put each vertex where MuJoCo has it.
    _, geom_t = rows(chunks, path, "Transform3D:translation", HOLD)
    _, geom_q = rows(chunks, path, "Transform3D:quaternion", HOLD)
    body_path = recording.body_entity(HOLD, model, model.geom_bodyid[geom])
    _, body_t = rows(chunks, body_path, "Transform3D:translation", HOLD)
    _, body_q = rows(chunks, body_path, "Transform3D:quaternion", HOLD)
    k = log.stage.index("lift") + 20
    data = replay(model, log.qpos[k])
    local = verts @ _mat(geom_q[0][0]).T + geom_t[0][0]
    world = local @ _mat(body_q[k][0]).T + body_t[k][0]
    expected = verts @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]
    assert np.abs(world - expected).max() < 1e-6


def _mat(xyzw) -> np.ndarray:
    x, y, z, w = xyzw
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.array([w, x, y, z], dtype=float))
    return mat.reshape(3, 3)


def test_every_visual_geom_is_drawn_with_its_size_and_colour(chunks, trials):
    scene, _, _, _ = trials[HOLD]
    model = scene.model
    geoms = recording.visual_geoms(model)
    drawn = {chunk.entity_path for chunk in chunks if HOLD in chunk.timeline_names and any(
        name.split(":")[0] in ("Boxes3D", "Capsules3D", "Cylinders3D", "Ellipsoids3D", "Mesh3D")
        for name in chunk.to_record_batch().schema.names)}
    # MuJoCo's viewer shows groups 0-2 by default; group 3 holds the collision boxes and pads.
    shown = [g for g in range(model.ngeom) if model.geom_group[g] < 3]
    assert drawn == {recording.geom_entity(HOLD, model, g) for g in shown} and len(drawn) == len(geoms) > 25
    kinds = {mujoco.mjtGeom.mjGEOM_BOX: "Boxes3D", mujoco.mjtGeom.mjGEOM_CAPSULE: "Capsules3D",
             mujoco.mjtGeom.mjGEOM_CYLINDER: "Cylinders3D", mujoco.mjtGeom.mjGEOM_MESH: "Mesh3D",
             mujoco.mjtGeom.mjGEOM_PLANE: "Mesh3D"}
    for g in geoms:
        kind = kinds[mujoco.mjtGeom(model.geom_type[g])]
        path = recording.geom_entity(HOLD, model, g)
        colour = "albedo_factor" if kind == "Mesh3D" else "colors"
        _, rgba = rows(chunks, path, f"{kind}:{colour}", HOLD)
        assert len(rgba) == 1, model.geom(g).name
        expected = (recording.geom_rgba(model, g) * 255).round().astype(np.uint32)
        assert rgba[0][0] == int.from_bytes(bytes(expected.astype(np.uint8)), "big"), model.geom(g).name
        if kind == "Boxes3D":
            _, half = rows(chunks, path, "Boxes3D:half_sizes", HOLD)
            assert np.allclose(half[0][0], model.geom_size[g], atol=1e-7)
        if kind == "Capsules3D":
            _, length = rows(chunks, path, "Capsules3D:lengths", HOLD)
            assert np.isclose(length[0][0], 2 * model.geom_size[g][1], atol=1e-7)
    # The arm's visuals take their colour from their material, as MuJoCo draws them.
    link = model.geom("link2_visual").id
    assert model.geom_matid[link] >= 0
    assert np.allclose(recording.geom_rgba(model, link), model.mat_rgba[model.geom_matid[link]])


def test_joints_and_strain_series_are_the_logged_values(chunks, trials):
    scene, log, _, _ = trials[HOLD]
    model = scene.model
    _, strain = rows(chunks, f"{recording.STRAIN}/{recording.part(HOLD)}", "Scalars:scalars", HOLD)
    assert np.array_equal(np.array(strain), np.array(log.strain))
    assert np.array(strain).max() > 0.05, "the gauges read the squeeze"
    _, arm = rows(chunks, f"{recording.ARM}/{recording.part(HOLD)}", "Scalars:scalars", HOLD)
    assert np.array_equal(np.array(arm), np.array(log.qpos)[:, arm_qpos_adr(model)])
    _, names = rows(chunks, f"{recording.ARM}/{recording.part(HOLD)}", "SeriesLines:names")
    assert names == [list(ARM_JOINTS)]
    _, fingers = rows(chunks, f"{recording.FINGERS}/{recording.part(HOLD)}", "Scalars:scalars", HOLD)
    inner = model.joint(HAND_PREFIX + "f1_inner").qposadr[0]
    _, names = rows(chunks, f"{recording.FINGERS}/{recording.part(HOLD)}", "SeriesLines:names")
    column = names[0].index("f1_inner")
    assert np.array_equal(np.array(fingers)[:, column], np.array(log.qpos)[:, inner])


def test_contacts_are_the_logged_contacts(chunks, trials):
    _, log, _, _ = trials[HOLD]
    path = f"{recording.WORLD}/{recording.part(HOLD)}/contacts"
    _, positions = rows(chunks, path, "Points3D:positions", HOLD)
    _, classes = rows(chunks, path, "Points3D:class_ids", HOLD)
    assert [len(p) for p in positions] == [len(c) for c in log.contacts]
    k = max(range(len(log.contacts)), key=lambda i: len(log.contacts[i]))
    assert np.allclose(positions[k], [c[3] for c in log.contacts[k]], atol=1e-6)
    _, context = rows(chunks, path, "AnnotationContext:context")
    labels = {c["class_id"]: c["class_description"]["info"]["label"] for c in context[0][0]}
    assert [labels[i] for i in classes[k]] == [f"{part} - {other}" for part, other, _, _ in log.contacts[k]]
    _, force = rows(chunks, f"{recording.FORCE}/{recording.part(HOLD)}", "Scalars:scalars", HOLD)
    on_hand = sum(f for _, other, f, _ in log.contacts[k] if other.startswith(HAND_PREFIX))
    assert np.isclose(force[k][0], on_hand) and force[k][0] > 1.0


def test_stages_and_outcome_are_annotated(chunks, trials):
    _, log, result, _ = trials[HOLD]
    times, stages = rows(chunks, f"{recording.EVENTS}/{recording.part(HOLD)}/stage", "TextLog:text", HOLD)
    stages = [s[0] for s in stages]
    assert stages == ["reach", "approach", "close", "lift", "hold"]
    assert times[stages.index("lift")] == pytest.approx(log.time[log.stage.index("lift")] * 1e9, abs=1)
    _, outcome = rows(chunks, f"{recording.EVENTS}/{recording.part(HOLD)}/result", "TextLog:text", HOLD)
    assert result.success and outcome == [["success"]]
    _, miss = rows(chunks, f"{recording.EVENTS}/{recording.part(MISS)}/result", "TextLog:text", MISS)
    _, level = rows(chunks, f"{recording.EVENTS}/{recording.part(MISS)}/result", "TextLog:level", MISS)
    assert miss[0][0].startswith("failed at close:") and "does not touch" in miss[0][0]
    assert level == [["ERROR"]]
    _, doc = rows(chunks, f"{recording.INFO}/{recording.part(HOLD)}", "TextDocument:text", HOLD)
    assert "| yaw_deg | 40 |" in doc[0][0] and "| task | tool-use |" in doc[0][0] and "## lift" in doc[0][0]


def test_trials_stay_apart(chunks, trials):
    """Each trial draws only on its own timeline, under its own entity paths."""
    other = {HOLD: MISS, MISS: HOLD}
    temporal = [chunk for chunk in chunks if not chunk.is_static]
    assert {t for chunk in temporal for t in chunk.timeline_names} == set(trials)
    for chunk in temporal:
        (timeline,) = chunk.timeline_names  # never both trials, never log_time
        path = chunk.entity_path
        assert f"/{recording.part(timeline)}" in path and recording.part(other[timeline]) not in path, path
    hold, miss = (trials[t][0].model for t in (HOLD, MISS))
    _, a = rows(chunks, recording.body_entity(HOLD, hold, hold.body(KNIFE_BODY).id), "Transform3D:translation", HOLD)
    _, b = rows(chunks, recording.body_entity(MISS, miss, miss.body(KNIFE_BODY).id), "Transform3D:translation", MISS)
    assert len(a) == len(trials[HOLD][1].time) and len(b) == len(trials[MISS][1].time) and len(a) != len(b)
    assert not np.allclose(a[0], b[0], atol=1e-3), "different knives at different yaws"


def test_a_resumed_run_appends_and_refuses_a_trial_twice(trials, tmp_path):
    path = tmp_path / "run.rrd"
    with recording.RrdWriter(path) as writer:
        writer.log_trial(HOLD, *trials[HOLD])
    with recording.RrdWriter(path, append=True) as writer:
        with pytest.raises(ValueError, match="already in"):
            writer.log_trial(HOLD, *trials[HOLD])
        writer.log_trial(MISS, *trials[MISS])
    reader = RrdReader(path)
    assert [r.recording_id for r in reader.recordings()] == ["run"]
    assert len(reader.blueprints()) == 1
    assert recording.recorded_trials(path) == [HOLD, MISS]
    assert not list(tmp_path.glob("*.new")) and not list(tmp_path.glob("*.merging"))


def test_bad_input_is_refused(trials, tmp_path):
    scene, _, result, info = trials[HOLD]
    with pytest.raises(FileNotFoundError, match="does not exist"):
        recording.RrdWriter(tmp_path / "missing" / "x.rrd")
    with recording.RrdWriter(tmp_path / "x.rrd") as writer, pytest.raises(ValueError, match="no samples"):
        writer.log_trial("empty", scene, TrialLog(), result, info)


def _software_vulkan() -> bool:
    return any(Path("/usr/share/vulkan/icd.d").glob("lvp_icd*.json")) or any(
        Path("/etc/vulkan/icd.d").glob("*.json"))


def _listening(port: int) -> set[str]:
    """The local addresses (hex, as /proc/net/tcp* write them) listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            address, hex_port = fields[1].rsplit(":", 1)
            if fields[3] == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                found.add(address)
    return found


def test_the_viewer_draws_hand_and_knife_where_mujoco_has_them(rrd, trials, tmp_path):
    from kbgrasp.recording.viewer import free_port

    require(_software_vulkan(), "a Vulkan driver (apt-get install mesa-vulkan-drivers libvulkan1)")
    scene, log, _, _ = trials[HOLD]
    model = scene.model
    k = log.stage.index("lift") + 20
    data = replay(model, log.qpos[k])
    port = free_port()
    with recording.HeadlessViewer(rrd[0], port=port) as viewer:
        assert _listening(port) == {"0100007F"}, "the viewer must listen on 127.0.0.1 only"
        viewer.show(HOLD, log.time[k])
        poses = viewer.body_poses(HOLD, model)
        png = viewer.screenshot(tmp_path / "scene.png", view="scene")
    for name in (KNIFE_BODY, "hand/bhand", "hand/f1_dist", "link4"):
        b = model.body(name).id
        assert np.allclose(poses[b][:3, 3], data.xpos[b], atol=1e-5), name
        assert np.allclose(poses[b][:3, :3], data.xmat[b].reshape(3, 3), atol=1e-5), name
    assert png.stat().st_size > 10_000
