"""A replay session against a knowledge base: the stored codebook selects, the robot
executes, each round's successes update the stored codebook, and every trial becomes a
JSON row (and, if asked, a Rerun timeline and an MP4)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from kbgrasp.errors import UserError
from kbgrasp.knife.dims import knife_label
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.planner.learner import KnowledgeBaseLearner
from kbgrasp.planner.replay import Query, ReplayTrial, replay
from kbgrasp.som import GrowthCapWarning
from kbgrasp.workers import spawn_executor


def trial_row(trial: ReplayTrial) -> dict[str, Any]:
    """One replay trial as a JSON row: enough to execute it again (:func:`reexecute`)."""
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


def reexecute(row: dict[str, Any], record: bool = True) -> ReplayTrial:
    """The trial of a replay JSON row again: the same query and commanded G give the same
    trial (the simulation is deterministic), whatever the codebook was at the time."""
    from kbgrasp.knife.dims import KnifeDims
    from kbgrasp.planner.replay import execute_grasp
    from kbgrasp.tasks import Task

    query = Query(KnifeDims(*row["knife"]), float(row["yaw_deg"]), Task(row["task"]))
    return execute_grasp(query, row["grasp"], row["code"], record=record)


def summary_of(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    successes = sum(r["success"] for r in rows)
    return {"trials": n, "successes": successes, "rate": successes / n if n else None}


def trial_id(trial: ReplayTrial) -> str:
    """The timeline name of a replay trial in the .rrd and its video's file name."""
    q = trial.query
    return f"replay_{knife_label(q.knife)}_yaw{q.yaw_deg:g}_{q.task.value}"


def replay_info(trial: ReplayTrial) -> dict[str, Any]:
    from kbgrasp.recording.trials import trial_info

    return trial_info(trial.query.placement, trial.query.task, code=trial.code, **{"executed G": trial.grasp})


def replay_knowledge_base(db: Path, codebook_name: str, queries: Sequence[Query], update: bool = True,
                          workers: int = 1, rrd: Path | None = None, video: Path | None = None,
                          on_start: Callable[[int, dict[str, Any]], None] | None = None,
                          on_row: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Replay ``queries`` with the stored codebook ``codebook_name`` of ``db``.

    Returns ``{"trials": rows, "summary": ..., "updates": n, "growth_stops": n}``.
    ``on_start(n_codes, parameters)`` is called once the codebook is loaded, ``on_row(row)``
    after each trial (in query order).

    Raises:
        UserError: no candidates or no such codebook in ``db``.
    """
    record = rrd is not None or video is not None
    rows: list[dict[str, Any]] = []
    with KnowledgeBase.open(db) as kb, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GrowthCapWarning)
        if kb.count("candidates") == 0:
            raise UserError(f"{db} holds no grasp candidates; run kbgrasp collect first")
        if codebook_name not in kb.codebook_names():
            raise UserError(f"{db} holds no codebook named {codebook_name!r}; run kbgrasp build first")
        codebook, params = kb.load_codebook(codebook_name)
        learner = KnowledgeBaseLearner(kb, codebook_name) if update else None
        if on_start:
            on_start(codebook.n_codes, params)
        recorder = None
        if rrd is not None:
            from kbgrasp.recording.trials import TrialRecorder

            recorder = TrialRecorder(rrd, resume=False)
        if video is not None:
            video.mkdir(parents=True, exist_ok=True)
        executor = spawn_executor(workers) if workers > 1 and len(queries) > 1 else None
        try:
            for trial in replay(codebook, queries, learner, executor, record=record):
                row = trial_row(trial)
                rows.append(row)
                if on_row:
                    on_row(row)
                if record and trial.log is not None and trial.log.time:
                    if recorder is not None:
                        recorder.log(trial_id(trial), trial.query.placement, trial.physics, trial.log,
                                     trial.result, replay_info(trial))
                    if video is not None:
                        from kbgrasp.recording.trials import render_video

                        render_video(trial.query.placement, trial.physics, trial.log,
                                     video / f"{trial_id(trial)}.mp4")
        finally:
            if executor is not None:
                executor.shutdown(cancel_futures=True)
            if recorder is not None:
                recorder.close()
    stops = sum(issubclass(w.category, GrowthCapWarning) for w in caught)
    return {"trials": rows, "summary": summary_of(rows), "updates": learner.updates if learner else 0,
            "growth_stops": stops}
