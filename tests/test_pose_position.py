"""The pose variant "position" (``kbgrasp build --pose position``): psi^O is the yaw quaternion
followed by the knife's (x, y) on the table times a weight [1/m]; eq 1 (layer 3) and eq 13 add
the weighted position's squared distance to the quaternion chord's (docs/paper-notes.md)."""

from __future__ import annotations

import numpy as np
import pytest

from kbgrasp import psi as layout
from kbgrasp.cli import main
from kbgrasp.knife.dims import PRESETS
from kbgrasp.knowledge.store import CandidateTable
from kbgrasp.planner.build import NetworkParameters, training_rows
from kbgrasp.planner.interface import Choice, Outcome, Pose, Request
from kbgrasp.planner.ours import CodebookPlanner
from kbgrasp.tasks import Task


def _table(positions, seed=3):
    """Candidates of 2 training knives x 12 yaws x 2 tasks x the given (x, y), random G."""
    rng = np.random.default_rng(seed)
    rows, tasks, knives, yaws, xy = [], [], [], [], []
    for name in ("train-1", "train-6"):
        for x, y in positions:
            for yaw in range(0, 360, 30):
                for task in Task:
                    g = rng.normal(0, 0.5, layout.GRASP_WIDTH)
                    g[layout.HAND_QUAT_IN_G] /= np.linalg.norm(g[layout.HAND_QUAT_IN_G])
                    rows.append(np.concatenate([layout.task_code(task), PRESETS[name].as_cm,
                                                layout.yaw_quat(yaw), g]))
                    tasks.append(task.value)
                    knives.append(PRESETS[name].as_cm)
                    yaws.append(float(yaw))
                    xy.append((x, y))
    n = len(rows)
    return CandidateTable(np.array(rows), np.array(tasks), np.array(knives), np.array(yaws),
                          np.ones(n, dtype=np.int64), np.array([str(i) for i in range(n)]),
                          np.zeros((n, 3)), np.array(["field"] * n), np.array(xy, dtype=float))


def test_position_rows_append_the_weighted_position_to_the_orientation():
    o = layout.pose_orientation(30.0, 0.6, -0.2, "position", weight=3.0)
    np.testing.assert_allclose(o, np.r_[layout.yaw_quat(30.0), 1.8, -0.6], atol=1e-12)
    table = _table([(0.6, -0.2)])
    rows = training_rows(table, "position", weight=3.0)
    assert rows.shape == (len(table), layout.PSI_POSITION_WIDTH) == (len(table), 26)
    np.testing.assert_array_equal(rows[:, :layout.SLICE_O.stop], table.psi[:, :layout.SLICE_O.stop])
    np.testing.assert_allclose(rows[:, layout.SLICE_O_POSITION][:, 4:], [[1.8, -0.6]] * len(table))
    np.testing.assert_array_equal(rows[:, layout.SLICE_G_POSITION], table.psi[:, layout.SLICE_G])
    with pytest.raises(ValueError, match="unknown pose variant"):
        layout.pose_orientation(0.0, 0.7, 0.0, "elevation")


def test_in_the_paper_world_position_selects_the_codes_psi_selects():
    """Every knife at (0.70, 0): the position columns are one constant, so the network and eq 13
    see the same distances and every query gets the same grasp."""
    table = _table([(0.70, 0.0)])
    plain = CodebookPlanner(learn=False).fit(table)
    placed = CodebookPlanner(learn=False, pose="position").fit(table)
    assert placed.codebook_.width == 26 and plain.codebook_.n_codes == placed.codebook_.n_codes
    for name in ("train-1", "train-3", "train-6"):
        for yaw in np.arange(5.0, 360.0, 37.0):
            for task in Task:
                r = Request(task, PRESETS[name].as_cm, Pose(0.70, 0.0, float(yaw)))
                np.testing.assert_array_equal(plain.plan(r).grasp, placed.plan(r).grasp)


