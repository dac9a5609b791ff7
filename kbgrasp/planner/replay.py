"""Grasp knives with a planner (Section V): ask it for G, execute G, tell it each outcome.

A replay trial is a :class:`Query`: a knife standing at a pose, and a task. The planner
(:mod:`kbgrasp.planner.interface`) knows the knife only by its bounding box and pose
(Section II): it is told a :class:`~kbgrasp.planner.interface.Request` (task, dims [cm],
x, y, yaw), never the knife's shape. Its G is executed with the same execution and task
tests as collection (:mod:`kbgrasp.sim.execution`, :mod:`kbgrasp.sim.protocols`); our codebook
planner (:class:`~kbgrasp.planner.ours.CodebookPlanner`) turns each success into a
candidate psi (with G as measured) that updates the codebook (Section V-B).

Trials run in rounds of :data:`ROUND_SIZE`: the planner is frozen within a round and
hears back after it, in trial order, so the results do not depend on how many worker
processes execute a round. A round is also the unit of what is kept: a stop request
(:mod:`kbgrasp.interrupt`) ends the run at the next trial boundary, and a round cut short
is neither reported nor learned.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import mujoco
import numpy as np

from kbgrasp import interrupt
from kbgrasp.knowledge.collection import Slot, candidate_psi
from kbgrasp.planner.interface import ROUND_SIZE, Choice, Outcome, Pose, Request
from kbgrasp.planner.ours import CodebookPlanner, Learner, learn_in_memory
from kbgrasp.sim.execution import TrialLog, TrialResult
from kbgrasp.sim.grasp import Grasp, pose_in_frame
from kbgrasp.sim.trial import PERCEPTION_STAGE, run_trial
from kbgrasp.knife.dims import KnifeDims
from kbgrasp.sim.scene import DEFAULT_PHYSICS, Physics, Placement, build_scene
from kbgrasp.som import Codebook
from kbgrasp.tasks import Task

__all__ = ["ROUND_SIZE", "NoisyEstimate", "Query", "ReplayTrial", "execute_grasp", "learn_in_memory", "Learner",
           "perceive_query", "replay", "request_of", "select"]

PERCEPTION_MODES = ("oracle", "camera")  # --perception: the true knife, or what the cameras see


@dataclass(frozen=True)
class Query:
    """One trial: the knife, its yaw, the task, and (``stand``) the world's whole placement of
    it: where it stands and its hidden shape (family, seed), which the robot acts on and the
    planner is never told (:func:`request_of`). Without ``stand`` the knife stands on the
    paper's spot, 0.70 m ahead of the base."""

    knife: KnifeDims
    yaw_deg: float
    task: Task
    stand: Placement | None = None

    @classmethod
    def at(cls, placement: Placement, task: Task) -> Query:
        """The trial of grasping ``placement``'s knife for ``task`` (a world's trial)."""
        return cls(placement.knife, float(placement.yaw_deg), Task(task), placement)

    @cached_property
    def slot(self) -> Slot:
        return Slot.of(self.placement, self.task)

    @cached_property
    def placement(self) -> Placement:
        return self.stand if self.stand is not None else Placement(self.knife, self.yaw_deg)

    @property
    def x(self) -> float:
        return float(self.placement.x)

    @property
    def y(self) -> float:
        return float(self.placement.y)

    def perceived(self, knife: Any, yaw_deg: float) -> Query:
        """The same trial as a planner perceives it: other dims and yaw, the same position."""
        stand = None if self.stand is None else replace(self.stand, knife=knife, yaw_deg=yaw_deg)
        return Query(knife, yaw_deg, self.task, stand)


def request_of(query: Query, seen: Any = None) -> Request:
    """What the planner is told of ``query``: task, bounding-box dims, x, y and yaw; with
    ``seen`` (what the cameras saw, :class:`kbgrasp.perception.Perceived`) the perceived dims
    and pose, the observation itself in ``observation``."""
    if seen is not None:
        return Request(query.task, tuple(float(v) for v in seen.dims.as_cm),
                       Pose(float(seen.x), float(seen.y), float(seen.yaw_deg)), observation=seen)
    return Request(query.task, tuple(query.knife.as_cm), Pose(query.x, query.y, query.yaw_deg))


