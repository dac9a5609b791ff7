"""Evaluation pieces: the Wilson interval, the baseline codebooks, seeded draws, the learning
curve's bookkeeping, and a tiny ``kbgrasp evaluate`` that leaves the knowledge base as it was."""

import contextlib
import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from kbgrasp.planner import baselines

from kbgrasp.evaluation import experiments as evaluation
from kbgrasp import psi as layout
from kbgrasp.cli import main
from kbgrasp.knife.dims import PRESETS, KnifeDims
from kbgrasp.knowledge.store import CandidateTable, KnowledgeBase
from kbgrasp.planner.replay import Query, select
from kbgrasp.tasks import Task


ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_PLANNER = "examples.avoid_failures:AvoidFailures"  # docs/planners.md's example


def _run(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


# -- Wilson ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("k, n, low, high", [
    # by hand: centre (p + z^2/2n) / (1 + z^2/n), half width z sqrt(p(1-p)/n + z^2/4n^2) / (1 + z^2/n)
    (8, 10, 0.49016, 0.94331),
    (0, 10, 0.0, 0.27753),
    (10, 10, 0.72247, 1.0),
    (211, 216, 0.94700, 0.99004),
])
def test_wilson_interval_by_hand(k, n, low, high):
    lo, hi = evaluation.wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5) and hi == pytest.approx(high, abs=5e-5)


@pytest.mark.parametrize("k, n", [(1, 3), (17, 40), (199, 216), (500, 1000)])
def test_wilson_interval_matches_scipy(k, n):
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert evaluation.wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_rate_dict_and_no_trials():
    assert evaluation.Rate(3, 4).as_dict()["rate"] == 0.75
    assert evaluation.Rate(0, 0).as_dict()["rate"] is None
    assert evaluation.wilson_interval(0, 0) == (0.0, 1.0)


# -- baselines on a synthetic candidate table --------------------------------------------------------


@pytest.fixture(scope="module")
def table():
    """Candidates of 3 training knives x 12 yaws x 2 tasks with random grasp numbers (unit quaternions)."""
    rng = np.random.default_rng(5)
    rows, tasks, knives, yaws = [], [], [], []
    for name in ("train-1", "train-3", "train-6"):
        for yaw in range(0, 360, 30):
            for task in Task:
                g = rng.normal(0, 0.5, layout.GRASP_WIDTH)
                g[baselines.HAND_QUAT.start - layout.SLICE_G.start:][:4] /= np.linalg.norm(
                    g[baselines.HAND_QUAT.start - layout.SLICE_G.start:][:4])
                rows.append(np.concatenate([layout.task_code(task), PRESETS[name].as_cm,
                                            layout.yaw_quat(yaw), g]))
                tasks.append(task.value)
                knives.append(PRESETS[name].as_cm)
                yaws.append(float(yaw))
    n = len(rows)
    return CandidateTable(np.array(rows), np.array(tasks), np.array(knives), np.array(yaws),
                          np.ones(n, dtype=np.int64), np.array([str(i) for i in range(n)]))


SIZES = {Task.DELIVERY: 7, Task.TOOL_USE: 5}


@pytest.mark.parametrize("make", [baselines.kmeans_codebook, baselines.kmedoids_codebook])
def test_clustering_codebooks_have_the_requested_size_per_task(table, make):
    book = make(table, SIZES, seed=0)
    assert book.n_codes == sum(SIZES.values())
    for task, k in SIZES.items():
        assert book.task_codes(task).size == k
    for cols in (layout.SLICE_O, baselines.HAND_QUAT):
        np.testing.assert_allclose(np.linalg.norm(book.codes[:, cols], axis=1), 1.0, atol=1e-12)


def test_kmedoids_codes_are_candidates_and_seeded(table):
    book = baselines.kmedoids_codebook(table, SIZES, seed=3)
    for code in book.codes:
        assert np.any(np.all(table.psi == code, axis=1))
    np.testing.assert_array_equal(book.codes, baselines.kmedoids_codebook(table, SIZES, seed=3).codes)


