"""``kbgrasp collect``: sample and execute grasps for every (knife, yaw, task) slot and store
the candidates in the grasp knowledge base (Section VI-B; docs/collection.md).

Slots run in a process pool (``spawn`` start method: no forked MuJoCo or thread state);
each worker returns its :class:`~kbgrasp.knowledge.collection.SlotOutcome` and the main process is
the only writer of the database (one transaction per slot) and of the ``.rrd`` file.
A slot's attempts depend only on the seed and the slot (:func:`kbgrasp.knowledge.collection.slot_rng`),
and exports are sorted, so the result does not depend on the worker count or on resumes.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import sys
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from kbgrasp.cli.options import (
    DEFAULT_DB,
    TRAINING_YAWS_DEG,
    add_db,
    add_json,
    add_knife,
    add_rrd,
    add_seed,
    add_tasks,
    add_workers,
    add_yaws,
    integer,
    knives_or_default,
)
from kbgrasp.knowledge.collection import DEFAULT_MAX_ATTEMPTS, Slot, SlotOutcome, collect_slot
from kbgrasp.errors import UserError
from kbgrasp.knife.dims import TRAINING_KNIVES, KnifeDims, knife_label
from kbgrasp.knowledge.store import KnowledgeBase, SlotStatus, check_database_path
from kbgrasp.tasks import Task
from kbgrasp.workers import spawn_pool

def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "collect",
        help="collect grasp candidates (knife x yaw x task) into the knowledge base",
        description=(
            "For each knife, yaw and task, sample grasps suited to the task and execute them in "
            "MuJoCo until one succeeds (or the attempt cap), and store the candidate psi = (T, D, O, G) "
            "and every attempt in an SQLite knowledge base. With no options: the paper's 432 "
            "(train-1..train-6 x yaws 0,10,...,350 x delivery, tool-use). Re-running resumes: "
            "finished slots are skipped (a slot that used up its attempts is retried only with a "
            "higher --max-attempts). Ctrl-C keeps every finished slot. Exit status 1 if a slot "
            "found no grasp. docs/collection.md describes the sampler and the database."
        ),
    )
    add_knife(parser, default=",".join(TRAINING_KNIVES))
    add_yaws(parser)
    add_tasks(parser)
    add_seed(parser)
    add_workers(parser)
    parser.add_argument("--max-attempts", type=integer("max attempts", 1), default=DEFAULT_MAX_ATTEMPTS,
                        metavar="N", help=f"attempts per slot before it counts as failed (default: "
                                          f"{DEFAULT_MAX_ATTEMPTS})")
    add_db(parser)
    parser.set_defaults(db=None)  # None: the default path, whose directory is created
    add_rrd(parser)
    add_json(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


# -- slots ------------------------------------------------------------------------------------------


def build_slots(knives: Sequence[KnifeDims], yaws: Sequence[float], tasks: Sequence[Task]) -> list[Slot]:
    """Every (knife, yaw, task) in the given order, duplicates (same key) dropped."""
    seen: dict[str, Slot] = {}
    for knife in knives:
        for yaw in yaws:
            for task in tasks:
                slot = Slot(knife, float(yaw), Task(task))
                seen.setdefault(slot.key, slot)
    return list(seen.values())


def is_finished(status: SlotStatus | None, max_attempts: int) -> bool:
    """A slot is done when it has a candidate, or failed after at least ``max_attempts``."""
    return status is not None and (status.success or status.attempts >= max_attempts)


# -- running ----------------------------------------------------------------------------------------


def _run_slot(job: tuple[Slot, int, int, bool]) -> SlotOutcome:
    slot, seed, max_attempts, record = job
    return collect_slot(slot, seed, max_attempts=max_attempts, record=record)


def run_slots(slots: Sequence[Slot], seed: int, max_attempts: int, workers: int,
              record: bool = False) -> Iterator[SlotOutcome]:
    """Outcomes of ``slots`` as they finish (any order). Close the iterator (or let an
    exception pass through it) and the pool is terminated."""
    jobs = [(slot, seed, max_attempts, record) for slot in slots]
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield _run_slot(job)
        return
    pool = spawn_pool(min(workers, len(jobs)))
    try:
        yield from pool.imap_unordered(_run_slot, jobs, chunksize=1)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def trial_id(slot: Slot, attempt: int) -> str:
    """The timeline name of one attempt in the .rrd, e.g. ``train-1_yaw30_delivery_a0``."""
    return f"{knife_label(slot.knife)}_yaw{slot.yaw_deg:g}_{slot.task.value}_a{attempt}"


class Recorder:
    """Writes every attempt's TrialLog into one .rrd (main process only)."""

    def __init__(self, path: Path, seed: int) -> None:
        from kbgrasp.recording import rerun as recording

        self.seed = seed
        append = path.exists()
        try:
            self.known = set(recording.recorded_trials(path)) if append else set()
            self.writer = recording.RrdWriter(path, append=append)
        except Exception as exc:  # noqa: BLE001 - rerun raises assorted types for a truncated or foreign file
            raise UserError(f"cannot record into {path}: {exc}") from None

    def log(self, outcome: SlotOutcome) -> None:
        from kbgrasp.sim.scene import SceneConfig, build_scene

        slot = outcome.slot
        fresh = [a for a in outcome.attempts if a.log is not None and trial_id(slot, a.index) not in self.known]
        if not fresh:
            return
        scene = build_scene(SceneConfig(slot.knife, slot.yaw_deg))
        for attempt in fresh:
            if not attempt.log.time:
                continue
            info = {"knife": knife_label(slot.knife), "dims_cm": slot.knife.as_cm, "yaw_deg": slot.yaw_deg,
                    "task": slot.task.value, "seed": self.seed, "attempt": attempt.index,
                    "commanded G": attempt.grasp}
            tid = trial_id(slot, attempt.index)
            self.writer.log_trial(tid, scene, attempt.log, attempt.result, info)
            self.known.add(tid)

    def close(self) -> None:
        self.writer.close()