@dataclass(frozen=True)
class NoisyEstimate:
    """A perceived pose made from a perceived query (the perception-noise study): the
    perceived dims and yaw, the yaw axis where it truly stands; the box centre is the true
    one turned about that axis by the yaw error. Made in the worker from the built scene
    (:func:`execute_grasp`), so the hand is placed from the noisy pose."""

    dims: Any
    center: tuple[float, float, float]
    yaw_deg: float
    x: float
    y: float

    @classmethod
    def of(cls, perceived: Query, true_center: np.ndarray, true_yaw_deg: float) -> NoisyEstimate:
        d = np.radians(perceived.yaw_deg - true_yaw_deg)
        c, s = np.cos(d), np.sin(d)
        ox, oy = true_center[0] - perceived.x, true_center[1] - perceived.y
        center = (perceived.x + c * ox - s * oy, perceived.y + s * ox + c * oy, float(true_center[2]))
        return cls(perceived.knife, tuple(float(v) for v in center), float(perceived.yaw_deg),
                   perceived.x, perceived.y)

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.cos(np.radians(self.yaw_deg)), np.sin(np.radians(self.yaw_deg))
        return np.array(self.center), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_rng(seed: int, query: Query) -> np.random.Generator:
    """The sensor noise of one query's capture: a function of the seed and the trial (knife,
    yaw, task, where it stands, its hidden shape)."""
    p = query.placement
    key = np.array([*query.knife.as_cm, query.yaw_deg, list(Task).index(query.task), p.x, p.y,
                    float(getattr(p, "shape_seed", 0) or 0)], dtype=float)
    family = sum(str(getattr(p, "family", "paper")).encode())
    return np.random.default_rng([int(seed), 13, family, *np.frombuffer(key.tobytes(), dtype=np.uint32).tolist()])


def perceive_query(query: Query, physics: Physics = DEFAULT_PHYSICS, seed: int = 0) -> Any:
    """What the cameras see of ``query``'s knife (runs in a worker: the GL context is made
    there): :class:`kbgrasp.perception.Perceived` without its point cloud (small to send
    back), or a :class:`kbgrasp.perception.PerceptionFailure`; an error while rendering or
    estimating is a failure with its reason, never a crash."""
    from kbgrasp.perception import PerceptionFailure, perceive

    try:
        scene = build_scene(query.placement, physics)
        seen = perceive(scene, None, camera_rng(seed, query))
    except Exception as exc:  # noqa: BLE001 - a failed capture is this trial's perception failure
        return PerceptionFailure(f"perception error: {type(exc).__name__}: {exc}")
    if getattr(seen, "reason", None) is not None:
        return replace(seen, diagnostics={})
    return replace(seen, points=np.empty((0, 3)), diagnostics={})


def _perceive_job(job: tuple) -> Any:
    return perceive_query(*job)


def perception_failed(query: Query, failure: Any, physics: Physics = DEFAULT_PHYSICS) -> ReplayTrial:
    """The trial of a query whose knife the cameras did not make out: failed at stage
    "perception" with the reason, nothing executed."""
    result = TrialResult(False, PERCEPTION_STAGE, failure.reason, {}, {}, 0.0, 0.0, 0.0, None)
    row = {"true": {"dims_cm": list(query.knife.as_cm), "center_m": [], "yaw_deg": float(query.yaw_deg)},
           "perceived": None, "failure": failure.reason}
    return ReplayTrial(query, -1, np.zeros(16), result, None, None, physics, perception=row)


@dataclass
class ReplayTrial:
    query: Query
    code: int | str  # the planner's id of its choice (a code index), -1 for none
    grasp: np.ndarray  # (16,) as commanded
    result: TrialResult
    psi: np.ndarray | None  # (24,) the executed candidate, None on failure
    log: TrialLog | None = None
    physics: Physics = DEFAULT_PHYSICS
    tried: tuple[int, ...] = ()  # with exploration: every code executed for the query, in order (this one last)
    perception: dict[str, Any] | None = field(default=None)  # TrialRecord.perception_row(): true vs perceived


