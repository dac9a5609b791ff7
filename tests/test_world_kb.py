"""The field world in the knowledge base: slot keys with a position, schema 2's position
block, migrating a schema-1 file, and the field world's bad input (one line, exit 2)."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from kbgrasp.cli import main
from kbgrasp.knife.dims import KnifeDims, PRESETS
from kbgrasp.knowledge.collection import Slot
from kbgrasp.knowledge.dbfile import KnowledgeBaseError
from kbgrasp.knowledge.store import KnowledgeBase, inspect, knife_position
from kbgrasp.sim.scene import Placement
from kbgrasp.tasks import Task

V1 = Path(__file__).parent / "data" / "kb_v1.sqlite"  # made by kbgrasp 03bb30b: collect --knife train-6 --yaws 0,90


def _rows(path: Path, sql: str) -> list[tuple]:
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return conn.execute(sql).fetchall()
    finally:
        conn.close()


def test_paper_keys_are_unchanged_and_field_keys_hold_the_position():
    knife = PRESETS["train-1"]
    assert Slot(knife, 30.0, Task.DELIVERY).key == "29.6,8.4,2.8|30|delivery"
    field = Slot(knife, 30.0, Task.DELIVERY, 0.712, -0.103, "field")
    assert field.key == "29.6,8.4,2.8|30|delivery|field@0.712,-0.103"
    assert Slot(knife, 30.0, Task.DELIVERY, 0.712, -0.1031, "field").key != field.key
    assert field.placement == Placement(knife, 30.0, x=0.712, y=-0.103, world="field")


def test_a_version_1_file_is_refused_naming_the_migration(tmp_path):
    db = tmp_path / "kb.sqlite"
    shutil.copy(V1, db)
    before = db.read_bytes()
    with pytest.raises(KnowledgeBaseError, match=r"schema version 1; .* run `kbgrasp kb migrate --db .*kb.sqlite`"):
        KnowledgeBase.open(db)
    assert db.read_bytes() == before


def test_migrate_keeps_everything_and_fills_the_paper_world(tmp_path, capsys):
    db = tmp_path / "kb.sqlite"
    shutil.copy(V1, db)
    attempts = _rows(db, "SELECT * FROM attempts ORDER BY slot_key, attempt")
    candidates = _rows(db, "SELECT * FROM candidates ORDER BY slot_key")
    slots = _rows(db, "SELECT * FROM slots ORDER BY slot_key")
    assert main(["kb", "migrate", "--db", str(db)]) == 0
    assert "from schema 1 to 2" in capsys.readouterr().out
    assert inspect(db).ok, inspect(db).problems
    new_attempts = _rows(db, "SELECT * FROM attempts ORDER BY slot_key, attempt")
    assert [a[:len(attempts[0])] for a in new_attempts] == attempts
    assert {a[len(attempts[0]):] for a in new_attempts} == {("{}",)}  # the machine: unknown
    new_slots = _rows(db, "SELECT * FROM slots ORDER BY slot_key")
    assert [s[:len(slots[0])] for s in new_slots] == slots
    assert {s[len(slots[0]):] for s in new_slots} == {("paper", 0.7, 0.0, "paper", 0)}
    new_candidates = _rows(db, "SELECT * FROM candidates ORDER BY slot_key")
    assert [c[:len(candidates[0])] for c in new_candidates] == candidates
    with KnowledgeBase.open(db, readonly=True) as kb:
        table = kb.candidates()
    assert len(table) == 4
    for knife, yaw, position in zip(table.knife, table.yaw_deg, table.position):
        expected = knife_position(Placement(KnifeDims(*knife), float(yaw)))
        np.testing.assert_array_equal(position, expected)
        assert position[0] > 0.5  # the knife stands ahead of the base
    # Again: nothing to do, one line, exit 2, the file unchanged.
    after = db.read_bytes()
    assert main(["kb", "migrate", "--db", str(db)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already has schema version 2" in err[0]
    assert db.read_bytes() == after


def test_migrate_refuses_what_is_not_a_version_1_knowledge_base(tmp_path, capsys):
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.close()
    before = other.read_bytes()
    assert main(["kb", "migrate", "--db", str(other)]) == 2
    assert "not a kbgrasp knowledge base" in capsys.readouterr().err
    assert other.read_bytes() == before


@pytest.mark.parametrize("argv, words", [
    (["collect", "--world", "moon"], "unknown world 'moon'"),
    (["collect", "--world", "field", "--at", "0.95,0", "--yaws", "0"], "outside the field world's reachable set"),
    (["collect", "--world", "field", "--at", "0.2,0.1", "--yaws", "0,90"], "outside the field world's reachable set"),
    (["collect", "--world", "field", "--yaws", "0"], "--yaws needs --at"),
    (["collect", "--at", "0.7,0", "--yaws", "0"], "is for --world field"),
    (["collect", "--world", "field", "--at", "0.7"], "is not X,Y in metres"),
])
def test_field_world_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, argv, words):
    db = tmp_path / "kb.sqlite"
    with pytest.raises(SystemExit) if "moon" in argv or "0.7" in argv[-1:] else _nothing() as _:
        status = main(argv + ["--db", str(db), "--quiet"])
        assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not db.exists() and list(tmp_path.iterdir()) == []


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_pose_variants():
    from kbgrasp.psi import pose_orientation, yaw_quat

    np.testing.assert_array_equal(pose_orientation(30.0, 0.7, 0.0, "psi"), yaw_quat(30.0))
    np.testing.assert_array_equal(pose_orientation(30.0, 0.7, 0.0, "bearing"), yaw_quat(30.0))  # the paper's spot
    x, y = 0.6 * np.cos(np.radians(30.0)), 0.6 * np.sin(np.radians(30.0))
    np.testing.assert_allclose(pose_orientation(30.0, x, y, "bearing"), yaw_quat(0.0), atol=1e-12)
    with pytest.raises(ValueError, match="unknown pose variant"):
        pose_orientation(0.0, 0.7, 0.0, "elevation")


def test_field_board_lies_on_the_table_and_always_collides():
    from kbgrasp.sim.scene import BOARD_GEOM, FIELD_BOARD_RAISE, board_frame, build_scene, place_knife

    knife = PRESETS["train-6"]
    field = build_scene(Placement(knife, 120.0, x=0.68, y=0.15, world="field"))
    frame = board_frame(field.pose)
    assert frame.centre[2] - frame.half[2] == pytest.approx(0.0)  # resting on the table top
    assert frame.top == pytest.approx(field.pose.foam_top - field.pose.slot_depth + FIELD_BOARD_RAISE)
    board = field.model.geom(BOARD_GEOM).id
    field.set_board_collision(False)
    assert field.model.geom_contype[board] != 0  # the field world's board never turns off
    # Beside the foam, beyond the face away from the robot, not under the knife.
    knife_xy = field.pose.pos[:2]
    assert np.linalg.norm(frame.offset) == pytest.approx(0.095)
    assert float(frame.offset[:2] @ -knife_xy) < 0  # away from the base along the face normal
    paper = place_knife(Placement(knife, 120.0))
    assert board_frame(paper).centre[2] > paper.foam_top  # the paper's board still hangs above the foam


def test_bearing_build_rows_turn_only_the_orientation_of_off_axis_knives():
    from kbgrasp.knowledge.store import CandidateTable
    from kbgrasp.planner.build import training_rows
    from kbgrasp.psi import PSI_WIDTH, SLICE_O, yaw_quat

    psi = np.zeros((2, PSI_WIDTH))
    psi[:, SLICE_O] = [yaw_quat(40.0), yaw_quat(40.0)]
    table = CandidateTable(psi, np.array(["delivery"] * 2), np.ones((2, 3)), np.array([40.0, 40.0]),
                           np.ones(2, dtype=np.int64), np.array(["a", "b"]), np.zeros((2, 3)),
                           np.array(["paper", "field"]), np.array([[0.7, 0.0], [0.0, 0.7]]))
    assert training_rows(table, "psi") is table.psi
    rows = training_rows(table, "bearing")
    np.testing.assert_array_equal(rows[0], psi[0])  # straight ahead: bearing 0, nothing changes
    np.testing.assert_allclose(rows[1, SLICE_O], yaw_quat(-50.0), atol=1e-12)  # bearing 90 deg
    np.testing.assert_array_equal(np.delete(rows[1], np.r_[SLICE_O]), np.delete(psi[1], np.r_[SLICE_O]))
