"""Issue 14 items 2, 5, 7: the trial cache, the code-budget sweep and the learning study.

The simulation is replaced by a fake (a trial's success is a function of its exact grasp and
query), so these tests are fast and would catch a trial reused for another grasp."""

from __future__ import annotations

import hashlib
import json
from types import SimpleNamespace

import numpy as np
import pytest

import kbgrasp.evaluation.experiments as experiments
from kbgrasp.evaluation import budget_sweep, learning
from kbgrasp.evaluation.claims import DOES_NOT, HOLDS, learning_claims, sweep_claims
from kbgrasp.evaluation.trialcache import TrialCache, trial_key
from kbgrasp.knife.dims import PRESETS
from kbgrasp.knowledge.store import CandidateTable
from kbgrasp.planner.interface import Outcome
from kbgrasp.planner.replay import Query, request_of
from kbgrasp.psi import SLICE_D, SLICE_G, SLICE_O, SLICE_T
from kbgrasp.som.study.datasets import knife_like
from kbgrasp.tasks import Task


def fake_success(query, grasp) -> bool:
    digest = hashlib.sha256(np.asarray(grasp, dtype=np.float64).tobytes() + repr(query.yaw_deg).encode()).digest()
    return digest[0] % 2 == 0


@pytest.fixture
def fake_sim(monkeypatch):
    """guarded_execute replaced: records every executed (query, grasp); success from their bytes."""
    ran: list[tuple] = []

    def execute(job):
        query, grasp = job[0], np.asarray(job[1], dtype=float)
        ran.append((query, grasp.copy()))
        ok = fake_success(query, grasp)
        result = SimpleNamespace(success=ok, stage="done" if ok else "lift", reason="" if ok else "dropped",
                                 measured_grasp=grasp + 1e-3, wall_time=0.0, step_time=0.0)
        return SimpleNamespace(result=result)

    monkeypatch.setattr(experiments, "guarded_execute", execute)
    return ran


def _table(rows: np.ndarray) -> CandidateTable:
    n = len(rows)
    task = np.where(rows[:, 0] > 0.5, Task.TOOL_USE.value, Task.DELIVERY.value)
    yaw = np.degrees(2 * np.arctan2(rows[:, SLICE_O][:, 3], rows[:, SLICE_O][:, 0])) % 360
    return CandidateTable(rows, task, rows[:, SLICE_D].copy(), yaw, np.ones(n, dtype=np.int64),
                          np.array([f"k{i}" for i in range(n)]), np.zeros((n, 3)), np.full(n, "paper"),
                          np.tile([0.7, 0.0], (n, 1)))


def _small_table() -> CandidateTable:
    X = knife_like(seed=0)
    knives = np.unique(X[:, SLICE_D], axis=0)[:2]
    keep = np.any([np.all(X[:, SLICE_D] == k, axis=1) for k in knives], axis=0)
    return _table(X[keep])


def test_cache_never_reuses_a_trial_for_another_grasp(fake_sim, tmp_path):
    q = Query(PRESETS["novel-1"], 30.0, Task.DELIVERY)
    other = Query(PRESETS["novel-1"], 40.0, Task.DELIVERY)
    g = np.linspace(0.1, 1.6, 16)
    g2 = g.copy()
    g2[3] = np.nextafter(g2[3], 2.0)  # one bit of one float
    assert trial_key(q, g, None) != trial_key(q, g2, None) != trial_key(other, g, None)
    cache = TrialCache(tmp_path / "t.jsonl", fingerprint="f1")
    out = cache.run([(q, g), (q, g2), (q, g), (other, g)])
    assert len(fake_sim) == 3 and cache.stats.executed == 3 and cache.stats.reused == 1
    assert [o.success for o in out] == [fake_success(q, g), fake_success(q, g2), fake_success(q, g),
                                        fake_success(other, g)]
    # the file resumes the same outcomes; another physics fingerprint never reads them
    again = TrialCache(tmp_path / "t.jsonl", fingerprint="f1")
    assert again.stats.loaded == 3 and again.run([(q, g2)])[0] == out[1] and len(fake_sim) == 3
    stale = TrialCache(tmp_path / "t.jsonl", fingerprint="f2")
    assert stale.stats.loaded == 0 and stale.discarded == "f1" and (tmp_path / "t.jsonl.stale").is_file()