def execute_grasp(query: Query, grasp: np.ndarray, code: int | str, physics: Physics = DEFAULT_PHYSICS,
                  record: bool = False, perceived: Any = None) -> ReplayTrial:
    """Execute one grasp vector G on the knife of ``query`` (runs in a worker).

    ``perceived``: what the hand is placed from (hand pose = perceived pose o G) while the
    physics runs on the true knife: a :class:`kbgrasp.perception.Perceived`, or a perceived
    :class:`Query` (the noise study; made a :class:`NoisyEstimate` here). None: the true knife."""
    if perceived is None:
        trial = run_trial(query.placement, query.task, grasp, physics, record=record)
    else:
        scene = build_scene(query.placement, physics)
        if isinstance(perceived, Query):
            perceived = NoisyEstimate.of(perceived, scene.pose.pos, query.yaw_deg)
        trial = run_trial(scene, query.task, grasp, physics, record=record, perceived=perceived)
    result = trial.result
    slot = query.slot
    if perceived is not None and not isinstance(perceived, NoisyEstimate) and result.measured_grasp is not None \
            and getattr(perceived, "reason", None) is None:
        # A robot knows only what it saw: G as the palm in the perceived knife's frame, and the
        # candidate's D and O the perceived ones (what an update learns; docs/perception.md).
        result = replace(result, measured_grasp=grasp_in_frame(result.measured_grasp, scene.pose.pos,
                                                               scene.pose.rotation, *perceived.pose()))
        slot = Slot.of(replace(query.placement, knife=perceived.dims, yaw_deg=float(perceived.yaw_deg)), query.task)
    psi = candidate_psi(slot, result.measured_grasp) if result.success else None
    return ReplayTrial(query, code, np.asarray(grasp, dtype=float), result, psi, trial.log, physics,
                       perception=trial.perception_row())


def grasp_in_frame(measured: np.ndarray, true_pos: np.ndarray, true_rot: np.ndarray, pos: np.ndarray,
                   rot: np.ndarray) -> np.ndarray:
    """G measured in the true knife's frame, re-expressed in another knife frame (the perceived
    one): the palm's world pose is the same; fingers and gauges are unchanged."""
    grasp = Grasp.from_vector(measured)
    world_pos = np.asarray(true_pos) + np.asarray(true_rot) @ np.asarray(grasp.palm_pos)
    world_rot = np.asarray(true_rot) @ grasp.palm_rotation
    palm_pos, palm_rot = pose_in_frame(world_pos, world_rot, np.asarray(pos, float), np.asarray(rot, float))
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, palm_rot.flatten())
    return replace(grasp, palm_pos=tuple(float(v) for v in palm_pos), palm_quat=tuple(quat)).as_vector()


def select(codebook: Any, query: Query) -> int:
    """Eq 13 for a query: the code nearest to its task, dims [cm] and yaw quaternion."""
    return codebook.select(query.task, query.knife.as_cm, query.placement.quat)


def explore(query: Query, grasps: Sequence[np.ndarray], codes: Sequence[int | str],
            physics: Physics = DEFAULT_PHYSICS, record: bool = False, perceived: Any = None) -> ReplayTrial:
    """Execute the choices in order until one succeeds (runs in a worker): exploration on failure.

    Returns the last execution (the success, or the last failure), with ``tried`` listing
    every choice executed. ``codes`` are distinct, so no code is executed twice for a query.
    """
    if len(set(codes)) != len(codes):
        raise ValueError(f"exploration would execute a code twice: {list(codes)}")
    trial = None
    for k, (grasp, code) in enumerate(zip(grasps, codes)):
        trial = execute_grasp(query, grasp, code, physics, record, *(() if perceived is None else (perceived,)))
        if trial.result.success:
            break
    assert trial is not None
    trial.tried = tuple(codes[:k + 1])
    return trial


def outcome_of(request: Request, choice: Choice, trial: ReplayTrial) -> Outcome:
    """What the planner hears back about ``trial`` (with exploration: about its last execution)."""
    r = trial.result
    if trial.code != choice.choice_id:
        choice = Choice(np.array(trial.grasp, dtype=float), trial.code)
    return Outcome(request, choice, bool(r.success), None if r.success else r.stage,
                   None if r.success else r.reason, r.measured_grasp)