def test_the_position_weight_decides_between_a_near_place_and_a_near_yaw():
    """Two placements 0.4 m apart; a query at the first one's place with the second one's yaw
    (+20 deg off the first's): without weight the yaw wins, with a large one the place."""
    near, far = (0.55, -0.25), (0.55, 0.15)
    table = _table([near, far])
    # the query stands at ``near`` at yaw 20: the candidates at ``near`` (yaw 0 or 30) are 10-20 deg
    # off; so are those at ``far``; the weight tells them apart by place
    q = Request(Task.DELIVERY, PRESETS["train-1"].as_cm, Pose(*near, 20.0))
    for weight, place in ((20.0, near), (0.0, None)):
        planner = CodebookPlanner(params=NetworkParameters(grasp_delta=(1e-3, 1e-4)), learn=False,
                                  pose="position", weight=weight).fit(table)
        code = planner.plan(q).choice_id
        members = planner.codebook_.X[planner.codebook_.members(code)]
        xy = members[:, layout.SLICE_O_POSITION][:, 4:] / max(weight, 1e-12)
        if place is not None:
            np.testing.assert_allclose(xy, [place] * len(xy), atol=1e-9)
    # eq 13 directly: the cost of a code is the dims term + chord + weighted position distance
    cb = CodebookPlanner(learn=False, pose="position", weight=5.0).fit(table).codebook_
    o = layout.pose_orientation(20.0, *near, "position", weight=5.0)
    _, cost = cb._query_costs(Task.DELIVERY, PRESETS["train-1"].as_cm, o)
    codes = cb.codes[cb._by_task[cb._costs(np.zeros(1), np.zeros(3), o)[0]]]
    d = codes[:, layout.SLICE_D] - PRESETS["train-1"].as_cm
    oc = codes[:, layout.SLICE_O_POSITION]
    expect = (d ** 2).sum(1) + 2 - 2 * np.abs(oc[:, :4] @ o[:4]) + ((oc[:, 4:] - o[4:]) ** 2).sum(1)
    np.testing.assert_allclose(cost, expect, atol=1e-6)


def test_a_position_planner_learns_its_candidates_with_the_position():
    table = _table([(0.6, 0.3)])
    planner = CodebookPlanner(pose="position", weight=2.0).fit(table)
    learned = []
    planner.learner = lambda cb, candidates: learned.extend(candidates) or cb
    r = Request(Task.TOOL_USE, PRESETS["train-6"].as_cm, Pose(0.62, -0.1, 45.0))
    g = table.psi[1, layout.SLICE_G]
    planner.update([Outcome(r, Choice(g, 0), True, None, None, g)])
    np.testing.assert_allclose(learned[0][layout.SLICE_O_POSITION], np.r_[layout.yaw_quat(45.0), 1.24, -0.2])
    np.testing.assert_array_equal(learned[0][layout.SLICE_G_POSITION], g)


def test_build_pose_position_stores_and_replays_with_its_layout(tiny_kb, tmp_path):
    import shutil

    from kbgrasp.knowledge.store import KnowledgeBase

    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)
    assert main(["build", "--db", str(db), "--pose", "position", "--name", "placed"]) == 0
    with KnowledgeBase.open(db) as kb:
        codebook, params = kb.load_built_codebook("placed")
    assert codebook.width == 26 and params["pose"] == "position"
    assert params["position_weight"] == layout.POSITION_WEIGHT
    planner = CodebookPlanner.prefit(codebook, learn=False, params=params)
    assert planner.pose == "position"
    planner.plan(Request(Task.DELIVERY, PRESETS["train-3"].as_cm, Pose(0.70, 0.0, 10.0)))


def test_an_unknown_pose_is_one_line_and_exit_2(tiny_kb, tmp_path, capsys):
    import shutil

    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)
    before = db.read_bytes()
    try:
        code = main(["build", "--db", str(db), "--pose", "elevation"])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "elevation" in err[0]
    assert db.read_bytes() == before