# -- summary ----------------------------------------------------------------------------------------

_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def reason_pattern(reason: str) -> str:
    """A failure reason with its numbers masked, so alike failures count together."""
    return _NUMBER.sub("#", reason)


def summarize(kb: KnowledgeBase, slots: Sequence[Slot], max_attempts: int) -> dict[str, Any]:
    """Figures over the requested slots as the database has them now."""
    finished = kb.finished_slots()
    keys = [s.key for s in slots]
    mine = {k: finished[k] for k in keys if k in finished}
    done = {k: v for k, v in mine.items() if is_finished(v, max_attempts)}
    rows = kb.attempt_rows(mine)
    n_attempts = len(rows)
    successes = sum(r["success"] for r in rows)
    per_slot = [v.attempts for v in mine.values()]
    failed = [r for r in rows if not r["success"]]
    by_stage = Counter(r["stage"] for r in failed)
    by_reason = Counter(f"{r['stage']}: {reason_pattern(r['reason'])}" for r in failed)
    wall = sum(r["wall_time"] for r in rows)
    step = sum(r["step_time"] for r in rows)
    return {
        "database": str(kb.path),
        "seed": kb.seed,
        "max_attempts": max_attempts,
        "slots": {
            "requested": len(keys),
            "finished": len(done),
            "candidates": sum(v.success for v in mine.values()),
            "exhausted": sum(not v.success for v in done.values()),
            "unfinished": len(keys) - len(done),
        },
        "attempts": {
            "total": n_attempts,
            "successes": successes,
            "success_rate": successes / n_attempts if n_attempts else None,
            "per_slot_mean": sum(per_slot) / len(per_slot) if per_slot else None,
            "per_slot_max": max(per_slot) if per_slot else None,
            "per_slot_histogram": {str(k): v for k, v in sorted(Counter(per_slot).items())},
        },
        "failures_by_stage": dict(sorted(by_stage.items(), key=lambda kv: (-kv[1], kv[0]))),
        "failure_reasons": dict(sorted(by_reason.items(), key=lambda kv: (-kv[1], kv[0]))),
        "trial_time": {
            "sim_s": sum(r["sim_time"] for r in rows),
            "wall_s": wall,
            "mj_step_s": step,
            "mj_step_fraction": step / wall if wall else None,
        },
    }


