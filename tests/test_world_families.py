"""The field world's knife families: collection draws a family and a shape seed per
placement (never the held-out family), evaluation holds out shape seeds and the family."""

from __future__ import annotations

import numpy as np

from kbgrasp.knife.dims import PRESETS, KnifeDims
from kbgrasp.knife.families import FAMILIES, HELD_OUT_FAMILY, compatible_families
from kbgrasp.knowledge.collection import Slot
from kbgrasp.knowledge.keys import slot_key
from kbgrasp.tasks import Task
from kbgrasp.world import draw_shape, evaluation_placements, placement_record, training_placements
from kbgrasp.world.reach import BOX_HIGH_CM, BOX_LOW_CM, feasible
from kbgrasp.world.sampling import EVALUATION_SHAPE_SEEDS, PAPER_SHAPE, TRAINING_SHAPE_SEEDS


def _training(seed: int = 0):
    return training_placements(seed, check_knife=False)


def test_training_never_draws_the_held_out_family_and_fits_the_dims():
    placements = _training()
    families = {p.family for p in placements}
    assert HELD_OUT_FAMILY not in families
    assert {"cleaver", "chef", "utility", "bread"} <= families  # every training family the Table III dims allow
    for p in placements:
        assert p.family in compatible_families(p.knife), p
        assert TRAINING_SHAPE_SEEDS[0] <= p.shape_seed < TRAINING_SHAPE_SEEDS[1]
    # train-3 (29.6 x 5.1 x 2.1) allows chef and santoku: with santoku held out it is always a chef
    assert {p.family for p in placements if p.knife == PRESETS["train-3"]} == {"chef"}
    assert len({(p.family, p.shape_seed) for p in placements}) == len(placements)  # a new knife each placement


def test_training_shapes_are_seeded_and_per_knife():
    a = _training(0)
    assert a == _training(0)
    assert [(p.family, p.shape_seed) for p in a] != [(p.family, p.shape_seed) for p in _training(1)]
    one = training_placements(0, [PRESETS["train-4"]], check_knife=False)
    assert one == [p for p in a if p.knife == PRESETS["train-4"]]
    # the paper shape on request: the same poses as before the families came
    paper = training_placements(0, [PRESETS["train-4"]], check_knife=False, families=False)
    assert {p.family for p in paper} == {"paper"} and [(p.x, p.y, p.yaw_deg) for p in paper] == \
        [(p.x, p.y, p.yaw_deg) for p in one]


def test_a_knife_no_training_family_allows_keeps_the_paper_shape():
    gap = KnifeDims(28.0, 6.0, 2.0)  # between the families' widths (5.6-6.5 cm)
    assert compatible_families(gap) == []
    rng = np.random.default_rng(0)
    assert draw_shape(rng, gap) == PAPER_SHAPE
    assert draw_shape(np.random.default_rng(0), PRESETS["train-3"])[0] == "chef"
    assert {p.family for p in training_placements(2, [gap], per_knife=4, check_knife=False)} == {"paper"}


def test_evaluation_holds_out_the_family_and_the_shape_seeds():
    training = _training()
    seen = {p.shape_seed for p in training}
    held = evaluation_placements(0, per_knife=6, random_inside=3, random_beyond=2, check_knife=False)
    families = {p.family for p in held}
    assert HELD_OUT_FAMILY in families
    santoku = [p for p in held if p.family == HELD_OUT_FAMILY]
    assert len(santoku) == 3 * 6
    spec = FAMILIES[HELD_OUT_FAMILY]
    for p in santoku:
        assert spec.allows(p.knife)
        assert all(lo <= v <= hi for lo, v, hi in zip(BOX_LOW_CM, p.knife.as_cm, BOX_HIGH_CM))
    for p in held:
        if p.family == "paper":
            assert p.shape_seed == 0
            continue
        assert p.family in compatible_families(p.knife)
        assert EVALUATION_SHAPE_SEEDS[0] <= p.shape_seed < EVALUATION_SHAPE_SEEDS[1]
        assert p.shape_seed not in seen
        if p.family != HELD_OUT_FAMILY:  # the held-out family only on its own knives
            assert p.knife not in {s.knife for s in santoku}
    assert held == evaluation_placements(0, per_knife=6, random_inside=3, random_beyond=2, check_knife=False)
    record = placement_record(santoku[0])
    assert record["family"] == HELD_OUT_FAMILY and record["held_out_family"] is True
    assert record["shape_seed"] == santoku[0].shape_seed and record["world"] == "field"
    assert evaluation_placements(0, per_knife=2, check_knife=False, families=False)[0].family == "paper"


def test_keys_carry_the_shape_only_for_a_family_knife():
    knife = PRESETS["train-1"]
    assert Slot(knife, 30.0, Task.DELIVERY).key == "29.6,8.4,2.8|30|delivery"
    assert slot_key(knife.as_cm, 30.0, "delivery", shape=("paper", 0)) == "29.6,8.4,2.8|30|delivery"
    field = Slot(knife, 30.0, Task.DELIVERY, 0.712, -0.103, "field")
    assert field.key == "29.6,8.4,2.8|30|delivery|field@0.712,-0.103"
    shaped = Slot(knife, 30.0, Task.DELIVERY, 0.712, -0.103, "field", "cleaver", 17)
    assert shaped.key == "29.6,8.4,2.8|30|delivery|field@0.712,-0.103|shape@cleaver,17"
    assert Slot(knife, 30.0, Task.DELIVERY, 0.712, -0.103, "field", "cleaver", 18).key != shaped.key
    assert shaped.placement.family == "cleaver" and shaped.placement.shape_seed == 17
    p = _training()[0]
    slot = Slot.of(p, Task.TOOL_USE)
    assert (slot.family, slot.shape_seed) == (p.family, p.shape_seed) and slot.placement == p


def test_handed_out_family_placements_are_feasible_for_their_own_knife():
    placements = training_placements(5, [PRESETS["train-4"], PRESETS["train-6"]], per_knife=2) + \
        evaluation_placements(5, [], per_knife=2, held_out=1)
    assert {p.family for p in placements} - {"paper"}
    assert all(feasible(p) for p in placements)


def test_the_store_keeps_the_shape_and_check_recomputes_its_key(tmp_path):
    import sqlite3

    from kbgrasp.knowledge.collection import Attempt, SlotOutcome, candidate_psi
    from kbgrasp.knowledge.store import KnowledgeBase, inspect
    from kbgrasp.sim.execution import TrialResult

    slot = Slot.of(_training()[0], Task.DELIVERY)
    assert slot.family == "cleaver"
    result = TrialResult(success=True, stage="done", reason="", metrics={}, warnings={}, sim_time=1.0,
                         wall_time=0.1, step_time=0.1, measured_grasp=np.zeros(16))
    outcome = SlotOutcome(slot, 0, [Attempt(0, np.zeros(16), result)], candidate_psi(slot, np.zeros(16)))
    path = tmp_path / "kb.sqlite"
    with KnowledgeBase.open(path, create=True) as kb:
        kb.record_slot(outcome, max_attempts=3)
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT slot_key, family, shape_seed FROM slots").fetchall() == \
        [(slot.key, slot.family, slot.shape_seed)]
    assert inspect(path).consistency.startswith("ok")
    conn.execute("UPDATE slots SET shape_seed = shape_seed + 1")  # the key no longer says the stored knife
    conn.commit()
    conn.close()
    assert inspect(path).consistency == "FAILED"
