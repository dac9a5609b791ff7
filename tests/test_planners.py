"""The planner interface: what a planner is told, returns and hears back; every method of the
evaluation behind it; loading a user's planner (``--planner``) and refusing what is not one."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from kbgrasp import psi as layout
from kbgrasp.cli import main
from kbgrasp.errors import UserError
from kbgrasp.knife.dims import PRESETS
from kbgrasp.knowledge.collection import Slot, candidate_psi
from kbgrasp.knowledge.store import CandidateTable
from kbgrasp.planner import baselines, interface, replay as replay_module
from kbgrasp.planner.interface import Choice, Outcome, Planner, Pose, Request
from kbgrasp.planner.ours import CodebookPlanner
from kbgrasp.planner.replay import Query, request_of
from kbgrasp.sim.execution import TrialResult
from kbgrasp.tasks import Task

ROOT = Path(__file__).resolve().parents[1]


def _run(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.fixture(scope="module")
def table():
    """Candidates of 3 training knives x 12 yaws x 2 tasks with random grasp numbers."""
    rng = np.random.default_rng(5)
    rows, tasks, knives, yaws = [], [], [], []
    for name in ("train-1", "train-3", "train-6"):
        for yaw in range(0, 360, 30):
            for task in Task:
                g = rng.normal(0, 0.5, layout.GRASP_WIDTH)
                g[layout.HAND_QUAT_IN_G] /= np.linalg.norm(g[layout.HAND_QUAT_IN_G])
                rows.append(np.concatenate([layout.task_code(task), PRESETS[name].as_cm, layout.yaw_quat(yaw), g]))
                tasks.append(task.value)
                knives.append(PRESETS[name].as_cm)
                yaws.append(float(yaw))
    n = len(rows)
    return CandidateTable(np.array(rows), np.array(tasks), np.array(knives), np.array(yaws),
                          np.ones(n, dtype=np.int64), np.array([str(i) for i in range(n)]))


# -- what a planner is told and hears back ----------------------------------------------------------


def test_request_carries_the_observable_pose_only():
    from kbgrasp.sim.scene import Placement

    q = Query.at(Placement(PRESETS["novel-1"], 40.0, x=0.6, y=-0.2, family="chef", shape_seed=7), Task.TOOL_USE)
    r = request_of(q)
    assert r == Request(Task.TOOL_USE, PRESETS["novel-1"].as_cm, Pose(0.6, -0.2, 40.0))
    assert r.observation is None
    assert not any("family" in f or "seed" in f for f in (*vars(r), *vars(r.pose)))
    np.testing.assert_array_equal(r.pose.quat, q.placement.quat)
    assert (q.placement.x, q.placement.y, q.placement.family) == (0.6, -0.2, "chef")
    assert Query(q.knife, q.yaw_deg, q.task).placement == Placement(q.knife, 40.0)  # the paper's spot
    seen = q.perceived(PRESETS["novel-2"], 43.0)
    assert request_of(seen).pose == Pose(0.6, -0.2, 43.0) and request_of(seen).dims_cm == PRESETS["novel-2"].as_cm


def test_outcome_candidate_is_the_collection_psi_bit_for_bit():
    q = Query(PRESETS["novel-2"], 130.0, Task.DELIVERY)
    g = np.random.default_rng(0).normal(size=16)
    outcome = Outcome(request_of(q), Choice(g, 3), True, None, None, g)
    np.testing.assert_array_equal(outcome.candidate(), candidate_psi(Slot(q.knife, q.yaw_deg, q.task), g))


def test_every_method_is_a_planner_and_only_ours_with_updates_learns(table):
    from kbgrasp.som import Codebook
    from kbgrasp.planner.build import NetworkParameters

    codebook = NetworkParameters().network().fit(table.psi).codebook_
    per_task = baselines.codes_per_task(codebook)
    planners = [baselines.NearestCandidatePlanner(), baselines.NearestYawPlanner(), baselines.NearestDimsPlanner(),
                baselines.KMeansPlanner(per_task, random_state=0), baselines.KMedoidsPlanner(per_task, random_state=0),
                baselines.RandomCandidatePlanner(random_state=0), CodebookPlanner(codebook, learn=False),
                CodebookPlanner(codebook)]
    request = request_of(Query(PRESETS["novel-3"], 75.0, Task.TOOL_USE))
    for p in planners:
        assert isinstance(p, Planner) and p.fit(table) is p
        choice = p.plan(request)
        assert choice.grasp.shape == (16,) and isinstance(choice.choice_id, int)
    assert [p.learns for p in planners] == [False] * 7 + [True]
    # ours selects as the codebook does, on a copy: the caller's codebook never changes
    ours = planners[-1]
    assert ours.plan(request).choice_id == codebook.select(request.task, request.dims_cm, request.pose.quat)
    before = codebook.to_bytes()
    g = ours.plan(request).grasp
    ours.update([Outcome(request, Choice(g, 0), True, None, None, g)])
    assert codebook.to_bytes() == before and ours.codebook_.to_bytes() != before
    assert isinstance(Codebook.from_bytes(before, codebook.layout), Codebook)


def test_ablations_ignore_what_they_are_named_for(table):
    yaw_only = baselines.NearestYawPlanner().fit(table)
    dims_only = baselines.NearestDimsPlanner().fit(table)
    for knife in ("novel-1", "novel-2", "train-6"):
        for yaw in (0.0, 60.0, 210.0):
            r = request_of(Query(PRESETS[knife], yaw, Task.DELIVERY))
            i = yaw_only.plan(r).choice_id
            assert table.yaw_deg[i] == yaw and table.task[i] == "delivery"
            assert i == yaw_only.plan(request_of(Query(PRESETS["train-1"], yaw, Task.DELIVERY))).choice_id
            j = dims_only.plan(r).choice_id
            assert j == dims_only.plan(request_of(Query(PRESETS[knife], yaw + 95.0, Task.DELIVERY))).choice_id
    r = request_of(Query(PRESETS["train-3"], 95.0, Task.TOOL_USE))
    assert tuple(table.knife[dims_only.plan(r).choice_id]) == PRESETS["train-3"].as_cm
    # eq 13 in full agrees with the nearest-candidate baseline bit for bit
    full = baselines.FlatCodebook(table.psi)
    assert full.select(r.task, r.dims_cm, r.pose.quat) == baselines.nearest_candidate(table).select(
        r.task, r.dims_cm, r.pose.quat)


class Recorder(Planner):
    """Returns the first candidate's G and records every round it hears back."""

    def __init__(self) -> None:
        self.rounds: list[list[Outcome]] = []

    def plan(self, request):
        return Choice(np.arange(16.0) + 1, f"r{len(self.rounds)}")

    def update(self, outcomes):
        self.rounds.append(list(outcomes))