def test_too_many_clusters_refused(table):
    with pytest.raises(ValueError, match="cannot cluster"):
        baselines.kmeans_codebook(table, {Task.DELIVERY: 1000}, seed=0)


def test_nearest_candidate_returns_the_candidate_itself_for_a_training_query(table):
    book = baselines.nearest_candidate(table)
    for i in range(0, len(table), 7):
        query = Query(KnifeDims(*table.knife[i]), float(table.yaw_deg[i]), Task(table.task[i]))
        assert select(book, query) == i
        np.testing.assert_array_equal(book.grasps[i], table.psi[i, layout.SLICE_G])


def test_nearest_candidate_never_crosses_tasks_and_is_sign_invariant(table):
    book = baselines.nearest_candidate(table)
    q = layout.yaw_quat(30.0)
    for task in Task:
        i = book.select(task, PRESETS["train-3"].as_cm, -q)  # -q is the same rotation
        assert table.task[i] == task.value and table.yaw_deg[i] == 30.0


def test_random_candidate_is_seeded_by_the_query(table):
    picker = baselines.RandomCandidate(table, seed=1)
    query = Query(PRESETS["novel-2"], 40.0, Task.TOOL_USE)
    picks = {select(picker, query) for _ in range(5)}
    assert len(picks) == 1 and table.task[picks.pop()] == "tool-use"
    many = {select(picker, Query(PRESETS["novel-2"], float(y), Task.DELIVERY)) for y in range(36)}
    assert len(many) > 10 and all(table.task[i] == "delivery" for i in many)
    others = [select(baselines.RandomCandidate(table, seed=s), query) for s in range(8)]
    assert len(set(others)) > 1


# -- seeded draws and bookkeeping -------------------------------------------------------------------


def test_perception_noise_is_seeded_per_query_and_has_the_requested_spread():
    noisy = evaluation.NoisyPerception(seed=0, dims_sigma_cm=0.5, yaw_sigma_deg=5.0)
    q = Query(PRESETS["novel-1"], 30.0, Task.DELIVERY)
    assert noisy(q) == noisy(q)
    assert evaluation.NoisyPerception(1, 0.5, 5.0)(q) != noisy(q)
    seen = [noisy(Query(PRESETS["novel-1"], float(y), t)) for y in range(360) for t in Task]
    dl = np.array([s.knife.length_cm for s in seen]) - 29.2
    dy = np.array([s.yaw_deg for s in seen]) - np.repeat(np.arange(360.0), 2)
    assert abs(dl.std() - 0.5) < 0.05 and abs(dy.std() - 5.0) < 0.5


@pytest.mark.parametrize("outside", [False, True])
def test_sweep_knives_inside_or_just_outside_the_training_box(outside):
    lo, hi = evaluation.training_box()
    knives = evaluation.sample_knives(np.random.default_rng(0), 30, 0.15, outside)
    assert len(knives) == 30 and len(set(knives)) > 25
    for k in knives:
        d = np.array(k.as_cm)
        inside = np.all((d >= lo) & (d <= hi))
        assert inside != outside
        assert np.all(d >= lo * 0.85 - 1e-9) and np.all(d <= hi * 1.15 + 1e-9)


def test_learning_curve_counts_updates_of_finished_rounds_only():
    rows = [{"knife": [1, 1, 1], "yaw_deg": float(i), "task": "delivery", "success": i % 4 != 0}
            for i in range(20)]
    without = {(tuple(r["knife"]), r["yaw_deg"], r["task"]): {**r, "success": True} for r in rows}
    curve = evaluation.learning_curve(rows, without, block=10)
    # successes in trials 0-7 (round 1): 6 -> trials 10..15 (round 2) saw 6 updates
    assert [b["updates_before"] for b in curve] == [0, 6]
    assert curve[0]["with_updates"]["successes"] == 7 and curve[0]["without_updates"]["successes"] == 10
    assert curve[1]["cumulative_with_updates"]["trials"] == 20
    other = evaluation.learning_curve([{**r, "success": True} for r in rows], without, block=10)
    pooled = evaluation.pool_orders([curve, other])
    assert [b["updates_before"] for b in pooled] == [0.0, (6 + 8) / 2]
    assert pooled[0]["with_updates"]["successes"] == 17 and pooled[0]["with_updates"]["trials"] == 20


