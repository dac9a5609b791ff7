"""The collection run: every requested slot executed (resuming what the knowledge base
already holds) in a process pool, each outcome written by this process alone.

Slots run in spawned worker processes (no forked MuJoCo or thread state); each returns
its :class:`~kbgrasp.knowledge.collection.SlotOutcome`, and the driver is the only writer
of the database (one transaction per slot) and of the ``.rrd`` file. A slot's attempts
depend only on the seed and the slot (:func:`~kbgrasp.knowledge.collection.slot_rng`),
and exports are sorted, so the result does not depend on the worker count or on resumes.

SIGINT/SIGTERM (:mod:`kbgrasp.interrupt`) stop the run at the next trial boundary: a
slot running here stops between two attempts, pool workers are stopped, and every slot
finished so far is already committed. An unfinished slot leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import re
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from kbgrasp import interrupt
from kbgrasp.knife.dims import KnifeDims, canonical_yaw, knife_label
from kbgrasp.knowledge.collection import DEFAULT_MAX_ATTEMPTS, Slot, SlotOutcome, collect_slot
from kbgrasp.knowledge.store import KnowledgeBase, SlotStatus, check_seed
from kbgrasp.machine import machine_info
from kbgrasp.tasks import Task
from kbgrasp.workers import LOCAL, Backend, runs_elsewhere, spawn_pool


POLL_S = 0.2  # [s] how often the driver looks for a stop request while the pool works


def build_slots(knives: Sequence[KnifeDims], yaws: Sequence[float], tasks: Sequence[Task]) -> list[Slot]:
    """Every (knife, yaw, task) in the given order, yaws taken to [0, 360), duplicates
    (same key: ``-0`` and ``720`` are ``0``) dropped."""
    seen: dict[str, Slot] = {}
    for knife in knives:
        for yaw in yaws:
            for task in tasks:
                slot = Slot(knife, canonical_yaw(yaw), Task(task))
                seen.setdefault(slot.key, slot)
    return list(seen.values())


def field_slots(seed: int, knives: Sequence[KnifeDims] | None, tasks: Sequence[Task],
                per_knife: int | None = None, at: tuple[float, float] | None = None,
                yaws: Sequence[float] | None = None) -> list[Slot]:
    """The field world's slots: each knife at its seeded placements drawn from the reachable
    set (:func:`kbgrasp.world.training_placements`, ``per_knife`` each, default 36), or, with
    ``at``, at that position for each of ``yaws``.

    Raises:
        PlacementError: a placement at ``at`` is outside the reachable set (nothing is run or written).
    """
    from kbgrasp.sim.scene import Placement
    from kbgrasp.world import PlacementError, check_placement, training_placements
    from kbgrasp.world.sampling import PLACEMENTS_PER_KNIFE

    if at is not None:
        from kbgrasp.knife.dims import PRESETS
        from kbgrasp.world.sampling import FIELD_KNIVES

        knives = list(knives) if knives else [PRESETS[k] for k in FIELD_KNIVES]
        placements = []
        for knife in knives:
            for yaw in (yaws if yaws is not None else [0.0]):
                p = Placement(knife, canonical_yaw(yaw), x=float(at[0]), y=float(at[1]), world="field")
                try:
                    placements.append(check_placement(p))
                except PlacementError as exc:
                    raise PlacementError(f"--at {at[0]:g},{at[1]:g}: {exc}") from None
    else:
        placements = training_placements(seed, knives, per_knife or PLACEMENTS_PER_KNIFE)
    seen: dict[str, Slot] = {}
    for placement in placements:
        for task in tasks:
            slot = Slot.of(placement, Task(task))
            seen.setdefault(slot.key, slot)
    return list(seen.values())


def is_finished(status: SlotStatus | None, max_attempts: int) -> bool:
    """A slot is done when it has a candidate, or failed after at least ``max_attempts``."""
    return status is not None and (status.success or status.attempts >= max_attempts)


def _run_slot(job: tuple) -> SlotOutcome:
    slot, seed, max_attempts, record, *camera = job
    seen = {"camera": True} if camera and camera[0] else {}  # an oracle slot is called as it always was
    outcome = collect_slot(slot, seed, max_attempts=max_attempts, record=record, **seen)
    outcome.machine = machine_info()
    return outcome


def run_slots(slots: Sequence[Slot], seed: int, max_attempts: int, workers: int,
              record: bool = False, backend: Backend = LOCAL, camera: bool = False) -> Iterator[SlotOutcome]:
    """Outcomes of ``slots`` as they finish (any order). Close the iterator (or let an
    exception pass through it) and the pool is terminated. A stop request raises
    :class:`~kbgrasp.interrupt.Interrupted` at the next boundary (between two attempts here,
    within :data:`POLL_S` with a pool)."""
    jobs = [(slot, seed, max_attempts, record, *((True,) if camera else ())) for slot in slots]
    if not runs_elsewhere(workers, len(jobs), backend):
        for job in jobs:
            interrupt.check()
            yield _run_slot(job)
        return
    pool = spawn_pool(min(workers, len(jobs)), backend)
    try:
        results = pool.imap_unordered(_run_slot, jobs, chunksize=1)
        for _ in jobs:
            yield _next_result(results)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _next_result(results) -> SlotOutcome:
    """The next finished slot of the pool, looking for a stop request while waiting."""
    while True:
        interrupt.check()
        try:
            return results.next(timeout=POLL_S)
        except mp.TimeoutError:
            continue


def trial_id(slot: Slot, attempt: int) -> str:
    """The timeline name of one attempt in the .rrd, e.g. ``train-1_yaw30_delivery_a0``
    (a field-world slot adds its position: ``train-1_yaw30_x0.712_y-0.103_delivery_a0``)."""
    where = f"_x{slot.x:g}_y{slot.y:g}" if slot.world != "paper" else ""
    return f"{knife_label(slot.knife)}_yaw{slot.yaw_deg:g}{where}_{slot.task.value}_a{attempt}"


def record_outcome(recorder, outcome: SlotOutcome, seed: int) -> None:
    """Log every attempt of a slot that the recording does not hold yet."""
    from kbgrasp.recording.trials import trial_info

    slot = outcome.slot
    for attempt in outcome.attempts:
        info = trial_info(slot.placement, slot.task, seed=seed, attempt=attempt.index,
                          **{"commanded G": attempt.grasp})
        recorder.log(trial_id(slot, attempt.index), slot.placement, outcome.physics, attempt.log,
                     attempt.result, info)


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


def collect(db: Path, slots: Sequence[Slot], seed: int, max_attempts: int = DEFAULT_MAX_ATTEMPTS,
            workers: int = 1, rrd: Path | None = None,
            progress: Callable[[int, int, dict[str, int]], None] | None = None,
            backend: Backend = LOCAL, camera: bool = False) -> dict[str, Any]:
    """Run every slot of ``slots`` that ``db`` has not finished, store each outcome, and
    return the summary (:func:`summarize`, plus ``run``: what this run did).

    ``camera``: ``--perception camera`` (:func:`kbgrasp.knowledge.collection.collect_slot`).

    ``progress(done, total, run)`` is called once before the first slot and after each.
    ``backend``: where the slots run (:mod:`kbgrasp.workers`); this process alone writes.
    SIGINT/SIGTERM stop at the next trial boundary: every finished slot is kept, and the
    summary says ``run["interrupted"]``.

    Raises:
        UserError: the seed is not in [0, 2^63) (checked before the file is opened or
            created), or the knowledge base cannot be used.
    """
    started = time.perf_counter()
    seed = check_seed(seed)
    with KnowledgeBase.open(db, create=True) as kb, interrupt.at_boundaries():
        kb.bind_seed(seed)
        finished = kb.finished_slots()
        todo = [s for s in slots if not is_finished(finished.get(s.key), max_attempts)]
        if todo:
            kb.note_perception("camera" if camera else "oracle")
        run = {"workers": workers, "backend": backend.kind, "slots_run": 0, "slots_skipped": len(slots) - len(todo),
               "attempts_run": 0, "successes_run": 0, "interrupted": False}
        recorder = None
        if rrd is not None and todo:
            from kbgrasp.recording.trials import TrialRecorder

            recorder = TrialRecorder(rrd)
        if progress:
            progress(run["slots_skipped"], len(slots), run)
        try:
            with contextlib.closing(run_slots(todo, seed, max_attempts, workers,
                                              record=recorder is not None, backend=backend,
                                              camera=camera)) as outcomes:
                for outcome in outcomes:
                    kb.record_slot(outcome, max_attempts)
                    if recorder is not None:
                        record_outcome(recorder, outcome, seed)
                    run["slots_run"] += 1
                    run["attempts_run"] += len(outcome.attempts)
                    run["successes_run"] += int(outcome.success)
                    if progress:
                        progress(run["slots_skipped"] + run["slots_run"], len(slots), run)
        except KeyboardInterrupt:
            run["interrupted"] = True
        finally:
            if recorder is not None:
                recorder.close()
        wall = time.perf_counter() - started
        run["wall_s"] = wall
        run["trials_per_s"] = run["attempts_run"] / wall if run["attempts_run"] else None
        summary = summarize(kb, slots, max_attempts)
    summary["run"] = run
    return summary