def test_replay_tells_each_round_of_8_in_order_before_the_next(monkeypatch):
    def fake_run(jobs, executor):
        out = []
        for query, grasp, code, physics, record in jobs:
            ok = int(query.yaw_deg) % 3 == 0
            result = TrialResult(ok, "hold" if not ok else "done", "slipped" if not ok else "", {}, {}, 0.0, 0.0, 0.0,
                                 grasp if ok else None)
            out.append(replay_module.ReplayTrial(query, code, grasp, result, None))
        return out

    monkeypatch.setattr(replay_module, "_run", fake_run)
    queries = [Query(PRESETS["novel-1"], float(y), Task.DELIVERY) for y in range(19)]
    planner = Recorder()
    trials = list(replay_module.replay(planner, queries))
    assert [len(r) for r in planner.rounds] == [8, 8, 3]
    assert [t.code for t in trials] == ["r0"] * 8 + ["r1"] * 8 + ["r2"] * 3
    told = [o for r in planner.rounds for o in r]
    assert [o.request.pose.yaw_deg for o in told] == [float(y) for y in range(19)]
    assert [o.success for o in told] == [y % 3 == 0 for y in range(19)]
    assert all(o.stage == "hold" for o in told if not o.success)


# -- a user's planner: loading, checking, refusing --------------------------------------------------


