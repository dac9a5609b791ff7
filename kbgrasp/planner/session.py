"""A replay session against a knowledge base: the stored codebook selects, the robot
executes, each round's successes update the stored codebook, and every trial becomes a
JSON row (and, if asked, a Rerun timeline and an MP4).

The JSON file and the knowledge base move in step, round by round
(:class:`ResultsJournal`): the JSON with a round's rows is written (atomically) inside
the round's update transaction, just before its COMMIT, so the knowledge base never
holds an update whose trials the JSON does not report. If the commit fails, the JSON is
put back to the rounds that are stored. A stop (SIGINT/SIGTERM) ends the session at the
next trial boundary, after the last whole round is in both. Only a SIGKILL landing
between the JSON's rename and the COMMIT (a few milliseconds per round) can leave the
JSON one round ahead of the knowledge base; it can never be behind.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from kbgrasp import interrupt
from kbgrasp.errors import UserError, shown
from kbgrasp.files import write_json
from kbgrasp.knife.dims import knife_label
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.planner.learner import KnowledgeBaseLearner
from kbgrasp.planner.ours import CodebookPlanner
from kbgrasp.planner.replay import ROUND_SIZE, Query, ReplayTrial, replay
from kbgrasp.som import GrowthCapWarning
from kbgrasp.workers import LOCAL, Backend, runs_elsewhere, spawn_executor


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
        **({"tried": list(trial.tried)} if len(trial.tried) > 1 else {}),  # exploration: codes executed, in order
        **({"perception": trial.perception} if trial.perception is not None else {}),  # true vs perceived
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


@dataclass
class ResultsJournal:
    """The replay JSON (``{"trials": rows, "summary": ...}``), rewritten after every round.

    While the run is under way the file also holds ``"partial"`` (rounds done, trials
    planned); the finished file is exactly what a run without it wrote. ``kept`` is what
    the knowledge base holds; :meth:`restore` puts the file back to it after a failure.
    """

    path: Path | None
    planned: int
    kept: list[dict[str, Any]] = field(default_factory=list)
    written: int = -1  # rows in the file now (-1: not written yet)

    def write(self, rows: list[dict[str, Any]]) -> None:
        if self.path is None:
            return
        document: dict[str, Any] = {"trials": rows, "summary": summary_of(rows)}
        if len(rows) < self.planned:
            document["partial"] = {"trials": len(rows), "rounds": -(-len(rows) // ROUND_SIZE),
                                   "trials_planned": self.planned,
                                   "note": "the run has not finished (or was stopped): these are its whole "
                                           "rounds, each learned into the knowledge base if updating"}
        write_json(self.path, document, "--json")
        self.written = len(rows)

    def keep(self, rows: list[dict[str, Any]]) -> None:
        self.kept = list(rows)

    def restore(self) -> None:
        """Best effort: the file back to the rows the knowledge base holds."""
        if self.path is not None and self.written != len(self.kept):
            try:
                self.write(self.kept)
            except UserError:
                pass


def replay_knowledge_base(db: Path, codebook_name: str, queries: Sequence[Query], update: bool = True,
                          workers: int = 1, rrd: Path | None = None, video: Path | None = None,
                          on_start: Callable[[int, dict[str, Any]], None] | None = None,
                          on_row: Callable[[dict[str, Any]], None] | None = None,
                          json_path: Path | None = None, max_attempts: int = 1,
                          backend: Backend = LOCAL, camera_seed: int | None = None) -> dict[str, Any]:
    """Replay ``queries`` with the stored codebook ``codebook_name`` of ``db``.

    Returns ``{"trials": rows, "summary": ..., "updates": n, "growth_stops": n}``.
    ``on_start(n_codes, parameters)`` is called once the codebook is loaded, ``on_row(row)``
    after each trial (in query order). ``json_path``: the results file, written before
    the first trial (so an unwritable one fails first) and after every round
    (:class:`ResultsJournal`). Without ``update`` the knowledge base is opened read-only.
    ``max_attempts``: exploration on failure (:func:`kbgrasp.planner.replay.explore`).
    ``backend``: where the trials run (:mod:`kbgrasp.workers`); rounds keep their order.
    ``camera_seed``: ``--perception camera`` (:func:`kbgrasp.planner.replay.replay`).

    Raises:
        UserError: no candidates or no such codebook in ``db``, or it cannot be used.
        Interrupted: a stop request; the message says what was kept.
    """
    record = rrd is not None or video is not None
    rows: list[dict[str, Any]] = []
    journal = ResultsJournal(json_path, len(queries))
    with KnowledgeBase.open(db, readonly=not update) as kb, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GrowthCapWarning)
        if kb.count("candidates") == 0:
            raise UserError(f"{shown(db)} holds no grasp candidates; run kbgrasp collect first")
        if codebook_name not in kb.codebook_names():
            raise UserError(f"{shown(db)} holds no codebook named {codebook_name!r}; run kbgrasp build first")
        codebook, params = kb.load_codebook(codebook_name)
        learner = KnowledgeBaseLearner(kb, codebook_name, "oracle" if camera_seed is None else "camera") \
            if update else None
        journal.write(rows)
        if on_start:
            on_start(codebook.n_codes, params)
        recorder = None
        if rrd is not None:
            from kbgrasp.recording.trials import TrialRecorder

            recorder = TrialRecorder(rrd, resume=False)
        if video is not None:
            video.mkdir(parents=True, exist_ok=True)

        def on_round(trials: list[ReplayTrial]) -> None:
            if learner is None or all(t.psi is None for t in trials):  # nothing to commit: report now
                journal.write(rows)
                journal.keep(rows)

        def learn(codebook, successes):
            done = list(rows)
            updated = learner(codebook, successes, before_commit=lambda: journal.write(done))
            journal.keep(done)
            return updated

        executor = spawn_executor(workers, backend) if runs_elsewhere(workers, len(queries), backend) else None
        try:
            with interrupt.at_boundaries():
                planner = CodebookPlanner.prefit(codebook, learn=learner is not None, learner=learn, params=params)
                for trial in replay(planner, queries, executor, record=record, on_round=on_round,
                                    max_attempts=max_attempts, camera_seed=camera_seed):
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
        except interrupt.Interrupted as exc:
            journal.restore()
            raise interrupt.Interrupted(_kept_message(journal, db, json_path, learner), exc.signum) from None
        except BaseException:
            journal.restore()
            raise
        finally:
            if executor is not None:
                executor.shutdown(cancel_futures=True)
            if recorder is not None:
                recorder.close()
    stops = sum(issubclass(w.category, GrowthCapWarning) for w in caught)
    return {"trials": rows, "summary": summary_of(rows), "updates": learner.updates if learner else 0,
            "growth_stops": stops}


def _kept_message(journal: ResultsJournal, db: Path, json_path: Path | None, learner) -> str:
    n = len(journal.kept)
    where = f" are in {shown(json_path)}" if json_path is not None else " ran"
    learned = f", and their {learner.updates} updates in {shown(db)}" if learner is not None else ""
    return (f"the {n} trials of the {-(-n // ROUND_SIZE)} whole rounds before the stop{where}{learned}; "
            "the round under way was dropped")