def replay(planner: Any, queries: Sequence[Query], executor: Executor | None = None,
           physics: Physics = DEFAULT_PHYSICS, record: bool = False, perceive: Callable[[Query], Query] | None = None,
           on_round: Callable[[list[ReplayTrial]], None] | None = None,
           choose: Callable[[Any, Request], Choice] | None = None, max_attempts: int = 1,
           camera_seed: int | None = None) -> Iterator[ReplayTrial]:
    """Grasp every query with the planner's choices, yielding trials in query order.

    Args:
        planner: a fitted :class:`~kbgrasp.planner.interface.Planner`; told each round's
            outcomes (``update``) after the round. A bare :class:`Codebook` is taken as our
            planner on it, learning in memory.
        executor: runs a round's trials in parallel (e.g. a ProcessPoolExecutor); None runs
            them here, one by one.
        perceive: what the planner believes (e.g. noisy dims or yaw); the robot still acts
            on the true knife. Default: the truth.
        on_round: called with each finished round's trials, after they are yielded and
            before the planner hears back (a replay session writes its results there).
        choose: how the planner is asked (default ``planner.plan(request)``; the evaluation
            checks a user's planner's answers there).
        max_attempts: exploration on failure: after a failed execution the planner's next
            best choices (``alternatives``, e.g. the next codes by eq 13) are tried, up to this
            many executions per query (:func:`explore`); a query yields one trial (its last
            execution), and the planner hears back about that one. A planner without
            ``alternatives`` gets one execution per query.
        camera_seed: ``--perception camera``: each round first perceives every query in the
            workers (:func:`perceive_query`, the sensor noise seeded from this seed and the
            trial), then the planner is asked with the perceived dims and pose (the
            observation in the request), then the workers execute with the hand placed from
            the perceived pose; a query whose knife is not made out fails at stage
            "perception" and the planner is neither asked nor told. None: the true knife
            (with ``perceive``, what the planner believes, and the hand placed from it).

    Raises:
        Interrupted: a stop was requested; raised at the next trial boundary, before the
            round under way is yielded or told to the planner.
    """
    if isinstance(planner, Codebook):
        planner = CodebookPlanner.prefit(planner)
    ask = choose or (lambda p, request: p.plan(request))
    for start in range(0, len(queries), ROUND_SIZE):
        batch = queries[start:start + ROUND_SIZE]
        if camera_seed is not None:
            seen = perceive_all(batch, physics, camera_seed, executor)
            failed = {i: perception_failed(q, s, physics) for i, (q, s) in enumerate(zip(batch, seen))
                      if getattr(s, "reason", None) is not None}
            asked = [i for i in range(len(batch)) if i not in failed]
            requests = [request_of(batch[i], seen[i]) for i in asked]
            held = [seen[i] for i in asked]
        else:
            failed, asked = {}, list(range(len(batch)))
            believed = [perceive(q) if perceive else None for q in batch]
            requests = [request_of(b if b is not None else q) for q, b in zip(batch, believed)]
            held = believed
        mine = [batch[i] for i in asked]
        alternatives = getattr(planner, "alternatives", None)
        if max_attempts <= 1 or alternatives is None or choose is not None:
            choices = [ask(planner, r) for r in requests]
            jobs = [_job(q, np.array(c.grasp, dtype=float), c.choice_id, physics, record, h)
                    for q, c, h in zip(mine, choices, held)]
        else:
            ranks = [alternatives(r, max_attempts) for r in requests]
            choices = [r[0] for r in ranks]
            jobs = [("explore", q, [np.array(c.grasp, dtype=float) for c in r], [c.choice_id for c in r],
                     physics, record, *(() if h is None else (h,))) for q, r, h in zip(mine, ranks, held)]
        executed = iter(_run(jobs, executor))
        trials = [failed[i] if i in failed else next(executed) for i in range(len(batch))]
        yield from trials
        if on_round is not None:
            on_round(trials)
        planner.update([outcome_of(r, c, trials[i]) for r, c, i in zip(requests, choices, asked)])


def _job(query: Query, grasp: np.ndarray, code: int | str, physics: Physics, record: bool, held: Any) -> tuple:
    """execute_grasp's arguments; ``held`` (what the hand is placed from) only when there is one,
    so an oracle job is the tuple it always was."""
    return (query, grasp, code, physics, record) if held is None else (query, grasp, code, physics, record, held)


def perceive_all(queries: Sequence[Query], physics: Physics, seed: int, executor: Executor | None) -> list[Any]:
    """:func:`perceive_query` of every query, in order, in the workers."""
    jobs = [(q, physics, seed) for q in queries]
    if executor is None:
        return [_perceive_job(j) for j in jobs]
    inner = getattr(executor, "inner", executor)  # the evaluation's guarded executor runs trials only
    if inner is None:
        return [_perceive_job(j) for j in jobs]
    return list(inner.map(_perceive_job, jobs))


def _run(jobs: Iterable[tuple], executor: Executor | None) -> list[ReplayTrial]:
    """One round's trials, in order; a stop request raises between two trials (with an
    executor, queued trials are cancelled and running ones finish)."""
    jobs = list(jobs)
    trials = []
    if executor is None:
        for job in jobs:
            interrupt.check()
            trials.append(_execute_job(job))
        return trials
    results = executor.map(_execute_job, jobs)
    try:
        for trial in results:
            trials.append(trial)
            interrupt.check()
    finally:
        close = getattr(results, "close", None)
        if close is not None:
            close()  # Executor.map's generator cancels the trials not started yet
    return trials


def _execute_job(job: tuple) -> ReplayTrial:
    if job and job[0] == "explore":
        return explore(*job[1:])
    return execute_grasp(*job)