@pytest.fixture
def user_modules(tmp_path, monkeypatch):
    (tmp_path / "userplanners.py").write_text(textwrap.dedent('''
        import numpy as np
        from kbgrasp.planner.interface import Choice, Planner

        class Good(Planner):
            def plan(self, request):
                return Choice(np.ones(16), 0)

        class Seeded:
            def __init__(self, random_state=0):
                self.random_state = random_state
            def fit(self, table):
                return self
            def plan(self, request):
                return np.ones(16)
            def update(self, outcomes):
                pass

        class NoPlan(Planner):
            pass

        class NoUpdate:
            def fit(self, table):
                return self
            def plan(self, request):
                return None

        class ReturnsNone(Planner):
            def plan(self, request):
                return None

        class BadInit(Planner):
            def __init__(self):
                raise RuntimeError("no model file")
            def plan(self, request):
                return None

        not_a_class = 3
    '''))
    (tmp_path / "brokenplanner.py").write_text("import numpy as np\nraise ImportError('needs torch')\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))
    yield tmp_path
    for name in ("userplanners", "brokenplanner"):
        sys.modules.pop(name, None)


def test_user_planner_classes_load_from_the_current_directory(user_modules):
    good = interface.load_planner_class("userplanners:Good")
    assert interface.make_planner(good, 5, "x").plan(None).grasp.shape == (16,)
    seeded = interface.make_planner(interface.load_planner_class("userplanners:Seeded"), 5, "x")
    assert seeded.random_state == 5
    user = interface.UserPlanner(seeded, "userplanners:Seeded").fit(None)
    assert user.plan(None).grasp.shape == (16,) and user.learns
    assert not list(user_modules.glob("__pycache__"))  # nothing written while importing


@pytest.mark.parametrize("spec, expect", [
    ("userplanners", "must be package.module:Class"),
    ("userplanners:", "must be package.module:Class"),
    ("no_such_module_here:X", "cannot import no_such_module_here (ModuleNotFoundError"),
    ("brokenplanner:X", "cannot import brokenplanner (ImportError: needs torch)"),
    ("userplanners:Missing", "userplanners has no Missing"),
    ("userplanners:not_a_class", "int is not a class"),
    ("userplanners:NoPlan", "NoPlan does not implement plan"),
    ("userplanners:NoUpdate", "does not implement the planner interface (no update"),
])
def test_what_is_not_a_planner_is_refused_in_one_line(user_modules, spec, expect):
    with pytest.raises(UserError, match=None) as info:
        interface.load_planner_class(spec)
    assert expect in str(info.value) and "\n" not in str(info.value)


def test_a_planner_that_fails_is_named(user_modules):
    with pytest.raises(UserError, match="BadInit\\(\\) raised RuntimeError: no model file"):
        interface.make_planner(interface.load_planner_class("userplanners:BadInit"), 0, "userplanners:BadInit")
    bad = interface.UserPlanner(interface.load_planner_class("userplanners:ReturnsNone")(), "u:ReturnsNone")
    with pytest.raises(UserError, match="planner u:ReturnsNone: plan\\(\\) returned NoneType"):
        bad.plan(None)
    assert not bad.learns
    from kbgrasp.sim.grasp import Grasp

    g = Grasp((1.3,) * 3, (1.5,) * 3, (0.0, 0.01, 0.05), (0.0, 1.0, 0.0, 0.0), (0.4,) * 3)
    assert np.array_equal(interface.checked_choice(Choice(g, 2), "u").grasp, g.as_vector())


@pytest.mark.parametrize("spec, expect", [("no_such_module_here:X", "cannot import"),
                                          ("userplanners:NoPlan", "does not implement plan"),
                                          ("userplanners:Missing", "has no Missing")])
def test_evaluate_refuses_a_bad_planner_before_anything(user_modules, capsys, spec, expect):
    before = sorted(p.name for p in user_modules.iterdir())
    assert _run(["evaluate", "--db", str(user_modules / "none.sqlite"), "--out", str(user_modules / "ev"),
                 "--workers", "1", "--planner", spec]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expect in err and "--planner" in err, err
    assert sorted(p.name for p in user_modules.iterdir()) == before


def test_the_example_planner_learns_from_what_it_hears(table, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from examples.avoid_failures import AvoidFailures

    planner = interface.UserPlanner(interface.make_planner(AvoidFailures, 0, "example"), "example").fit(table)
    request = request_of(Query(PRESETS["train-3"], 30.0, Task.DELIVERY))
    first = planner.plan(request)
    assert first.choice_id == baselines.nearest_candidate(table).select(request.task, request.dims_cm,
                                                                       request.pose.quat)
    planner.update([Outcome(request, first, False, "lift", "dropped", None)])
    assert planner.plan(request).choice_id != first.choice_id and planner.learns


def test_the_example_planner_is_the_one_in_the_docs():
    code = (ROOT / "examples" / "avoid_failures.py").read_text()
    assert f"```python\n{code}```" in (ROOT / "docs" / "planners.md").read_text()
    assert len(code.splitlines()) <= 40


def test_a_pose_variant_is_queried_and_learned_in_its_own_orientation(table, monkeypatch):
    """Our planner in a pose variant of the build (the orientation relative to the bearing of
    the knife) asks the codebook with that orientation and learns candidates carrying it."""
    from kbgrasp import psi
    from kbgrasp.planner.build import NetworkParameters
    from kbgrasp.sim.scene import Placement

    def bearing(yaw_deg, x, y, pose="psi", weight=None):
        assert pose == "bearing"
        return layout.yaw_quat(yaw_deg - np.degrees(np.arctan2(y, x)))

    monkeypatch.setattr(psi, "pose_orientation", bearing, raising=False)
    codebook = NetworkParameters().network().fit(table.psi).codebook_
    ours = CodebookPlanner(codebook, pose="bearing").fit(table)
    plain = CodebookPlanner(codebook).fit(table)
    request = request_of(Query.at(Placement(PRESETS["train-3"], 60.0, x=0.6, y=0.6), Task.DELIVERY))
    assert ours.plan(request).choice_id == codebook.select(request.task, request.dims_cm,
                                                           layout.yaw_quat(15.0))  # 60 - 45 deg of bearing
    assert plain.plan(request).choice_id == codebook.select(request.task, request.dims_cm, layout.yaw_quat(60.0))
    learned = []
    ours.learner = lambda cb, candidates: learned.extend(candidates) or cb
    g = table.psi[0, layout.SLICE_G]
    ours.update([Outcome(request, Choice(g, 0), True, None, None, g)])
    np.testing.assert_allclose(learned[0][layout.SLICE_O], layout.yaw_quat(15.0), atol=1e-12)