def test_sweep_shares_only_identical_trials_and_reports_an_unmet_budget(fake_sim):
    table = _small_table()
    queries = [Query(PRESETS["novel-2"], y, t) for y in (0.0, 130.0) for t in Task]
    cache = TrialCache(fingerprint="x")
    r = budget_sweep.run_sweep(table, queries, cache, sizes=(6, 8))  # 6 cannot be met on these 144 rows
    pts = {(p["requested"], p["method"]): p for p in r["points"]}
    ours6 = pts[(6, budget_sweep.OURS)]
    assert not ours6["met"] and "cannot be met" in ours6["note"] and ours6["codes"] != 6
    assert "nearest count reached" in ours6["note"]
    assert pts[(8, budget_sweep.OURS)]["met"] and pts[(8, budget_sweep.OURS)]["codes"] == 8
    assert pts[(6, budget_sweep.KMEANS)]["codes"] == 6  # the baselines at the size asked
    # each point's successes are those of the grasps it chose itself: no trial of another grasp
    plans = budget_sweep.plan_sweep(table, (6, 8))
    for p in plans:
        expected = sum(fake_success(q, p["planner"].plan(request_of(q)).grasp) for q in queries)
        assert pts[(p["requested"], p["method"])]["successes"] == expected
    distinct = {trial_key(q, np.asarray(g), None) for q, g in fake_sim}
    assert len(fake_sim) == len(distinct) == r["cache"]["distinct_trials"]
    assert sum(p["ran"] for p in r["points"]) == len(fake_sim)
    assert sum(p["shared"] for p in r["points"]) == r["trials_asked"] - len(fake_sim)
    table_md = budget_sweep.sweep_table({"kb": r})
    assert "(not met)" in table_md and budget_sweep.unmet({"kb": r})[0].startswith("kb: --codes 6")


def test_learning_sets_are_disjoint_and_a_clash_is_refused():
    stream, held = learning.paper_sets(0, 6, 6)
    assert len(stream) == len(held) == 12
    learning.check_disjoint(stream, held)
    assert not {learning.query_key(q) for q in stream} & {learning.query_key(q) for q in held}
    assert {q.knife for q in stream}.isdisjoint({q.knife for q in held})
    with pytest.raises(ValueError, match="share"):
        learning.check_disjoint(stream, stream[:2])
    other_kb, _ = learning.paper_sets(1, 6, 6)
    assert {learning.query_key(q) for q in other_kb} != {learning.query_key(q) for q in stream}


def test_learning_refuses_a_held_out_set_that_overlaps_the_stream(fake_sim):
    table = _small_table()
    stream, _ = learning.paper_sets(0, 4, 4)
    with pytest.raises(ValueError, match="share"):
        learning.run_learning(None, table, stream, stream[:4], TrialCache(fingerprint="x"))
    assert fake_sim == []  # refused before any trial


def test_field_sets_come_from_training_placements_of_other_seeds():
    stream, held = learning.field_sets(0, 1, 1)
    learning.check_disjoint(stream, held)
    assert {q.placement.world for q in stream + held} == {"field"}
    assert {q.knife for q in stream} == {PRESETS[f"train-{i}"] for i in range(1, 7)}  # never a Table IV knife