def format_summary(s: dict[str, Any]) -> str:
    sl, at, run = s["slots"], s["attempts"], s["run"]
    lines = [
        f"{sl['finished']}/{sl['requested']} slots finished in {s['database']}: {sl['candidates']} candidates, "
        f"{sl['exhausted']} without a grasp after {s['max_attempts']} attempts"
        + (f", {sl['unfinished']} unfinished" if sl["unfinished"] else "")
        + f" ({run['slots_run']} run now, {run['slots_skipped']} already done)",
    ]
    if at["total"]:
        lines.append(f"attempts: {at['total']}, per-attempt success rate {100 * at['success_rate']:.1f} %; "
                     f"attempts per slot: mean {at['per_slot_mean']:.2f}, max {at['per_slot_max']}")
    if s["failures_by_stage"]:
        lines.append("failed attempts by stage: "
                     + ", ".join(f"{stage} {n}" for stage, n in s["failures_by_stage"].items()))
        for reason, n in s["failure_reasons"].items():
            lines.append(f"  {n:4d}  {reason}")
    rate = f" ({run['trials_per_s']:.2f} trials/s)" if run["trials_per_s"] else ""
    frac = s["trial_time"]["mj_step_fraction"]
    lines.append(f"wall time {run['wall_s']:.1f} s for {run['attempts_run']} attempts on {run['workers']} "
                 f"worker(s){rate}" + (f"; {100 * frac:.0f} % of trial time inside mj_step" if frac else ""))
    return "\n".join(lines)


# -- the command --------------------------------------------------------------------------------------


def _check_output_dir(path: Path | None, option: str) -> None:
    if path is None:
        return
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UserError(f"{option} {path} is a directory")
    if not parent.is_dir():
        raise UserError(f"{option} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UserError(f"{option} {path}: directory {parent} is not writable")


def resolve_db(db: Path | None) -> Path:
    """The user's --db, checked; or the default path, its directory created."""
    if db is None:
        DEFAULT_DB.parent.mkdir(parents=True, exist_ok=True)
        return DEFAULT_DB
    check_database_path(db, must_exist=False)
    return db


def run(args: argparse.Namespace) -> int:
    knives = knives_or_default(args.knife, TRAINING_KNIVES)
    yaws = args.yaws if args.yaws is not None else list(TRAINING_YAWS_DEG)
    slots = build_slots(knives, yaws, args.tasks)
    _check_output_dir(args.json, "--json")
    _check_output_dir(args.rrd, "--rrd")
    db = resolve_db(args.db)
    started = time.perf_counter()
    with KnowledgeBase.open(db, create=True) as kb:
        kb.bind_seed(args.seed)
        finished = kb.finished_slots()
        todo = [s for s in slots if not is_finished(finished.get(s.key), args.max_attempts)]
        run_info = {"workers": args.workers, "slots_run": 0, "slots_skipped": len(slots) - len(todo),
                    "attempts_run": 0, "successes_run": 0}
        recorder = Recorder(args.rrd, args.seed) if args.rrd is not None and todo else None
        bar = tqdm(total=len(slots), initial=len(slots) - len(todo), desc="collect", unit="slot",
                   disable=args.quiet, mininterval=0.5, dynamic_ncols=True)
        interrupted = False
        try:
            with contextlib.closing(run_slots(todo, args.seed, args.max_attempts, args.workers,
                                              record=recorder is not None)) as outcomes:
                for outcome in outcomes:
                    kb.record_slot(outcome, args.max_attempts)
                    if recorder is not None:
                        recorder.log(outcome)
                    run_info["slots_run"] += 1
                    run_info["attempts_run"] += len(outcome.attempts)
                    run_info["successes_run"] += int(outcome.success)
                    bar.set_postfix(candidates=run_info["successes_run"], attempts=run_info["attempts_run"],
                                    refresh=False)
                    bar.update(1)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
            if recorder is not None:
                recorder.close()
        wall = time.perf_counter() - started
        if interrupted:
            print(f"kbgrasp collect: interrupted; {run_info['slots_run']} slots finished in this run are saved "
                  f"in {db}, run the same command again to resume", file=sys.stderr)
            return 130
        run_info["wall_s"] = wall
        run_info["trials_per_s"] = run_info["attempts_run"] / wall if run_info["attempts_run"] else None
        summary = summarize(kb, slots, args.max_attempts)
    summary["run"] = run_info
    print(format_summary(summary))
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(summary, indent=2) + "\n")
        except OSError as exc:
            raise UserError(f"cannot write {args.json}: {exc.strerror}") from None
    return 0 if summary["slots"]["exhausted"] == 0 else 1
