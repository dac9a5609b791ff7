"""The main job: collect -> build -> replay the novel knives -> evaluate -> ``report.md``.

Every step is a library call (the same ones the subcommands make); the report then
pictures a few replay trials, re-executed from their JSON rows: stills, MP4s and the
Rerun viewer's own headless screenshot.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from kbgrasp.errors import UserError
from kbgrasp.files import write_atomic, write_json
from kbgrasp.evaluation.experiments import Sizes, evaluate
from kbgrasp.evaluation.sizes import DEMO_QUICK, DemoSize
from kbgrasp.evaluation.report import evaluation_tables
from kbgrasp.knife.dims import NOVEL_KNIVES, PRESETS, TRAINING_KNIVES
from kbgrasp.knowledge.collect import build_slots, collect
from kbgrasp.knowledge.store import KnowledgeBase, check_database_path
from kbgrasp.planner.build import NetworkParameters, build_codebook, DEFAULT_NAME
from kbgrasp.planner.replay import Query
from kbgrasp.planner.session import reexecute, replay_knowledge_base, trial_id
from kbgrasp.tasks import Task
from kbgrasp.workers import LOCAL, Backend, runs_elsewhere, spawn_executor


def run_evaluation(db: Path, sizes: Sizes, seed: int, workers: int, codebook: str, out: Path,
                   json_path: Path | None = None, planners: Sequence[tuple[str, type]] = (),
                   worlds: Sequence[str] = ("paper",),
                   world_dbs: dict[str, Path] | None = None,
                   backend: Backend = LOCAL) -> tuple[dict[str, Any], str, Path]:
    """``kbgrasp evaluate``: every experiment on a read-only knowledge base, written to
    ``out/evaluation.json`` (or ``json_path``) and ``out/evaluation.md``. ``planners``: a
    user's (name, planner class) pairs, checked (:func:`kbgrasp.planner.interface.load_planner_class`),
    run on the comparison's trials beside ours. ``worlds``: where the comparison runs
    (:mod:`kbgrasp.evaluation.worlds`), each on ``world_dbs[world]`` (default ``db``).
    Returns (the result, its tables as markdown, the JSON's path)."""
    with contextlib.ExitStack() as stack:
        kb = stack.enter_context(KnowledgeBase.open(db, readonly=True))
        others = {w: stack.enter_context(KnowledgeBase.open(p, readonly=True))
                  for w, p in (world_dbs or {}).items() if w in worlds}
        for k in (kb, *others.values()):
            if k.count("candidates") == 0:  # refuse before any work
                raise UserError(f"{k.path} holds no grasp candidates; run kbgrasp collect first")
            k.load_built_codebook(codebook)
        executor = spawn_executor(workers, backend) if runs_elsewhere(workers, 2, backend) else None
        try:
            result = evaluate(kb, sizes, seed, executor, codebook, ablations=True, users=planners,
                              worlds=tuple(worlds), world_kbs=others)
        finally:
            if executor is not None:
                executor.shutdown(cancel_futures=True)
    result["timing"]["workers"] = workers
    result["timing"]["backend"] = backend.kind
    tables = evaluation_tables(result)
    json_path = json_path or out / "evaluation.json"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write the results: {exc}") from None
    write_json(json_path, result, "the evaluation", indent=1)  # whole or not at all
    write_atomic(out / "evaluation.md", ("# Evaluation\n\n" + tables + "\n").encode(), "the tables")
    return result, tables, json_path


FIELD_DB = "kb_field.sqlite"  # the field world's knowledge base, beside kb.sqlite


def check_demo_dir(out: Path, seed: int) -> Path:
    """Refuse an unusable output directory, or a knowledge base there (either world's) made
    with another seed or not ours, before any work. Returns the paper world's knowledge base's path."""
    from kbgrasp.files import check_output

    check_output(out, "--out", directory=True)
    db = out / "kb.sqlite"
    for path in (db, out / FIELD_DB):
        if path.exists():
            check_database_path(path, must_exist=True)
            with KnowledgeBase.open(path, readonly=True) as kb:
                if kb.seed is not None and kb.seed != seed:
                    raise UserError(f"{path} holds a collection made with --seed {kb.seed}, not {seed}; "
                                    "use that seed, or another --out")
    return db


def peak_rss_mb() -> float:
    """The largest resident set of this process or any of its finished children [MB]."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, children) / 1024.0  # Linux reports KiB


def run_demo(out: Path, seed: int = 0, workers: int = 1, size: DemoSize = DEMO_QUICK,
             say: Callable[[str], None] = print, backend: Backend = LOCAL) -> Path | None:
    """The whole pipeline into ``out`` at ``size``; the report's path, or None if the
    collection was interrupted (its finished slots are kept; a rerun resumes).

    The cost is measured as the issue brief asks: wall time x the bare arm's steps/s
    (:mod:`kbgrasp.robot.yardstick`), measured at the start and again at the end of the run
    and averaged (the machine's speed drifts during a run; both figures are reported). ``backend``: where
    collect, replay and evaluate run their trials (:mod:`kbgrasp.workers`)."""
    from kbgrasp.robot.yardstick import bare_arm_steps_per_second

    db = check_demo_dir(out, seed)
    out.mkdir(parents=True, exist_ok=True)
    bare = bare_arm_steps_per_second()
    steps: dict[str, float] = {}
    started = time.perf_counter()

    n_slots = len(TRAINING_KNIVES) * len(size.collect_yaws) * len(Task)
    t = _step(say, f"collect: {n_slots} candidates ({size.name} size; finished slots are kept)")
    slots = build_slots([PRESETS[k] for k in TRAINING_KNIVES], size.collect_yaws, list(Task))
    from tqdm import tqdm

    with tqdm(total=len(slots), desc="collect", unit="slot", disable=None, dynamic_ncols=True) as bar:
        def progress(done: int, _total: int, _run: dict[str, int]) -> None:
            bar.n = done
            bar.refresh()

        summary = collect(db, slots, seed, workers=workers, progress=progress, backend=backend)
    steps["collect"] = time.perf_counter() - t
    if summary["run"]["interrupted"]:
        return None
    sl = summary["slots"]
    collect_status = paper_status = 0 if sl["exhausted"] == 0 else 1
    field_slots: dict[str, Any] | None = None
    say(f"{sl['finished']}/{sl['requested']} slots finished: {sl['candidates']} candidates "
        f"({summary['run']['slots_run']} run now)")

    t = _step(say, "build: the codebook")
    with KnowledgeBase.open(db) as kb:
        _, built = build_codebook(kb, NetworkParameters(), DEFAULT_NAME)
    say(f"built codebook {DEFAULT_NAME!r} from {built.candidates} candidates: {built.layers['grasp']} codes")
    steps["build"] = time.perf_counter() - t

    field_db = out / FIELD_DB
    worlds: tuple[str, ...] = ("paper",)
    if size.field_placements:
        t = _step(say, f"collect and build, field world: {len(TRAINING_KNIVES)} Table III knives x "
                       f"{size.field_placements} placements x 2 tasks (finished slots are kept)")
        done = collect_field(field_db, seed, size.field_placements, workers, backend)
        steps["collect field"] = time.perf_counter() - t
        if done is None:
            return None
        field_summary, field_built = done
        fs = field_slots = field_summary["slots"]
        collect_status = max(collect_status, 0 if fs["exhausted"] == 0 else 1)
        say(f"{fs['finished']}/{fs['requested']} field slots finished: {fs['candidates']} candidates; codebook "
            f"{field_built.layers['grasp']} codes")
        worlds = ("paper", "field")

    t = _step(say, f"replay: novel-1..3 x {len(size.replay_yaws)} yaws x 2 tasks, with updates")
    rrd, replay_json = out / "replay.rrd", out / "replay.json"
    for old in (rrd, replay_json):  # this run's trials replace the last run's
        old.unlink(missing_ok=True)
    queries = [Query(PRESETS[k], y, task) for k in NOVEL_KNIVES for y in size.replay_yaws for task in Task]
    replayed = replay_knowledge_base(db, DEFAULT_NAME, queries, True, workers, rrd, backend=backend)
    write_json(replay_json, {"trials": replayed["trials"], "summary": replayed["summary"]}, "the replay")
    s = replayed["summary"]
    say(f"{s['successes']}/{s['trials']} trials succeeded; {replayed['updates']} updates stored")
    steps["replay"] = time.perf_counter() - t

    t = _step(say, "evaluate: baselines, generalization, robustness, learning curve"
                   + (", the worlds side by side" if len(worlds) > 1 else ""))
    _, tables, _ = run_evaluation(db, size.evaluation, seed, workers, DEFAULT_NAME, out / "evaluation",
                                  worlds=worlds, world_dbs={"field": field_db} if "field" in worlds else None,
                                  backend=backend)
    say(tables)
    steps["evaluate"] = time.perf_counter() - t

    t = _step(say, "claims: the paper's claims (layer-4 sign, the 36, convergence, Figs. 4/5, updates"
                   + (", delta by leave-one-knife-out" if size.validation_yaws else "") + ")")
    claims_rows = run_demo_claims(out / "claims", {"kb.sqlite": db, **({FIELD_DB: field_db} if "field" in worlds
                                                                        else {})}, size, workers)
    say(claims_rows)
    steps["claims"] = time.perf_counter() - t

    t = _step(say, "report: plots, stills, videos, Rerun screenshot")
    media = make_media(replayed["trials"], out, size.video_fps)
    steps["media"] = time.perf_counter() - t
    steps["total"] = time.perf_counter() - started

    from kbgrasp.evaluation.report import write_report

    with KnowledgeBase.open(db, readonly=True) as kb:
        counts = {table: kb.count(table) for table in ("slots", "attempts", "candidates")}
    bare_end = bare_arm_steps_per_second()
    bare_start, bare = bare, 0.5 * (bare + bare_end)
    cost = {"bare_arm_steps_per_s": bare, "bare_arm_steps_per_s_start_end": [bare_start, bare_end],
            "wall_s": steps["total"], "bare_arm_steps": bare * steps["total"], "peak_rss_mb": peak_rss_mb()}
    info: dict[str, Any] = {"seed": seed, "workers": workers, "backend": backend.kind, "cpus": os.cpu_count(), "size": size.name,
                            "collect_status": collect_status, "paper_collect_status": paper_status,
                            "field_slots": field_slots, "steps_s": steps, "knowledge_base": counts,
                            "cost": cost}
    say(f"\n{size.name} demo: {cost['wall_s']:.0f} s wall x {bare:,.0f} bare-arm steps/s (the mean of "
        f"{bare_start:,.0f} at the start and {bare_end:,.0f} at the end) = "
        f"{cost['bare_arm_steps']:.2e} bare-arm-step equivalents; peak resident memory {cost['peak_rss_mb']:.0f} MB")
    return write_report(out, info, media)


def collect_field(db: Path, seed: int, placements: int, workers: int,
                  backend: Backend = LOCAL) -> tuple[dict[str, Any], Any] | None:
    """``kbgrasp collect --world field --placements N`` then ``kbgrasp build`` into ``db``: the
    six Table III knives at their seeded field placements, both tasks (a rerun resumes the
    finished slots). (the collection's summary, the build) or None if it was interrupted."""
    from kbgrasp.knowledge.collect import field_slots

    slots = field_slots(seed, None, list(Task), placements)
    from tqdm import tqdm

    with tqdm(total=len(slots), desc="collect field", unit="slot", disable=None, dynamic_ncols=True) as bar:
        def progress(done: int, _total: int, _run: dict[str, int]) -> None:
            bar.n = done
            bar.refresh()

        summary = collect(db, slots, seed, workers=workers, progress=progress, backend=backend)
    if summary["run"]["interrupted"]:
        return None
    with KnowledgeBase.open(db) as kb:
        _, built = build_codebook(kb, NetworkParameters(), DEFAULT_NAME)
    return summary, built


def run_demo_claims(out: Path, dbs: dict[str, Path], size: DemoSize, workers: int = 1) -> str:
    """The paper's claims (:mod:`kbgrasp.evaluation.claims`) on the demo's knowledge bases
    into ``out/claims.json`` (with what ran at this size, for the report) and
    ``out/convergence.png``; the claims table as markdown. The CPU-only measurements always
    run; delta by leave-one-knife-out (trials) only where ``size.validation_yaws`` is set."""
    from kbgrasp.evaluation.claims import claims_table, jsonable, render_claims, run_claims
    from kbgrasp.som.study.convergence import plot

    sets = {}
    for name, path in dbs.items():
        with KnowledgeBase.open(path, readonly=True) as kb:
            sets[f"collected seed {kb.seed} ({name})"] = kb.candidates().psi
    t = time.perf_counter()
    result = run_claims(sets, seeds=size.claims_seeds)
    out.mkdir(parents=True, exist_ok=True)
    plot([(name, c["runs"]) for name, c in result["convergence"].items()], out / "convergence.png")
    if size.validation_yaws:
        from kbgrasp.evaluation.claims import leave_one_knife_out

        with KnowledgeBase.open(dbs["kb.sqlite"], readonly=True) as kb:
            table = kb.candidates()
        result["delta_validation"] = leave_one_knife_out(table, size.validation_yaws, workers)
    result = jsonable(result)
    result["seconds"] = time.perf_counter() - t
    from kbgrasp.evaluation.claims import measured_elsewhere

    carried = measured_elsewhere(result)  # the simulated studies, from benchmarks/claims.py (no trial here)
    result["demo"] = {"size": size.name, "seeds": size.claims_seeds,
                      "validation_yaws": list(size.validation_yaws), "carried": carried,
                      "not_run": ["the code-budget sweep and the learning study (issue 14 items 2, 5: "
                                  "benchmarks/claims.py)"]
                      + ([] if size.validation_yaws else ["delta by leave-one-knife-out (--full)"])}
    write_json(out / "claims.json", result, "the claims", indent=1)
    return render_claims(claims_table(result))


def _step(say: Callable[[str], None], title: str) -> float:
    say(f"\n== {title}")
    return time.perf_counter()


# -- media: stills, videos and a Rerun screenshot of replay trials ------------------------------------


def pick_showcase(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The trials the report shows: a tool-use and a delivery success (on different knives
    where possible), and the first failure if there is one."""
    picked: list[dict[str, Any]] = []
    for task in ("tool-use", "delivery"):
        ok = [r for r in rows if r["success"] and r["task"] == task]
        other = [r for r in ok if all(r["name"] != p["name"] for p in picked)]
        if ok:
            picked.append((other or ok)[0])
    failures = [r for r in rows if not r["success"]]
    return picked + failures[:1]


def stage_ends(stages: list[str]) -> list[int]:
    """The last log sample of each stage, in order."""
    return [i for i in range(len(stages)) if i + 1 == len(stages) or stages[i + 1] != stages[i]]


def make_media(rows: list[dict[str, Any]], out: Path, fps: int = 25) -> dict[str, Any]:
    """Stills (PNG strips), MP4s and a Rerun viewer screenshot of the showcase trials, into
    ``out/img`` and ``out/video``; what was made, for the report."""
    from kbgrasp.evaluation.report import still_strip
    from kbgrasp.recording.trials import scene_of
    from kbgrasp.recording.video import render_frames, render_trial

    img, video = out / "img", out / "video"
    img.mkdir(exist_ok=True)
    video.mkdir(exist_ok=True)
    shown = []
    for row in pick_showcase(rows):
        trial = reexecute(row)
        tid = trial_id(trial)
        scene = scene_of(trial.query.placement, trial.physics)
        ends = stage_ends(trial.log.stage)
        frames = render_frames(scene, trial.log, indices=ends)
        labels = [f"{trial.log.stage[i]} end, t = {trial.log.time[i]:.2f} s" for i in ends]
        strip = still_strip(frames, labels, img / f"stills_{tid}.png",
                            f"{tid}: {'success' if trial.result.success else trial.result.reason}")
        mp4 = render_trial(scene, trial.log, video / f"{tid}.mp4", fps=fps)
        shown.append({"row": row, "trial_id": tid, "stills": strip, "mp4": mp4,
                      "same_outcome": trial.result.success == row["success"]
                      and (row["success"] or trial.result.reason == row["failure_reason"]),
                      "log": trial.log, "trial": trial})
    showcase = record_showcase(shown, out / "showcase.rrd")
    return {"shown": shown, "showcase_rrd": showcase,
            "screenshot": rerun_screenshot(showcase, shown, img / "rerun_viewer.png")}


def record_showcase(shown: list[dict[str, Any]], path: Path) -> Path | None:
    """The pictured trials again in a small .rrd of their own (the same trial ids as in
    replay.rrd): the viewer opens it in seconds, where the full replay.rrd is ~120 MB."""
    from kbgrasp.planner.session import replay_info
    from kbgrasp.recording.trials import TrialRecorder

    if not shown:
        return None
    path.unlink(missing_ok=True)
    recorder = TrialRecorder(path, resume=False)
    try:
        for item in shown:
            trial = item["trial"]
            recorder.log(item["trial_id"], trial.query.placement, trial.physics, trial.log, trial.result,
                         replay_info(trial))
    finally:
        recorder.close()
    return path


def rerun_screenshot(rrd: Path | None, shown: list[dict[str, Any]], png: Path) -> dict[str, Any]:
    """The Rerun viewer's own headless screenshot of the first showcase trial half way through
    its lift; a note instead when the viewer cannot run (no Vulkan, ...)."""
    from kbgrasp.recording.trials import scene_of
    from kbgrasp.recording.viewer import viewer_screenshot

    if not shown:
        return {"png": None, "note": "no recorded trial to show"}
    first = shown[0]
    log = first["log"]
    lift = [i for i, s in enumerate(log.stage) if s == "lift"] or list(range(len(log.time)))
    at = log.time[lift[len(lift) // 2]]
    trial = first["trial"]
    return viewer_screenshot(rrd, first["trial_id"], at, scene_of(trial.query.placement, trial.physics).model, png)
