"""What a robot that saw the knife knows (issue 13 item 3): a camera replay learns the perceived
query and G in the perceived knife's frame; a knowledge base says which perception collected
it and each camera attempt says so; camera updates are counted apart. And the camera's
evaluation tables per world (item 2)."""

from __future__ import annotations

import shutil

import numpy as np

from kbgrasp.knife.dims import PRESETS
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.perception import Perceived
from kbgrasp.planner.replay import Query, grasp_in_frame, replay
from kbgrasp.psi import SLICE_D, SLICE_G, SLICE_O, yaw_quat
from kbgrasp.sim.grasp import Grasp
from kbgrasp.sim.scene import Placement, place_knife
from kbgrasp.sim.smoke import scripted_grasp
from kbgrasp.tasks import Task


def _frame(yaw_deg: float, pos) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    return np.array(pos, float), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_a_grasp_moved_into_another_frame_keeps_the_palms_world_pose():
    g = scripted_grasp(place_knife(Placement(PRESETS["train-1"], 40.0)), Task.DELIVERY).as_vector()
    true_pos, true_rot = _frame(40.0, (0.7, 0.02, 0.07))
    seen_pos, seen_rot = _frame(41.5, (0.703, 0.018, 0.071))
    moved = grasp_in_frame(g, true_pos, true_rot, seen_pos, seen_rot)
    a, b = Grasp.from_vector(g), Grasp.from_vector(moved)
    np.testing.assert_allclose(seen_pos + seen_rot @ b.palm_pos, true_pos + true_rot @ a.palm_pos, atol=1e-12)
    np.testing.assert_allclose(seen_rot @ b.palm_rotation, true_rot @ a.palm_rotation, atol=1e-9)
    assert not np.allclose(moved[6:9], g[6:9])  # the palm's position in the frame did change
    np.testing.assert_allclose(moved[:6], g[:6])  # fingers and gauges did not
    np.testing.assert_allclose(grasp_in_frame(moved, seen_pos, seen_rot, true_pos, true_rot), g, atol=1e-9)


class Learning:
    """A planner that grasps with the scripted grasp and keeps what it hears."""

    def __init__(self) -> None:
        self.heard: list = []

    def plan(self, request):
        from kbgrasp.planner.interface import Choice

        told = Placement(PRESETS["train-1"], request.pose.yaw_deg)
        return Choice(scripted_grasp(place_knife(told), request.task).as_vector(), 0)

    def update(self, outcomes) -> None:
        self.heard += list(outcomes)


def test_a_camera_replay_learns_what_the_robot_saw():
    planner = Learning()
    (trial,) = replay(planner, [Query(PRESETS["train-1"], 40.0, Task.DELIVERY)], camera_seed=5)
    assert trial.result.success, trial.result.reason
    (outcome,) = planner.heard
    seen = outcome.request.observation
    assert isinstance(seen, Perceived)
    candidate = outcome.candidate()
    np.testing.assert_allclose(candidate[SLICE_D], seen.dims.as_cm)  # the perceived dims, not the true
    assert not np.allclose(candidate[SLICE_D], PRESETS["train-1"].as_cm)
    np.testing.assert_allclose(candidate[SLICE_O], yaw_quat(seen.yaw_deg), atol=1e-12)
    np.testing.assert_allclose(trial.psi, candidate)  # the trial's psi is the same candidate
    # G: the palm in the perceived knife's frame (the same world pose as in the true frame).
    from kbgrasp.sim.scene import build_scene

    scene = build_scene(Query(PRESETS["train-1"], 40.0, Task.DELIVERY).placement)
    in_true = grasp_in_frame(candidate[SLICE_G], *seen.pose(), scene.pose.pos, scene.pose.rotation)
    g_seen, g_true = Grasp.from_vector(candidate[SLICE_G]), Grasp.from_vector(in_true)
    palm_world = np.asarray(seen.center) + seen.rotation() @ g_seen.palm_pos
    np.testing.assert_allclose(palm_world, scene.pose.pos + scene.pose.rotation @ g_true.palm_pos, atol=1e-12)