def test_appending_nearest_planner_explores_distinct_candidates_and_appends():
    table = _small_table()
    p = learning.AppendingNearestPlanner().fit(table)
    q = Query(PRESETS["train-1"], 37.0, Task.TOOL_USE)
    r = request_of(q)
    alts = p.alternatives(r, 4)
    assert len({a.choice_id for a in alts}) == 4
    assert np.array_equal(alts[0].grasp, p.plan(r).grasp)
    assert all(table.psi[a.choice_id, 0] == 1.0 for a in alts)  # the task's candidates
    n = len(p.rows_)
    measured = np.asarray(table.psi[0, SLICE_G]) + 0.01
    p.update([Outcome(r, alts[0], True, None, None, measured),
              Outcome(r, alts[1], False, "lift", "dropped", measured)])
    assert len(p.rows_) == n + 1 and p.appended_ == 1
    assert np.array_equal(p.rows_[-1, SLICE_G], measured) and p.rows_[-1, SLICE_T][0] == 1.0
    assert np.array_equal(p.plan(r).grasp, measured)  # the success is now the nearest candidate


def test_sign_test_and_the_learning_verdict():
    assert learning.sign_test([False] * 10, [True] * 10) == {"gained": 10, "lost": 0, "p": 2 / 2 ** 10}

    def run(before, after):
        c0 = {"seen": 0, "successes": sum(before), "trials": len(before), "outcomes": before}
        c1 = {"seen": 8, "successes": sum(after), "trials": len(after), "outcomes": after}
        return {"checkpoints": [0, 8], "held_out": len(before), "max_attempts": 3,
                "planners": {learning.FROZEN: {"curve": [c0, {**c0, "seen": 8}]}, learning.OURS: {"curve": [c0, c1]},
                             learning.NEAREST: {"curve": [c0, c0]}}}

    gain = run([False] * 12 + [True] * 4, [True] * 16)
    assert learning.learning_verdict([gain])["verdict"] == HOLDS
    same = run([True, False] * 8, [True, False] * 8)
    assert learning.learning_verdict([same])["verdict"] == DOES_NOT
    assert learning_claims({"field": {"kb": gain}})[0].verdict == HOLDS
    assert learning_claims(None)[0].verdict == "cannot tell"


def test_sweep_claims_follow_the_numbers():
    def pt(method, n, s, t=72, met=True, codes=None):
        from kbgrasp.evaluation.experiments import wilson_interval

        low, high = wilson_interval(s, t)
        return {"method": method, "requested": n, "successes": s, "trials": t, "low": low, "high": high,
                "met": met, "codes": codes or (n if n != "all" else 199)}

    def result(ours36, nearest, ours_small):
        pts = [pt(budget_sweep.NEAREST, "all", nearest, codes=432)]
        for n in (12, 36):
            s = ours36 if n == 36 else ours_small
            pts += [pt(budget_sweep.OURS, n, s), pt(budget_sweep.KMEANS, n, 40), pt(budget_sweep.KMEDOIDS, n, 40),
                    pt(budget_sweep.SUBSET, n, 40)]
        return {"knowledge_bases": {"kb": {"points": pts, "queries": 72}}}

    small, best = sweep_claims(result(70, 71, 70))
    assert small.verdict == HOLDS and best.verdict == HOLDS
    small, best = sweep_claims(result(30, 71, 20))
    assert small.verdict == DOES_NOT and best.verdict == DOES_NOT
    assert json.dumps([small.measured, best.measured])


def test_the_report_carries_the_benchmark_studies_without_replacing_its_own(tmp_path):
    from kbgrasp.evaluation.claims import measured_elsewhere

    path = tmp_path / "m.json"
    assert measured_elsewhere({}, path) == []  # no file: nothing carried
    path.write_text(json.dumps({"budget_sweep": {"knowledge_bases": {}}, "learning": {"field": {}},
                                "delta_validation_by_kb": {"a": {}}}))
    own = {"learning": {"paper": {"mine": 1}}, "delta_validation": {"x": 1}}
    carried = measured_elsewhere(own, path)
    assert carried == ["the code-budget sweep"]
    assert own["learning"] == {"paper": {"mine": 1}} and "delta_validation_by_kb" not in own


