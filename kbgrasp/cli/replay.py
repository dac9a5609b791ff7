"""``kbgrasp replay``: grasp knives (by default the novel ones of Table IV) with the codebook."""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from kbgrasp.cli.options import (
    add_codebook,
    TRAINING_YAWS_DEG,
    add_db,
    add_json,
    add_knife,
    add_rrd,
    add_tasks,
    add_workers,
    add_yaws,
    knives_or_default,
)
from kbgrasp.errors import UserError
from kbgrasp.knife.dims import NOVEL_KNIVES, knife_label
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.planner.replay import Query, ReplayTrial, replay
from kbgrasp.som import Codebook, GrowthCapWarning
from kbgrasp.workers import spawn_executor


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay",
        help="grasp knives with the codebook, learning from each success",
        description=(
            "For each knife, yaw and task, select a code by eq 13 (nearest task, dims and orientation), "
            "execute its grasp in MuJoCo with the same execution and task tests as collection, and "
            "update the codebook in the knowledge base after each success (Section V-B) unless "
            "--no-update. Updates are applied after rounds of 8 trials, so results do not depend on "
            "--workers; several replay processes may update one knowledge base at once. Defaults: the "
            "Table IV knives novel-1..3, the 36 training yaws, both tasks. Headless."
        ),
    )
    add_db(parser)
    add_codebook(parser, "the codebook to use")
    add_knife(parser, default=",".join(NOVEL_KNIVES))
    add_yaws(parser)
    add_tasks(parser)
    parser.add_argument("--no-update", action="store_true", help="do not learn from the successes")
    add_workers(parser)
    add_rrd(parser)
    add_json(parser)
    parser.add_argument("--video", type=Path, metavar="DIR", help="render an MP4 of each trial into DIR (slow)")
    parser.set_defaults(func=run)


def check_output(path: Path | None, option: str, directory: bool = False) -> None:
    """Refuse an output path that cannot be written, before any work is done."""
    if path is None:
        return
    parent = path if directory else (path.parent if str(path.parent) else Path("."))
    if not directory and path.is_dir():
        raise UserError(f"{option} {path} is a directory")
    if directory and path.exists() and not path.is_dir():
        raise UserError(f"{option} {path} is not a directory")
    probe = parent if parent.exists() else parent.parent
    if not probe.is_dir():
        raise UserError(f"{option} {path}: directory {probe} does not exist")


def trial_row(trial: ReplayTrial) -> dict[str, Any]:
    r = trial.result
    slip = r.metrics.get("slip", {})
    return {
        "knife": list(trial.query.knife.as_cm), "name": knife_label(trial.query.knife),
        "yaw_deg": trial.query.yaw_deg, "task": trial.query.task.value, "code": trial.code,
        "success": r.success, "failure_stage": None if r.success else r.stage,
        "failure_reason": None if r.success else r.reason,
        "max_slip_mm": 1000 * slip["max_slip"] if "max_slip" in slip else None,
        "max_rotation_deg": math.degrees(slip["max_rotation"]) if "max_rotation" in slip else None,
        "sim_time": r.sim_time, "wall_time": r.wall_time, "step_time": r.step_time,
        "grasp": trial.grasp.tolist(),  # G as commanded: the trial again is execute_grasp(query, grasp)
    }


