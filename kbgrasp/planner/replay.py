"""Grasp knives from a codebook (Section V): select a code by eq 13, execute its grasp,
learn from each success.

A replay trial is a (knife, yaw, task) the robot is asked to grasp. The planner knows the
knife only by its bounding box and pose (Section II): the query is (task bits, dims [cm],
yaw quaternion). The selected code's omega^G is executed with the same execution and
task tests as collection (:mod:`kbgrasp.sim.execution`, :mod:`kbgrasp.sim.protocols`); a success
becomes a candidate psi (with G as measured) that updates the codebook (Section V-B).

Trials run in rounds of :data:`ROUND_SIZE`: the codebook is frozen within a round and
updated after it in trial order, so the results do not depend on how many worker
processes execute a round.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from kbgrasp.knowledge.collection import Slot, candidate_psi
from kbgrasp.sim.execution import TrialLog, TrialResult
from kbgrasp.sim.trial import run_trial
from kbgrasp.knife.dims import KnifeDims
from kbgrasp.psi import yaw_quat
from kbgrasp.sim.scene import DEFAULT_PHYSICS, Physics, Placement
from kbgrasp.som import Codebook
from kbgrasp.tasks import Task

ROUND_SIZE = 8


@dataclass(frozen=True)
class Query:
    """What the planner is told: the task and the knife's bounding box and yaw."""

    knife: KnifeDims
    yaw_deg: float
    task: Task

    @cached_property
    def slot(self) -> Slot:
        return Slot(self.knife, self.yaw_deg, self.task)

    @property
    def placement(self) -> Placement:
        return self.slot.placement


@dataclass
class ReplayTrial:
    query: Query
    code: int  # index of the selected code, -1 for a grasp chosen without a codebook
    grasp: np.ndarray  # (16,) as commanded
    result: TrialResult
    psi: np.ndarray | None  # (24,) the executed candidate, None on failure
    log: TrialLog | None = None
    physics: Physics = DEFAULT_PHYSICS


def execute_grasp(query: Query, grasp: np.ndarray, code: int, physics: Physics = DEFAULT_PHYSICS,
                  record: bool = False) -> ReplayTrial:
    """Execute one grasp vector G on the knife of ``query`` (runs in a worker)."""
    trial = run_trial(query.placement, query.task, grasp, physics, record=record)
    result = trial.result
    psi = candidate_psi(query.slot, result.measured_grasp) if result.success else None
    return ReplayTrial(query, code, np.asarray(grasp, dtype=float), result, psi, trial.log, physics)


def select(codebook: Codebook, query: Query) -> int:
    """Eq 13 for a query: the code nearest to its task, dims [cm] and yaw quaternion."""
    return codebook.select(query.task, query.knife.as_cm, yaw_quat(query.yaw_deg))


Learner = Callable[[Codebook, list[np.ndarray]], Codebook]


def learn_in_memory(codebook: Codebook, candidates: list[np.ndarray]) -> Codebook:
    """Section V-B: each executed success updates the codebook, in trial order (the one
    learn loop; :class:`~kbgrasp.planner.learner.KnowledgeBaseLearner` runs it inside a
    database transaction)."""
    for psi in candidates:
        codebook.update(psi)
    return codebook


def replay(codebook: Codebook, queries: Sequence[Query], learn: Learner | None = learn_in_memory,
           executor: Executor | None = None, physics: Physics = DEFAULT_PHYSICS,
           record: bool = False, perceive: Callable[[Query], Query] | None = None) -> Iterator[ReplayTrial]:
    """Grasp every query with the codebook's selection, yielding trials in query order.

    Args:
        learn: called after each round with the round's successes (their psi), returns the
            codebook to select from next; None never learns (the "without updates" baseline).
        executor: runs a round's trials in parallel (e.g. a ProcessPoolExecutor); None runs
            them here, one by one.
        perceive: what the planner believes (e.g. noisy dims or yaw); the robot still acts
            on the true knife. Default: the truth.
    """
    for start in range(0, len(queries), ROUND_SIZE):
        batch = queries[start:start + ROUND_SIZE]
        codes = [select(codebook, perceive(q) if perceive else q) for q in batch]
        jobs = [(q, codebook.grasps[c].copy(), c, physics, record) for q, c in zip(batch, codes)]
        trials = _run(jobs, executor)
        yield from trials
        successes = [t.psi for t in trials if t.psi is not None]
        if learn is not None and successes:
            codebook = learn(codebook, successes)


def _run(jobs: Iterable[tuple], executor: Executor | None) -> list[ReplayTrial]:
    jobs = list(jobs)
    if executor is None:
        return [execute_grasp(*job) for job in jobs]
    return list(executor.map(_execute_job, jobs))


def _execute_job(job: tuple) -> ReplayTrial:
    return execute_grasp(*job)