@pytest.mark.parametrize("max_attempts", [1, 3])
def test_a_learning_replay_through_the_cache_is_the_replay_itself(fake_sim, monkeypatch, max_attempts):
    """CachedReplayExecutor: the same trials, tried codes and learned codebook as replay run
    directly; no code executed twice for a query; a rerun on the same cache simulates nothing."""
    import warnings

    from kbgrasp.evaluation.trialcache import CachedReplayExecutor
    from kbgrasp.planner import replay as rp
    from kbgrasp.planner.ours import CodebookPlanner
    from kbgrasp.som import LayeredNetwork
    from kbgrasp import psi

    def direct(query, grasp, code, physics=None, record=False):
        ok = fake_success(query, grasp)
        g = np.asarray(grasp, dtype=float)
        result = SimpleNamespace(success=ok, stage="done" if ok else "lift", reason="" if ok else "dropped",
                                 measured_grasp=g + 1e-3)
        return rp.ReplayTrial(query, code, g, result, None)

    monkeypatch.setattr(rp, "execute_grasp", direct)
    X = knife_like(seed=0)
    queries = [Query(PRESETS[k], y, t) for k in ("train-2", "novel-1") for y in (10.0, 95.0, 200.0) for t in Task]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cb = LayeredNetwork(psi.LAYOUT).fit(X).codebook_
        runs = []
        for executor in (None, CachedReplayExecutor(TrialCache(fingerprint="x"))):
            planner = CodebookPlanner.prefit(learning._copy(cb), learn=True)
            trials = list(rp.replay(planner, queries, executor, max_attempts=max_attempts))
            runs.append(([(t.code, bool(t.result.success), t.tried) for t in trials], planner.codebook_.to_bytes()))
    assert runs[0] == runs[1]
    assert any(s for _, s, _ in runs[0][0]) and not all(s for _, s, _ in runs[0][0])
    keys = [trial_key(q, g, None) for q, g in fake_sim]
    assert len(keys) == len(set(keys))  # one trial per (query, grasp)
    for q in queries:
        mine = [g.tobytes() for qq, g in fake_sim if qq is q]
        assert len(mine) == len(set(mine)) <= max_attempts
    cache = TrialCache(fingerprint="y")
    planner = CodebookPlanner.prefit(learning._copy(cb), learn=True)
    list(rp.replay(planner, queries, CachedReplayExecutor(cache), max_attempts=max_attempts))
    n = len(fake_sim)
    planner = CodebookPlanner.prefit(learning._copy(cb), learn=True)
    list(rp.replay(planner, queries, CachedReplayExecutor(cache), max_attempts=max_attempts))
    assert len(fake_sim) == n and planner.codebook_.to_bytes() == runs[0][1]


def test_update_effects_replay_the_study_without_simulating_again(fake_sim):
    """learned_codebook is ours after the stream as run_learning had it (the held-out grasps
    match its last point), nothing is simulated again, and every held-out query gets one kind."""
    import warnings

    from kbgrasp.som import LayeredNetwork
    from kbgrasp import psi

    X = knife_like(seed=0)
    table = _table(X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cb = LayeredNetwork(psi.LAYOUT).fit(X).codebook_
        stream, held = learning.paper_sets(0, 6, 4)
        cache = TrialCache(fingerprint="x")
        r = learning.run_learning(cb, table, stream, held, cache, max_attempts=2, points=3)
        n = len(fake_sim)
        after = learning.learned_codebook(cb, stream, cache, max_attempts=2, points=3)
        effects = learning.update_effects(cb, after, held, cache)
    assert len(fake_sim) == n
    last = r["planners"][learning.OURS]["curve"][-1]
    grasps = [hashlib.sha256(np.asarray(after.grasps[after.select(q.task, q.knife.as_cm, q.placement.quat)],
                                        dtype=float).tobytes()).hexdigest()[:12] for q in held]
    assert grasps == last["grasps"] and [e["after"] for e in effects] == last["outcomes"]
    assert [e["before"] for e in effects] == r["planners"][learning.FROZEN]["curve"][-1]["outcomes"]
    assert all(e["kind"] in learning.EFFECT_KINDS for e in effects) and len(effects) == len(held)
    assert (sum(e["kind"] == learning.UNCHANGED for e in effects) == len(held) - last["changed"])
    table_md = learning.effects_table(effects)
    assert table_md.startswith("| the code a held-out query selects")