# -- a tiny kbgrasp evaluate on a tiny knowledge base ---------------------------------------------


@pytest.fixture(scope="module")
def tiny_kb(tmp_path_factory):
    db = tmp_path_factory.mktemp("evaluate") / "kb.sqlite"
    assert _run(["collect", "--db", str(db), "--knife", "train-3", "--yaws", "0,180", "--workers", "1",
                 "--max-attempts", "3", "--quiet"]) == 0
    assert _run(["build", "--db", str(db)]) == 0
    return db


@pytest.fixture(scope="module")
def tiny_evaluation(tiny_kb, tmp_path_factory):
    """A tiny kbgrasp evaluate: (out dir, the KB's sha256 before, the built codebook)."""
    digest = hashlib.sha256(tiny_kb.read_bytes()).hexdigest()
    with KnowledgeBase.open(tiny_kb, readonly=True) as kb:
        codebook, _ = kb.load_codebook("som")
    out = tmp_path_factory.mktemp("demo") / "evaluation"
    argv = ["evaluate", "--db", str(tiny_kb), "--out", str(out), "--workers", "1", "--knife", "train-3",
            "--yaws", "0", "--sweep-knives", "1", "--sweep-yaws", "1", "--curve-block", "1",
            "--planner", EXAMPLE_PLANNER]
    with contextlib.chdir(ROOT):  # the example is imported from the current directory
        assert _run(argv) == 0
    return out, digest, codebook


def test_evaluate_runs_every_part_and_leaves_the_knowledge_base_unchanged(tiny_kb, tiny_evaluation):
    out, digest, codebook = tiny_evaluation
    assert hashlib.sha256(tiny_kb.read_bytes()).hexdigest() == digest
    result = json.loads((out / "evaluation.json").read_text())
    assert (out / "evaluation.md").read_text().startswith("# Evaluation")
    groups = result["groups"]
    assert list(groups["comparison"]) == [*evaluation.METHODS, *evaluation.ABLATIONS, EXAMPLE_PLANNER]
    assert set(groups["robustness"]) == {"nominal", "perception noise", "friction x0.8", "friction x1.2",
                                         "timestep 2 ms"}
    for group in groups.values():
        for s in group.values():
            assert s["trials"] >= 1 and s["low"] <= (s["rate"] or 0) <= s["high"]
    for name, rows in result["trials"].items():
        s = next(v for g in groups.values() for k, v in g.items() if k == name)
        assert s["successes"] == sum(r["success"] for r in rows) and s["trials"] == len(rows)
    # our codebook without updates executes the code eq 13 picks on the built codebook
    for row in result["trials"][evaluation.OURS]:
        q = Query(KnifeDims(*row["knife"]), row["yaw_deg"], Task(row["task"]))
        assert row["code"] == select(codebook, q)
    assert result["codebook"]["codes"] == codebook.n_codes
    # the example planner ran through --planner on the same trials
    mine = result["trials"][EXAMPLE_PLANNER]
    assert [(r["name"], r["yaw_deg"], r["task"]) for r in mine] == [
        (r["name"], r["yaw_deg"], r["task"]) for r in result["trials"][evaluation.OURS]]
    assert all(isinstance(r["code"], int) and r["code"] >= 0 for r in mine)
    assert not math.isnan(result["timing"]["wall_s"])


@pytest.mark.parametrize("setup, expect", [("missing", "no knowledge base at"),
                                           ("empty", "holds no grasp candidates"),
                                           ("unbuilt", "run kbgrasp build first")])