def test_an_oracle_replay_learns_the_true_query_as_before():
    planner = Learning()
    (trial,) = replay(planner, [Query(PRESETS["train-1"], 40.0, Task.DELIVERY)])
    candidate = planner.heard[0].candidate()
    np.testing.assert_allclose(candidate[SLICE_D], PRESETS["train-1"].as_cm)
    np.testing.assert_allclose(candidate[SLICE_G], trial.result.measured_grasp)


def test_the_knowledge_base_records_the_perception_that_collected_it(tmp_path, tiny_kb):
    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)
    with KnowledgeBase.open(db) as kb:
        before = kb.meta()
        kb.note_perception("oracle")  # the oracle writes nothing new: old files read the same
        assert kb.meta() == before and kb.perception_mode() == "oracle"
        kb.note_perception("camera")
        assert kb.perception_mode() == "oracle+camera"
    fresh = tmp_path / "camera.sqlite"
    with KnowledgeBase.open(fresh, create=True) as kb:
        kb.note_perception("camera")
        assert kb.perception_mode() == "camera"
        kb.note_perception("camera")
        assert kb.meta()["perception"] == "camera"
        kb.note_perception("oracle")
        assert kb.perception_mode() == "oracle+camera"


def test_a_camera_attempt_says_what_it_acted_on():
    from kbgrasp.knowledge.collection import Slot, collect_slot

    slot = Slot.of(Placement(PRESETS["train-1"], 40.0), Task.DELIVERY)
    seen = collect_slot(slot, 0, max_attempts=1, camera=True)
    truth = collect_slot(slot, 0, max_attempts=1)
    row = seen.attempts[0].result.metrics["perception"]
    assert row["mode"] == "camera" and row["true"]["yaw_deg"] == 40.0 and row["perceived"] is not None
    assert "perception" not in truth.attempts[0].result.metrics


def test_camera_updates_are_counted_apart(tmp_path, tiny_kb):
    from kbgrasp.planner.learner import KnowledgeBaseLearner

    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)
    with KnowledgeBase.open(db) as kb:
        name = kb.codebook_names()[0]
        codebook, _ = kb.load_codebook(name)
        psi = np.asarray(kb.candidates().psi[0], float)
        KnowledgeBaseLearner(kb, name, "camera")(codebook, [psi])
        KnowledgeBaseLearner(kb, name)(codebook, [psi])
        _, params = kb.load_codebook(name)
    assert params["updates"] == 2 and params["updates_by_perception"] == {"camera": 1}


def test_the_camera_tables_show_each_world():
    from kbgrasp.evaluation.report import perception_section

    rate = {"successes": 1, "trials": 2, "rate": 0.5, "low": 0.1, "high": 0.9}
    err = {"length_mm": 1.0, "width_mm": -2.0, "thickness_mm": 0.5, "position_mm": 3.0, "yaw_deg": 0.4}
    dist = {"queries": 1, "perceived": 1, "flips": 0,
            **{k: {"median": abs(v), "p95": abs(v), "worst": abs(v)} for k, v in err.items()}}

    def block(world):
        return {"world": world, "methods": {"m": {"oracle": rate, "camera": rate}}, "errors": dist,
                "perception_failures": 0, "failure_by_yaw_error": [], "failure_by_position_error": [],
                "per_trial": [{"knife": [29.2, 6.7, 1.7], "yaw_deg": 90.0, "task": "delivery",
                               "x": 0.61 if world == "field" else None, "y": 0.2 if world == "field" else None,
                               "error": err, "failure": None, "methods": 2, "camera_successes": 1,
                               "oracle_successes": 2}],
                "cost": {"trials_per_mode": 2, "wall_s": {"oracle": 1.0, "camera": 1.2}, "camera_over_oracle": 1.2}}

    text = "\n".join(perception_section({"perception": {**block("paper"),
                                                        "worlds": {"paper": block("paper"), "field": block("field")}}}))
    assert "(paper world)" in text and "(field world)" in text
    assert "| 29.2,6.7,1.7 | 90 | delivery | 0.61, 0.20 | +1.0, -2.0, +0.5 | 3.0 | +0.4 | 1/2 | 2/2 |" in text
    assert "| 29.2,6.7,1.7 | 90 | delivery | - |" in text
