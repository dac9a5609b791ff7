"""Success per knife family in both worlds (issue 12): the two-world table's family rows, with
95 % Wilson intervals, the held-out family marked, and the paper world's cells (the field
world's family knives standing on the paper's spot)."""

from __future__ import annotations

import pytest

from kbgrasp.evaluation import experiments as evaluation
from kbgrasp.evaluation import worlds
from kbgrasp.evaluation.report import evaluation_tables, family_table
from kbgrasp.knife.dims import PRESETS
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.planner.replay import Query
from kbgrasp.tasks import Task


def _row(family, ok, stage=None, held_out=False):
    return {"family": family, "held_out_family": held_out, "success": ok, "failure_stage": None if ok else stage,
            "failure_reason": None if ok else "x", "name": "k", "task": "delivery"}


def test_family_rows_give_each_family_its_rate_interval_and_failures():
    rows = {evaluation.OURS: [_row("chef", True), _row("chef", False, "stroke"), _row("santoku", True, held_out=True)],
            evaluation.RANDOM: [_row("chef", False, "close")] * 5,
            evaluation.NEAREST: [_row("chef", True), _row("cleaver", False, "approach")]}
    fam = worlds.family_rows(rows)
    assert list(fam["ours"]) == ["chef", "santoku (held out)"]
    chef = fam["ours"]["chef"]
    assert (chef["successes"], chef["trials"], chef["failures_by_stage"]) == (1, 2, {"stroke": 1})
    assert chef["low"] < 0.5 < chef["high"]  # Wilson, not a point
    # pooled: every method but the random candidate
    assert fam["pooled"]["chef"]["trials"] == 3 and fam["pooled"]["cleaver"]["successes"] == 0
    paper = worlds.family_rows(rows, family_trials=[_row("chef", True)])
    assert paper["pooled"] is None and paper["ours"]["chef"]["trials"] == 1
    table = family_table({"paper": {"families": paper}, "field": {"families": fam}})
    assert table.splitlines()[0] == ("| knife family | paper world, ours (no updates) | field world, ours (no updates) "
                                     "| field world, every method but random, pooled |")
    assert "| santoku (held out) | - | 1/1 = " in table and "failures: stroke 1" in table
    assert family_table({"paper": {"comparison": {}}}) == ""


def test_paper_family_queries_stand_the_field_knives_on_the_paper_spot():
    from kbgrasp.evaluation.sizes import Sizes
    from kbgrasp.sim.scene import KNIFE_DISTANCE

    sizes = Sizes(field_placements=1, tasks=(Task.DELIVERY,))
    field = worlds.field_queries(sizes, 0)
    paper = worlds.paper_family_queries(sizes, 0)
    assert len(paper) == len(field) == 6  # 3 Table IV knives + 3 held-out santoku knives, one placement each
    for f, p in zip(field, paper):
        assert (p.placement.world, p.placement.x, p.placement.y) == ("paper", KNIFE_DISTANCE, 0.0)
        assert (p.knife, p.yaw_deg, p.placement.family, p.placement.shape_seed) == (
            f.knife, f.yaw_deg, f.placement.family, f.placement.shape_seed)
    assert sum(q.placement.family == "santoku" for q in paper) == 3


def test_two_worlds_carry_family_rows_with_the_paper_world_cell(tiny_kb, monkeypatch):
    """Both worlds on one knife each: the field world's trial is a chef's knife moved 10 cm to the
    left, the paper world's family cell the same knife on the paper's spot."""
    from kbgrasp.evaluation.sizes import Sizes
    from kbgrasp.sim.scene import Placement

    chef = Placement(PRESETS["train-3"], 90.0, y=0.1, world="field", family="chef", shape_seed=2**30 + 7)
    monkeypatch.setitem(worlds.SOURCES, "field", lambda sizes, seed: [Query.at(chef, Task.DELIVERY)])
    at_spot = Placement(chef.knife, chef.yaw_deg, family=chef.family, shape_seed=chef.shape_seed)
    monkeypatch.setattr(worlds, "paper_family_queries", lambda sizes, seed: [Query.at(at_spot, Task.DELIVERY)])
    sizes = Sizes(knives=(PRESETS["train-3"],), yaws=(0.0,), tasks=(Task.DELIVERY,), sweep_knives=0,
                  curve_orders=0, frictions=(), robust_stride=1, field_placements=1)
    # the paper world's robustness rows are not what this test is about
    monkeypatch.setattr(evaluation, "robust_queries", lambda sizes: [])
    monkeypatch.setattr(evaluation, "plan", _comparison_only(evaluation.plan))
    with KnowledgeBase.open(tiny_kb, readonly=True) as kb:
        result = evaluation.evaluate(kb, sizes, 0, None, progress=False, worlds=("paper", "field"))
    paper, field = result["worlds"]["paper"], result["worlds"]["field"]
    assert list(paper["families"]["ours"]) == ["chef"] and paper["families"]["ours"]["chef"]["trials"] == 1
    (row,) = paper["family_trials"]
    assert (row["x"], row["y"], row["family"]) == (0.7, 0.0, "chef")
    assert list(field["families"]["ours"]) == ["chef"] and field["families"]["pooled"]["chef"]["trials"] == 7  # 6 methods + 2 pose variants, random left out
    assert worlds.FAMILY_EXPERIMENT not in result["groups"].get("families", {})  # reported with the worlds only
    tables = evaluation_tables(result)
    assert "| knife family | paper world, ours (no updates) | field world, ours (no updates) |" in tables
    assert "stand on the paper's spot" in tables


def _comparison_only(plan):
    def only(*args, **kwargs):
        return [e for e in plan(*args, **kwargs) if e.group == "comparison"]
    return only


@pytest.mark.parametrize("name", ["chef", "santoku"])
def test_family_of_marks_the_held_out_family(name):
    held = name == "santoku"
    assert worlds.family_of({"family": name, "held_out_family": held}) == (f"{name} (held out)" if held else name)