def test_evaluate_bad_knowledge_base_is_one_line(tmp_path, capsys, setup, expect):
    db = tmp_path / "kb.sqlite"
    if setup != "missing":
        KnowledgeBase.open(db, create=True).close()
    if setup == "unbuilt":
        from kbgrasp.knowledge.collection import Slot, collect_slot

        with KnowledgeBase.open(db) as kb:
            kb.record_slot(collect_slot(Slot(PRESETS["train-3"], 0.0, Task.DELIVERY), 0), 3)
    before = _files(tmp_path)
    assert _run(["evaluate", "--db", str(db), "--out", str(tmp_path / "ev"), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expect in err, err
    assert _files(tmp_path) == before


def _files(directory: Path) -> dict[str, bytes]:
    """The directory's files and bytes, less the side files SQLite makes for a read-only
    reader of a WAL database (an empty -wal and the -shm index), which hold no data."""
    files = {p.name: p.read_bytes() for p in directory.iterdir()}
    assert files.pop("kb.sqlite-wal", b"") == b""
    files.pop("kb.sqlite-shm", None)
    return files


def test_demo_report_from_a_tiny_replay_and_evaluation(tiny_kb, tiny_evaluation, monkeypatch):
    """The demo's last step: stills, MP4s and report.md from a replay JSON and an evaluation
    (the Rerun viewer replaced by its no-viewer note, which is what the report must survive)."""
    from kbgrasp.evaluation import demo
    from kbgrasp.evaluation.report import write_report

    out = tiny_evaluation[0].parent
    assert _run(["replay", "--db", str(tiny_kb), "--knife", "train-3", "--yaws", "0", "--no-update",
                 "--workers", "1", "--json", str(out / "replay.json")]) == 0
    rows = json.loads((out / "replay.json").read_text())["trials"]
    monkeypatch.setattr(demo, "rerun_screenshot", lambda rrd, shown, png: {"png": None, "note": "no viewer here"})
    from kbgrasp.recording import video

    render = video.render_trial
    monkeypatch.setattr(video, "render_trial", lambda scene, log, path, fps=25: render(scene, log, path, fps=2))  # fast
    media = demo.make_media(rows, out)
    assert [m["row"]["task"] for m in media["shown"]][:1] == ["tool-use"] or not any(r["success"] for r in rows)
    assert all(m["same_outcome"] for m in media["shown"])  # a replay row re-executes to the same outcome
    info = {"seed": 0, "workers": 1, "cpus": 1, "collect_status": 0, "steps_s": {"total": 1.0},
            "knowledge_base": {"slots": 4, "attempts": 4, "candidates": 4}}
    # the claims step at a tiny size: its CPU-only parts, no trials (delta by validation left to --full)
    from dataclasses import replace

    from kbgrasp.evaluation.sizes import DEMO_QUICK

    table = demo.run_demo_claims(out / "claims", {"kb.sqlite": tiny_kb}, replace(DEMO_QUICK, claims_seeds=1))
    assert table.startswith("| claim | measured | verdict |")
    claims = json.loads((out / "claims" / "claims.json").read_text())
    assert "delta_validation" not in claims and claims["demo"]["size"] == "quick"
    report = write_report(out, info, media).read_text()
    for heading in ("## Replay", "## Evaluation", "#### Baselines on the same trials", "#### Robustness",
                    "#### Learning curve", "## The paper's claims (`kbgrasp.evaluation.claims`, quick size)",
                    "## Trials in pictures"):
        assert heading in report
    assert "Not run: the code-budget sweep" in report and "delta by leave-one-knife-out (--full)" in report
    assert table in report
    assert "No Rerun screenshot: no viewer here." in report
    for target in re.findall(r"\]\(([^)]+)\)", report):  # every linked image and video exists
        assert (out / target).is_file() and (out / target).stat().st_size > 0, target


# -- worlds side by side ----------------------------------------------------------------------------


def test_parse_worlds():
    from kbgrasp.evaluation.worlds import parse_worlds

    assert parse_worlds("paper") == ("paper",)
    assert parse_worlds("field,paper") == parse_worlds("both") == ("paper", "field")
    with pytest.raises(ValueError, match="unknown world 'moon'"):
        parse_worlds("paper,moon")


def _row(success, x=0.7, y=0.0, yaw=0.0, side=1, task="delivery", name="novel-1"):
    return {"success": success, "x": x, "y": y, "yaw_deg": yaw, "robot_facing_side": side, "task": task,
            "name": name, "failure_stage": None if success else "lift", "failure_reason": None if success else "x"}


def test_success_factors_find_the_factor_that_decides():
    from kbgrasp.evaluation.worlds import decisive_sentence, methods_equal, success_factors

    # success follows the face toward the robot only; distance and bearing vary without effect
    rows = [_row(side > 0, x=0.5 + 0.1 * (i % 3), y=-0.2 + 0.2 * (i % 3 == 1), yaw=float(15 * i), side=side,
                 task=("delivery", "tool-use")[i % 2])
            for i in range(24) for side in (1, -1)]
    by_method = {"a": rows, "b": rows, evaluation.RANDOM: [_row(False)] * 48}
    factors = success_factors(by_method)
    assert factors["decisive"] == "face toward the robot"
    assert factors["factors"]["face toward the robot"]["spread"] == 1.0
    assert factors["pooled_over"] == ["a", "b"]
    assert set(factors["factors"]) >= {"task", "distance from the base", "bearing from the base", "yaw"}
    summaries = {n: evaluation.summarize(r) for n, r in by_method.items()}
    equal = methods_equal(summaries)
    assert equal["equal"] and equal["best"] == "a"
    sentence = decisive_sentence("field", {"equal": equal, "factors": factors})
    assert "come out equal" in sentence and "face toward the robot: highest +y face 48/48 = 100 %, lowest -y face 0/48" in sentence
    worse = {**summaries, "c": evaluation.summarize([_row(False)] * 40 + [_row(True)] * 8)}
    assert methods_equal(worse)["apart"] == ["c"]


def test_the_comparison_in_two_worlds_side_by_side(tiny_kb, monkeypatch):
    """The side-by-side machinery on a second source of trials (the knife moved 10 cm to the
    left): every method, the ablations and a user's planner in each world, one column each."""
    from kbgrasp.evaluation import worlds
    from kbgrasp.evaluation.report import evaluation_tables
    from kbgrasp.evaluation.sizes import Sizes

    monkeypatch.syspath_prepend(str(ROOT))
    from examples.avoid_failures import AvoidFailures

    from kbgrasp.sim.scene import Placement

    moved = lambda sizes, seed: [Query.at(Placement(PRESETS["train-3"], 90.0, y=0.1), Task.DELIVERY)]  # noqa: E731
    monkeypatch.setitem(worlds.SOURCES, "field", moved)
    sizes = Sizes(knives=(PRESETS["train-3"],), yaws=(0.0,), tasks=(Task.DELIVERY,), sweep_knives=0,
                  curve_orders=0, frictions=())
    with KnowledgeBase.open(tiny_kb, readonly=True) as kb:
        result = evaluation.evaluate(kb, sizes, 0, None, progress=False, ablations=True,
                                     users=[("mine", AvoidFailures)], worlds=("field",))
    side = result["worlds"]["field"]
    variants = [evaluation.pose_variant_name(v) for v in evaluation.pose_variants()]
    assert variants  # the build's bearing variant (kbgrasp.psi.POSE_VARIANTS) joins the worlds side by side
    names = [*evaluation.METHODS, *evaluation.ABLATIONS, *variants, "mine"]
    assert list(side["comparison"]) == names
    for name in names:
        (row,) = side["trials"][name]
        assert (row["x"], row["y"], row["yaw_deg"]) == (0.7, 0.1, 90.0)
    assert result["groups"] == {} and result["timing"]["trials"] == len(names)
    tables = evaluation_tables(result)
    assert "| method | field world |" in tables and "| mine |" in tables and "Success by factor" in tables


@pytest.mark.parametrize("argv, expect", [(["--world", "moon"], "unknown world 'moon'"),
                                          (["--world", "paper,"], None),
                                          (["--field-placements", "-1"], "--field-placements must be >= 0"),
                                          (["--field-db", "kb.sqlite"], "--field-db is the field world's")])
def test_evaluate_world_options_are_checked_before_anything(tmp_path, capsys, argv, expect):
    if expect is None:  # "paper," is the paper world: a missing knowledge base is what stops it
        expect = "no knowledge base at"
    assert _run(["evaluate", "--db", str(tmp_path / "none.sqlite"), "--out", str(tmp_path / "ev"), "--workers", "1",
                 *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expect in err, err
    assert list(tmp_path.iterdir()) == []
