"""What the speed work promises: solver settings per stage and grip, the pinned yardstick,
and the demo's and evaluation's sizes (the quick default, --full)."""

from __future__ import annotations

import argparse

import pytest

from kbgrasp.evaluation.sizes import DEMO_FULL, DEMO_QUICK, FULL, QUICK
from kbgrasp.knife.dims import PRESETS
from kbgrasp.robot import yardstick
from kbgrasp.sim.scene import DEFAULT_PHYSICS, HELD_STAGES, Physics, Placement, build_scene


def test_noslip_follows_stage_and_grip():
    p = Physics(noslip_iterations=3, noslip_wrap=1, noslip_unheld=0)
    assert [p.noslip_for(s) for s in ("reach", "approach", "close")] == [0, 0, 0]
    assert {p.noslip_for(s, "pinch") for s in HELD_STAGES} == {3}
    assert {p.noslip_for(s, "wrap") for s in HELD_STAGES} == {1}
    same = Physics(noslip_iterations=2, noslip_wrap=None, noslip_unheld=None)  # None: one value everywhere
    assert {same.noslip_for(s, g) for s in HELD_STAGES | {"reach"} for g in ("pinch", "wrap")} == {2}


def test_entering_a_stage_sets_the_models_noslip():
    from kbgrasp.sim.execution import Simulation

    scene = build_scene(Placement(PRESETS["train-3"], 40.0), Physics(noslip_iterations=3, noslip_wrap=0,
                                                                      noslip_unheld=1))
    sim = Simulation(scene, grip="wrap")
    assert scene.model.opt.noslip_iterations == 1  # reach
    sim.stage = "lift"
    assert scene.model.opt.noslip_iterations == 0  # a held wrap
    pinch = Simulation(scene, grip="pinch")
    pinch.stage = "carry"
    assert scene.model.opt.noslip_iterations == 3


def test_default_physics_is_what_the_models_readme_states():
    assert DEFAULT_PHYSICS.timestep == 0.004
    assert (DEFAULT_PHYSICS.noslip_for("lift", "pinch"), DEFAULT_PHYSICS.noslip_for("lift", "wrap"),
            DEFAULT_PHYSICS.noslip_for("reach")) == (6, 0, 0)


def test_the_yardstick_refuses_a_changed_arm(tmp_path, monkeypatch):
    changed = tmp_path / "wam.xml"
    changed.write_text(yardstick.WAM_XML.read_text() + "<!-- edited -->\n")
    monkeypatch.setattr(yardstick, "WAM_XML", changed)
    with pytest.raises(yardstick.YardstickChanged, match="changed"):
        yardstick.bare_arm_steps_per_second(repeats=1)


def test_the_yardstick_measures_the_pinned_arm():
    assert yardstick.bare_arm_steps_per_second(repeats=1) > 1000


def test_sizes_quick_by_default_full_on_request():
    assert FULL.trials() == 3616  # docs/evaluation.md's table (8 methods: 6 + the two ablations)
    # both worlds: the pose variants (2) join the comparison in each; the field world's trials are the 3
    # Table IV knives and 3 held-out santoku knives x 36 placements x 2 tasks, run once more at the paper's spot
    field = (3 + 3) * 36 * 2
    assert FULL.trials(("paper", "field")) == 3616 + 2 * 216 + (8 + 2) * field + field
    assert QUICK.trials(("field",), planners=1) == (9 + 2) * (3 + 3) * 4 * 2
    assert QUICK.trials() < FULL.trials() / 10
    assert DEMO_FULL.collect_yaws == tuple(10.0 * i for i in range(36)) and DEMO_FULL.evaluation == FULL
    assert len(DEMO_QUICK.collect_yaws) * 12 == 144 and DEMO_QUICK.evaluation == QUICK
    # the field world's collection: 6 knives x 4 placements x 2 tasks = 48 slots by default, 432 under --full;
    # delta by leave-one-knife-out only under --full
    assert (DEMO_QUICK.field_placements, DEMO_FULL.field_placements) == (4, 36)
    assert DEMO_QUICK.validation_yaws == () and len(DEMO_FULL.validation_yaws) == 6


@pytest.mark.parametrize("full, expected", [(False, QUICK), (True, FULL)])
def test_evaluate_options_default_to_the_chosen_size(full, expected):
    from kbgrasp.cli import build_parser
    from kbgrasp.cli.evaluate import sizes_of

    args = build_parser().parse_args(["evaluate"] + (["--full"] if full else []))
    assert sizes_of(args) == expected
    args = build_parser().parse_args(["evaluate", "--sweep-knives", "3"] + (["--full"] if full else []))
    assert sizes_of(args).sweep_knives == 3 and sizes_of(args).yaws == expected.yaws


def test_demo_help_offers_full():
    from kbgrasp.cli import build_parser

    args = build_parser().parse_args(["demo", "--full"])
    assert isinstance(args, argparse.Namespace) and args.full
