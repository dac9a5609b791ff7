"""The position weight's validation split (kbgrasp.evaluation.pose_weight): held-out training
placements, never a Table IV knife; each distinct (placement, task, G) executed once; the
best weight, ties to the smaller."""

from __future__ import annotations

import numpy as np

from kbgrasp import psi as layout
from kbgrasp.evaluation import pose_weight
from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES
from kbgrasp.knowledge.store import CandidateTable
from kbgrasp.planner.replay import ReplayTrial
from kbgrasp.sim.execution import TrialResult
from kbgrasp.tasks import Task


def _field_table(placements):
    rng = np.random.default_rng(1)
    rows, tasks, knives, yaws, xy = [], [], [], [], []
    for p in placements:
        for task in Task:
            g = rng.normal(0, 0.5, layout.GRASP_WIDTH)
            g[layout.HAND_QUAT_IN_G] /= np.linalg.norm(g[layout.HAND_QUAT_IN_G])
            rows.append(np.concatenate([layout.task_code(task), p.knife.as_cm, layout.yaw_quat(p.yaw_deg), g]))
            tasks.append(task.value)
            knives.append(p.knife.as_cm)
            yaws.append(p.yaw_deg)
            xy.append((p.x, p.y))
    n = len(rows)
    return CandidateTable(np.array(rows), np.array(tasks), np.array(knives), np.array(yaws),
                          np.ones(n, dtype=np.int64), np.array([str(i) for i in range(n)]), np.zeros((n, 3)),
                          np.array(["field"] * n), np.array(xy, dtype=float))


def test_the_split_holds_out_training_placements_and_weights_are_compared_on_them(monkeypatch):
    from kbgrasp.world import training_placements

    drawn = training_placements(0, [PRESETS[k] for k in TRAINING_KNIVES], 2)
    table = _field_table(drawn)
    kept, held = pose_weight.validation_split(table, 0, 2, folds=2, fold=0)
    assert len(held) == 6 and len(kept) == len(table) - 12  # one placement of each Table III knife, both tasks
    assert {p.knife for p in held} == {PRESETS[k] for k in TRAINING_KNIVES}  # never a Table IV knife
    held_xy = {(p.x, p.y) for p in held}
    assert not any((x, y) in held_xy for x, y in kept.axis_xy)

    executed = []

    def fake(job):  # success when the chosen G came from a candidate of the same knife
        query, grasp = job[0], job[1]
        executed.append((query, grasp.tobytes()))
        same = any(np.allclose(grasp, r[layout.SLICE_G]) for r, k in zip(table.psi, table.knife)
                   if tuple(k) == query.knife.as_cm)
        result = TrialResult(same, "done" if same else "close", "", {}, {}, 1.0, 0.01, 0.0, None)
        return ReplayTrial(query, -1, grasp, result, None)

    monkeypatch.setattr(pose_weight, "_execute_job", fake)
    out = pose_weight.validate_weights(table, 0, 2, weights=(0.0, 1.0, 50.0), folds=2)
    assert out["queries"] == 12 and set(out["weights"]) == {0.0, 1.0, 50.0}
    assert out["executed"] == len(executed) == len(set(executed)) <= 3 * 12  # each distinct trial once
    best = max(r["successes"] for r in out["weights"].values())
    assert out["best"] == min(w for w, r in out["weights"].items() if r["successes"] == best)
    r0 = out["weights"][0.0]
    assert r0["low"] <= r0["rate"] <= r0["high"]