def summary_of(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    successes = sum(r["success"] for r in rows)
    return {"trials": n, "successes": successes, "rate": successes / n if n else None}


class KnowledgeBaseLearner:
    """Learns a round's successes into the stored codebook, atomically (no update is lost
    when another replay process updates the same codebook at the same time)."""

    def __init__(self, kb: KnowledgeBase, name: str) -> None:
        self.kb, self.name = kb, name
        self.updates = 0

    def __call__(self, _codebook: Codebook, candidates: list[np.ndarray]) -> Codebook:
        def learn(codebook: Codebook) -> None:
            for psi in candidates:
                codebook.update(psi)

        updated, _ = self.kb.update_codebook(self.name, learn, len(candidates))
        self.updates += len(candidates)
        return updated


def run(args: argparse.Namespace) -> int:
    check_output(args.rrd, "--rrd")
    check_output(args.json, "--json")
    check_output(args.video, "--video", directory=True)
    knives = knives_or_default(args.knife, NOVEL_KNIVES)
    yaws = args.yaws or list(TRAINING_YAWS_DEG)
    queries = [Query(k, float(y), t) for k in knives for y in yaws for t in args.tasks]
    record = args.rrd is not None or args.video is not None
    with KnowledgeBase.open(args.db) as kb, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GrowthCapWarning)
        if kb.count("candidates") == 0:
            raise UserError(f"{args.db} holds no grasp candidates; run kbgrasp collect first")
        if args.codebook not in kb.codebook_names():
            raise UserError(f"{args.db} holds no codebook named {args.codebook!r}; run kbgrasp build first")
        codebook, params = kb.load_codebook(args.codebook)
        learner = None if args.no_update else KnowledgeBaseLearner(kb, args.codebook)
        print(f"codebook {args.codebook!r}: {codebook.n_codes} codes ({params.get('updates', 0)} updates so far)")
        rows = _replay(codebook, queries, learner, args, record)
    stopped = sum(issubclass(w.category, GrowthCapWarning) for w in caught)
    summary = summary_of(rows)
    print(f"{summary['successes']}/{summary['trials']} trials succeeded ({100 * (summary['rate'] or 0):.1f} %)"
          + ("" if learner is None else f"; {learner.updates} updates stored in {args.db}"))
    if stopped:
        print(f"note: during the updates the growing dynamics stopped early {stopped} time(s) "
              "(a cycle or the step cap; docs/paper-notes.md)")
    if args.json:
        args.json.write_text(json.dumps({"trials": rows, "summary": summary}, indent=2))
    return 0


def _replay(codebook: Codebook, queries: list[Query], learner, args: argparse.Namespace,
            record: bool) -> list[dict[str, Any]]:

    writer = _open_recording(args.rrd) if args.rrd else None
    if args.video:
        args.video.mkdir(parents=True, exist_ok=True)
    executor = spawn_executor(args.workers) if args.workers > 1 and len(queries) > 1 else None
    rows: list[dict[str, Any]] = []
    print(f"{'knife':<14} {'yaw':>6} {'task':<9} {'code':>5} {'result':<6} note")
    try:
        trials = replay(codebook, queries, learner, executor, record=record)
        for trial in tqdm(trials, total=len(queries), desc="replay", unit="trial", leave=False, disable=None):
            row = trial_row(trial)
            rows.append(row)
            note = "" if row["success"] else f"{row['failure_stage']}: {row['failure_reason']}"
            tqdm.write(f"{row['name']:<14} {row['yaw_deg']:>6g} {row['task']:<9} {row['code']:>5} "
                       f"{'ok' if row['success'] else 'FAIL':<6} {note}")
            if record:
                _record(trial, writer, args.video)
    finally:
        if executor is not None:
            executor.shutdown(cancel_futures=True)
        if writer is not None:
            writer.close()
    return rows


def _open_recording(path: Path):
    from kbgrasp.recording import rerun as recording

    try:
        return recording.RrdWriter(path, append=path.exists())
    except Exception as exc:  # noqa: BLE001 - rerun raises assorted types for a foreign file
        raise UserError(f"cannot record into {path}: {exc}") from None


def trial_id(trial: ReplayTrial) -> str:
    q = trial.query
    return f"replay_{knife_label(q.knife)}_yaw{q.yaw_deg:g}_{q.task.value}"


def _record(trial: ReplayTrial, writer, video_dir: Path | None) -> None:
    from kbgrasp.sim.scene import SceneConfig, build_scene

    if trial.log is None or not trial.log.time:
        return
    q = trial.query
    scene = build_scene(SceneConfig(q.knife, q.yaw_deg))
    if writer is not None:
        info = {"knife": knife_label(q.knife), "dims_cm": q.knife.as_cm, "yaw_deg": q.yaw_deg,
                "task": q.task.value, "code": trial.code, "executed G": trial.grasp}
        writer.log_trial(trial_id(trial), scene, trial.log, trial.result, info)
    if video_dir is not None:
        from kbgrasp.recording.video import render_trial

        render_trial(scene, trial.log, video_dir / f"{trial_id(trial)}.mp4")
