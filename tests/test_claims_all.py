"""Issue 14's cost: ``benchmarks/claims.py --studies all`` (the steps, their order, their options),
the sweep's nested random subsets, and one trial file appended by several caches."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import kbgrasp.evaluation.experiments as experiments
from kbgrasp.evaluation.budget_sweep import RandomSubsetPlanner
from kbgrasp.evaluation.trialcache import TrialCache
from kbgrasp.knife.dims import PRESETS
from kbgrasp.planner.replay import Query
from kbgrasp.psi import SLICE_T, task_code
from kbgrasp.tasks import Task

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import claims as bench  # noqa: E402  (benchmarks/claims.py)


def _args(argv):
    """What main() parses, as run_all sees it (before --full doubles the sizes)."""
    seen = {}

    def fake_run_all(args):
        seen["args"] = args
        raise SystemExit(0)

    old = bench.run_all
    bench.run_all = fake_run_all
    try:
        with pytest.raises(SystemExit):
            bench.main(["--studies", "all", *argv])
    finally:
        bench.run_all = old
    return seen["args"]


def test_all_plans_every_study_after_its_collection_longest_chain_first(tmp_path):
    args = _args(["--kb-dir", str(tmp_path / "kbs"), "--out", str(tmp_path / "out")])
    steps = bench.plan_steps(args)
    names = [s.name for s in steps]
    for s in (0, 1, 2):
        for kind in ("collect-paper", "collect-field", "sweep", "learning-paper", "learning-field", "validate"):
            assert f"{kind}-s{s}" in names
    assert "cpu" in names and len(names) == 19
    by = {s.name: s for s in steps}
    assert by["sweep-s1"].after == ("collect-paper-s1",) and by["learning-field-s2"].after == ("collect-field-s2",)
    assert set(by["cpu"].after) == {"collect-paper-s0", "collect-paper-s1", "collect-paper-s2"}
    prio = bench._priorities(steps)
    # a paper collection unlocks a sweep: it goes before every sweep, and a sweep before the short steps
    assert min(prio[f"collect-paper-s{s}"] for s in (0, 1, 2)) > max(prio[f"sweep-s{s}"] for s in (0, 1, 2))
    assert min(prio[f"sweep-s{s}"] for s in (0, 1, 2)) > max(
        prio[n] for n in names if n.startswith(("learning", "validate", "cpu", "collect-field")))
    # each step gets the sizes as given (a step doubles them itself under --full), one worker
    fwd = bench.forwarded(args)
    assert "--full" not in fwd and fwd[fwd.index("--stream") + 1] == "16" and "--points" not in fwd
    full = bench.forwarded(_args(["--full", "--seeds", "10"]))
    assert full[0] == "--full" and full[full.index("--seeds") + 1] == "10"


def test_all_is_given_alone_and_a_study_must_exist(tmp_path, capsys):
    with pytest.raises(SystemExit):
        bench.main(["--studies", "all,sweep"])
    assert "give it alone" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.main(["--studies", "al"])


def _table(n_per_task: int = 30):
    rows = np.zeros((2 * n_per_task, 24))
    for k, task in enumerate(Task):
        rows[k * n_per_task:(k + 1) * n_per_task, SLICE_T] = task_code(task)
    rows[:, 3:] = np.random.default_rng(0).normal(size=(2 * n_per_task, 21))
    return SimpleNamespace(psi=rows)


def test_random_subsets_are_nested_across_sizes_and_of_their_size():
    table = _table()
    drawn = {}
    for n in (2, 5, 12, 30):
        idx = RandomSubsetPlanner({Task.DELIVERY: n, Task.TOOL_USE: n}, random_state=7).drawn(table)
        assert idx.size == 2 * n and np.unique(idx).size == 2 * n
        for task in Task:
            assert np.sum(np.all(table.psi[idx][:, SLICE_T] == task_code(task), axis=1)) == n
        drawn[n] = set(idx.tolist())
    assert drawn[2] <= drawn[5] <= drawn[12] <= drawn[30]
    other = RandomSubsetPlanner({Task.DELIVERY: 5, Task.TOOL_USE: 5}, random_state=8).drawn(table)
    assert set(other.tolist()) != drawn[5]  # another seed, another draw
    with pytest.raises(ValueError):
        RandomSubsetPlanner({Task.DELIVERY: 31}).drawn(table)


def test_two_caches_appending_one_file_keep_every_line(tmp_path, monkeypatch):
    def execute(job):
        ok = bool(np.asarray(job[1])[0] > 0)
        return SimpleNamespace(result=SimpleNamespace(success=ok, stage="done" if ok else "lift", reason="",
                                                      measured_grasp=None, wall_time=0.0, step_time=0.0))

    monkeypatch.setattr(experiments, "guarded_execute", execute)
    path = tmp_path / "trials.jsonl"
    a, b = TrialCache(path, fingerprint="f"), TrialCache(path, fingerprint="f")
    q = Query(PRESETS["novel-1"], 30.0, Task.DELIVERY)
    grasps = [np.full(16, v) for v in np.linspace(-1, 1, 10)]
    for k, g in enumerate(grasps):
        (a if k % 2 else b).run([(q, g)])
    lines = path.read_text().splitlines()
    assert json.loads(lines[0]) == {"fingerprint": "f"} and len(lines) == 11
    again = TrialCache(path, fingerprint="f")
    assert again.stats.loaded == 10
    assert [o.success for o in again.run([(q, g) for g in grasps])] == [bool(g[0] > 0) for g in grasps]
