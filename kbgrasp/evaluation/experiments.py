"""Measure the codebook on novel knives: baselines, generalization, robustness, learning curve.

One run (:func:`evaluate`) executes every experiment of issue 5 through the planner
interface (:mod:`kbgrasp.planner.interface`) and the replay machinery
(:func:`kbgrasp.planner.replay.replay` for the planners that learn,
:func:`kbgrasp.planner.replay.execute_grasp` for the rest), so every method gets the identical
execution and task tests and differs only in the grasp it selects:

* **comparison** on the Table IV knives x the 36 training yaws x both tasks: the nearest
  raw candidate, k-means and k-medoids codebooks of our size, a random candidate of the
  task (:mod:`kbgrasp.planner.baselines`), our codebook without updates and with updates,
  then the ablations (nearest candidate by yaw only, by dims only) and any user planner
  (``kbgrasp evaluate --planner``);
* **generalization** (our codebook, no updates): off-grid yaws (5, 15, ..., 355) on the
  same knives; random knives inside the training box (Table III's dims) and up to
  ``margin`` beyond it, a few random yaws each;
* **robustness** (no updates) on every ``robust_stride``-th yaw of the comparison: Gaussian
  noise on the perceived dims and yaw (the robot acts on the true knife), friction scaled,
  a smaller timestep; against the same trials of the comparison run;
* **learning curve**: the comparison trials in a seeded random order, with updates;
  success per block of trials against the updates made before it, beside the same
  trials without updates.

The codebook is an in-memory copy of the *built* codebook in the knowledge base, which is
opened read-only: an evaluation never changes the stored codebook. Every random choice
takes a generator seeded from ``seed`` and what it is for, and every trial is a function of
its job only, so the figures do not depend on ``workers``.
"""

from __future__ import annotations

import math
import re
import time
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from kbgrasp.planner import baselines
from kbgrasp.errors import UserError
from kbgrasp.sim.execution import TrialResult
from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES, KnifeDims, knife_label
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.planner.interface import UserPlanner, learns, make_planner
from kbgrasp.planner.ours import CodebookPlanner
from kbgrasp.planner.replay import (ROUND_SIZE, Query, ReplayTrial, execute_grasp, perceive_all, perception_failed,
                                    replay, request_of)
from kbgrasp.sim.scene import DEFAULT_PHYSICS, Physics
from kbgrasp.evaluation.sizes import Sizes
from kbgrasp.som import Codebook, GrowthCapWarning
from kbgrasp.tasks import Task

Z95 = 1.959963984540054  # the 97.5 % quantile of the standard normal

# Method names, in the order tables list them.
NEAREST, KMEANS, KMEDOIDS, RANDOM = "nearest candidate", "k-means", "k-medoids", "random candidate"
OURS, OURS_UPDATES = "ours, no updates", "ours, with updates"
METHODS = (NEAREST, KMEANS, KMEDOIDS, RANDOM, OURS, OURS_UPDATES)
YAW_ONLY, DIMS_ONLY = "ablation: nearest by yaw only", "ablation: nearest by dims only"
ABLATIONS = (YAW_ONLY, DIMS_ONLY)


# -- statistics -----------------------------------------------------------------------------------


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for the default z)."""
    if trials <= 0:
        return (0.0, 1.0)
    p, n = successes / trials, trials
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, (centre - half) / (1 + z * z / n)), min(1.0, (centre + half) / (1 + z * z / n)))


@dataclass(frozen=True)
class Rate:
    """A success count with its rate and 95 % Wilson interval."""

    successes: int
    trials: int

    @property
    def rate(self) -> float | None:
        return self.successes / self.trials if self.trials else None

    def as_dict(self) -> dict[str, Any]:
        low, high = wilson_interval(self.successes, self.trials)
        return {"successes": self.successes, "trials": self.trials, "rate": self.rate, "low": low, "high": high}


def rate_of(rows: Sequence[dict[str, Any]]) -> Rate:
    return Rate(sum(bool(r["success"]) for r in rows), len(rows))


# -- what is measured -------------------------------------------------------------------------------


@dataclass
class Experiment:
    """One set of trials run with one fitted planner and one physics setting."""

    name: str
    group: str  # comparison, generalization, robustness, learning curve
    queries: list[Query]
    planner: Any  # a fitted kbgrasp.planner.interface.Planner
    physics: Physics = DEFAULT_PHYSICS
    perceive: Callable[[Query], Query] | None = None
    cost: float = 1.0  # relative time per trial, to schedule the slowest first
    trials: list[ReplayTrial] = field(default_factory=list)

    @property
    def learn(self) -> bool:
        return learns(self.planner)


@dataclass(frozen=True)
class PerceivedKnife:
    """Bounding-box dims [cm] as the planner perceives them; not a buildable knife, so
    not a :class:`KnifeDims` (a noisy width can fall below the thickness)."""

    length_cm: float
    width_cm: float
    thickness_cm: float

    @property
    def as_cm(self) -> tuple[float, float, float]:
        return (self.length_cm, self.width_cm, self.thickness_cm)


def query_rng(seed: int, purpose: int, query: Query) -> np.random.Generator:
    """A generator for one query's random draw: a function of the seed, the purpose and the query."""
    key = np.array([*query.knife.as_cm, query.yaw_deg, list(Task).index(query.task)], dtype=float)
    return np.random.default_rng([seed, purpose, *np.frombuffer(key.tobytes(), dtype=np.uint32).tolist()])


class NoisyPerception:
    """Gaussian noise on the perceived dims [cm] and yaw [deg], seeded per query."""

    PURPOSE = 7

    def __init__(self, seed: int, dims_sigma_cm: float, yaw_sigma_deg: float) -> None:
        self.seed, self.dims_sigma_cm, self.yaw_sigma_deg = seed, dims_sigma_cm, yaw_sigma_deg

    def __call__(self, query: Query) -> Query:
        rng = query_rng(self.seed, self.PURPOSE, query)
        dims = np.maximum(np.asarray(query.knife.as_cm) + rng.normal(0.0, self.dims_sigma_cm, 3), 0.1)
        yaw = query.yaw_deg + rng.normal(0.0, self.yaw_sigma_deg)
        return query.perceived(PerceivedKnife(*map(float, dims)), float(yaw))


def training_box() -> tuple[np.ndarray, np.ndarray]:
    """Per-dim min and max [cm] of the Table III knives."""
    dims = np.array([PRESETS[k].as_cm for k in TRAINING_KNIVES])
    return dims.min(axis=0), dims.max(axis=0)


def sample_knives(rng: np.random.Generator, n: int, margin: float, outside: bool) -> list[KnifeDims]:
    """``n`` random knives (dims rounded to 0.1 cm, as in the tables) uniform in the training
    box, or (``outside``) in the box stretched by ``margin`` of each bound but not inside the box."""
    from kbgrasp.world.sampling import knives_in_box

    lo, hi = training_box()
    return knives_in_box(rng, n, lo, hi, margin, outside, beyond_word="outside")


def sweep_queries(rng: np.random.Generator, knives: Sequence[KnifeDims], n_yaws: int,
                  tasks: Sequence[Task]) -> list[Query]:
    return [Query(k, float(np.round(y, 1)), t) for k in knives for y in rng.uniform(0.0, 360.0, n_yaws)
            for t in tasks]


def comparison_queries(sizes: Sizes) -> list[Query]:
    return [Query(k, float(y), t) for k in sizes.knives for y in sizes.yaws for t in sizes.tasks]


def comparison_planners(codebook: Codebook, table: Any, seed: int,
                        params: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every method of the comparison, fitted on ``table`` (ours on copies of ``codebook``,
    queried in the pose variant its stored ``params`` record), in the order tables list them."""
    per_task = baselines.codes_per_task(codebook)
    pose = pose_of(params)
    return {
        NEAREST: baselines.NearestCandidatePlanner().fit(table),
        KMEANS: baselines.KMeansPlanner(per_task, random_state=seed).fit(table),
        KMEDOIDS: baselines.KMedoidsPlanner(per_task, random_state=seed).fit(table),
        RANDOM: baselines.RandomCandidatePlanner(random_state=seed).fit(table),
        OURS: CodebookPlanner(codebook, learn=False, **pose).fit(table),
        OURS_UPDATES: CodebookPlanner(codebook, learn=True, **pose).fit(table),
    }


def pose_of(params: dict[str, Any] | None) -> dict[str, Any]:
    """``CodebookPlanner``'s pose keywords for a stored codebook's parameters (its variant and weight)."""
    out: dict[str, Any] = {"pose": (params or {}).get("pose", "psi")}
    if "position_weight" in (params or {}):
        out["weight"] = float(params["position_weight"])  # type: ignore[index]
    return out


def pose_variants() -> tuple[str, ...]:
    """The build's pose variants other than the paper's psi (``kbgrasp.psi.POSE_VARIANTS``)."""
    from kbgrasp import psi

    return tuple(v for v in getattr(psi, "POSE_VARIANTS", ("psi",)) if v != "psi")


def pose_variant_name(variant: str) -> str:
    return f"ours, pose variant {variant!r}, no updates"


def _network_parameters(params: dict[str, Any]) -> Any:
    """The stored codebook's network settings (a variant is built as it was)."""
    from dataclasses import fields

    from kbgrasp.planner.build import NetworkParameters

    names = {f.name for f in fields(NetworkParameters)}
    return NetworkParameters(**{k: tuple(v) if isinstance(v, list) else v for k, v in params.items() if k in names})


def comparison_experiments(codebook: Codebook, table: Any, queries: list[Query], seed: int,
                           ablations: bool = False, users: Sequence[tuple[str, type]] = (),
                           variants: Sequence[str] = (), params: dict[str, Any] | None = None) -> list[Experiment]:
    """Every method on ``queries``: :func:`comparison_planners`, then (``ablations``) the
    nearest candidate by yaw only and by dims only, then our codebook built afresh with each
    pose variant of ``variants`` (with the stored codebook's ``params``), then each user's
    (name, planner class), built afresh (:func:`kbgrasp.planner.interface.make_planner`) and
    fitted on ``table``."""
    planners = comparison_planners(codebook, table, seed, params)
    if ablations:
        planners[YAW_ONLY] = baselines.NearestYawPlanner().fit(table)
        planners[DIMS_ONLY] = baselines.NearestDimsPlanner().fit(table)
    for variant in variants:
        settings = _network_parameters(params or {})
        planners[pose_variant_name(variant)] = CodebookPlanner(params=settings, learn=False, pose=variant).fit(table)
    for name, cls in users:
        planners[name] = UserPlanner(make_planner(cls, seed, name), name).fit(table)
    return [Experiment(name, "comparison", queries, planner) for name, planner in planners.items()]


def plan(codebook: Codebook, table: Any, sizes: Sizes, seed: int, ablations: bool = False,
         users: Sequence[tuple[str, type]] = (), variants: Sequence[str] = (),
         params: dict[str, Any] | None = None) -> list[Experiment]:
    """Every experiment of an evaluation, its trials not yet run.

    ``ablations``: add the nearest-candidate ablations (yaw only, dims only) to the
    comparison; ``variants``: our codebook in these pose variants too; ``users``: (name,
    planner class) pairs run on the comparison's trials too.
    """
    queries = comparison_queries(sizes)
    experiments = comparison_experiments(codebook, table, queries, seed, ablations, users, variants, params)
    ours = next(e.planner for e in experiments if e.name == OURS)
    off_grid = [Query(k, float((y + sizes.off_grid_offset_deg) % 360), t)
                for k in sizes.knives for y in sizes.yaws for t in sizes.tasks]
    experiments.append(Experiment("off-grid yaws", "generalization", off_grid, ours))
    for name, outside, purpose in (("random dims inside", False, 1), ("random dims outside", True, 2)):
        rng = np.random.default_rng([seed, purpose])
        knives = sample_knives(rng, sizes.sweep_knives, sizes.margin, outside)
        experiments.append(Experiment(name, "generalization", sweep_queries(rng, knives, sizes.sweep_yaws,
                                                                             sizes.tasks), ours))
    robust = robust_queries(sizes)
    experiments.append(Experiment("perception noise", "robustness", robust, ours,
                                  perceive=NoisyPerception(seed, sizes.dims_noise_cm, sizes.yaw_noise_deg)))
    for f in sizes.frictions:
        experiments.append(Experiment(f"friction x{f:g}", "robustness", robust, ours,
                                      physics=Physics(friction_scale=f)))
    experiments.append(Experiment(f"timestep {1000 * sizes.timestep:g} ms", "robustness", robust, ours,
                                  physics=Physics(timestep=sizes.timestep),
                                  cost=DEFAULT_PHYSICS.timestep / sizes.timestep))
    for k in range(sizes.curve_orders):
        order = np.random.default_rng([seed, 10 + k]).permutation(len(queries))
        experiments.append(Experiment(f"learning order {k + 1}", "learning curve",
                                      [queries[i] for i in order],
                                      CodebookPlanner(codebook, **pose_of(params)).fit(table)))
    return [e for e in experiments if e.queries]


def robust_queries(sizes: Sizes) -> list[Query]:
    yaws = sizes.yaws[::sizes.robust_stride]
    return [Query(k, float(y), t) for k in sizes.knives for y in yaws for t in sizes.tasks]


# -- running ------------------------------------------------------------------------------------------


ERROR_STAGE = "error"


def guarded_execute(job: tuple) -> ReplayTrial:
    """:func:`execute_grasp` (``job`` is its arguments); an exception inside the simulation
    becomes a failed trial of stage :data:`ERROR_STAGE` (reported, never a success), so one
    crashing trial does not end a long evaluation."""
    try:
        return execute_grasp(*job)
    except Exception as exc:  # noqa: BLE001 - any simulator error is this trial's failure
        query, grasp, code = job[:3]
        result = TrialResult(False, ERROR_STAGE, f"{type(exc).__name__}: {exc}", {}, {}, 0.0, 0.0, 0.0, None)
        return ReplayTrial(query, code, np.asarray(grasp, dtype=float), result, None)


class GuardedExecutor(Executor):
    """What :func:`kbgrasp.planner.replay.replay` maps over its jobs (execute_grasp's arguments) runs
    as :func:`guarded_execute` on ``inner`` (None: in this process)."""

    def __init__(self, inner: Executor | None) -> None:
        self.inner = inner

    def map(self, fn: Callable, *iterables: Any, timeout: float | None = None, chunksize: int = 1) -> Any:
        (jobs,) = iterables
        if self.inner is None:
            return map(guarded_execute, jobs)
        return self.inner.map(guarded_execute, jobs, chunksize=chunksize)


def run(experiments: Sequence[Experiment], executor: Executor | None, bar: tqdm | None = None,
        camera_seed: int | None = None) -> None:
    """Run every experiment's trials, filling ``Experiment.trials`` (in query order).

    Runs that learn go first, side by side (threads sharing ``executor``, so a round's wait
    for its slowest trial is filled by the other runs' trials); then every fixed-selection
    trial in one batch, the slowest experiments first. ``camera_seed`` (``--perception
    camera``): every trial acts on what the cameras saw (:func:`kbgrasp.planner.replay.replay`);
    the fixed-selection trials' knives are perceived first, each distinct trial once, in the
    workers, then planned here, then executed.
    """
    learning = [e for e in experiments if e.learn]

    def learn_run(e: Experiment) -> list[ReplayTrial]:
        out = []
        guarded = GuardedExecutor(executor)
        for trial in replay(e.planner, e.queries, guarded, e.physics, perceive=e.perceive, camera_seed=camera_seed):
            out.append(trial)
            if bar is not None:
                bar.update(1)
        return out

    if executor is None or len(learning) < 2:
        for e in learning:
            e.trials = learn_run(e)
    else:
        with ThreadPoolExecutor(len(learning)) as threads:
            for e, trials in zip(learning, threads.map(learn_run, learning)):
                e.trials = trials
    fixed = sorted((e for e in experiments if not e.learn), key=lambda e: -e.cost)
    seen: dict[tuple, Any] = {}
    if camera_seed is not None:
        distinct = list(dict.fromkeys((q, e.physics) for e in fixed for q in e.queries))
        by_physics: dict[Any, list[Query]] = {}
        for q, physics in distinct:
            by_physics.setdefault(physics, []).append(q)
        for physics, qs in by_physics.items():
            seen.update({(q, physics): s for q, s in zip(qs, perceive_all(qs, physics, camera_seed, executor))})
    jobs, owners, slots = [], [], []
    for e in fixed:
        e.trials = [None] * len(e.queries)  # type: ignore[list-item]
        for i, q in enumerate(e.queries):
            s = seen.get((q, e.physics))
            if s is not None and getattr(s, "reason", None) is not None:
                e.trials[i] = perception_failed(q, s, e.physics)
                if bar is not None:
                    bar.update(1)
                continue
            believed = s if s is not None else (e.perceive(q) if e.perceive else None)
            choice = e.planner.plan(request_of(q, s) if s is not None else request_of(believed or q))
            job = (q, np.array(choice.grasp, dtype=float), choice.choice_id, e.physics, False)
            jobs.append(job if believed is None else (*job, believed))
            owners.append(e)
            slots.append(i)
    results = map(guarded_execute, jobs) if executor is None else executor.map(guarded_execute, jobs, chunksize=2)
    for owner, i, trial in zip(owners, slots, results):
        owner.trials[i] = trial
        if bar is not None:
            bar.update(1)


# -- summaries --------------------------------------------------------------------------------------

_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def trial_row(trial: ReplayTrial, perceived: Query | None = None) -> dict[str, Any]:
    """One trial as JSON (the fields of ``kbgrasp replay --json`` that evaluations use)."""
    q, r = trial.query, trial.result
    row = {"knife": list(q.knife.as_cm), "name": knife_label(q.knife), "yaw_deg": q.yaw_deg,
           "task": q.task.value, "code": trial.code, "success": r.success,
           "failure_stage": None if r.success else r.stage, "failure_reason": None if r.success else r.reason,
           "wall_time": r.wall_time, "step_time": r.step_time}
    if perceived is not None:
        row["perceived_knife"] = [round(v, 4) for v in perceived.knife.as_cm]
        row["perceived_yaw_deg"] = round(perceived.yaw_deg, 4)
    if trial.perception is not None:
        row["perception"] = trial.perception
    return row


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Rate with interval, failures by stage and by reason (numbers masked), rates per knife and task."""
    failed = [r for r in rows if not r["success"]]

    def by(key: str) -> dict[str, Any]:
        groups: dict[str, list] = {}
        for r in rows:
            groups.setdefault(r[key], []).append(r)
        return {k: rate_of(v).as_dict() for k, v in groups.items()}

    reasons = Counter(f"{r['failure_stage']}: {_NUMBER.sub('#', r['failure_reason'])}" for r in failed)
    return {**rate_of(rows).as_dict(),
            "failures_by_stage": dict(Counter(r["failure_stage"] for r in failed).most_common()),
            "failure_reasons": dict(reasons.most_common()),
            "by_knife": by("name"), "by_task": by("task")}


def learning_curve(with_updates: Sequence[dict[str, Any]], without: dict[tuple, dict[str, Any]],
                   block: int) -> list[dict[str, Any]]:
    """Per block of ``block`` trials (in replay order): updates stored before the block's
    first trial, success with updates, and success of the same trials without updates."""
    n = len(with_updates)
    done = np.cumsum([0] + [bool(r["success"]) for r in with_updates])
    out = []
    for start in range(0, n, block):
        rows = with_updates[start:start + block]
        paired = [without[_key(r)] for r in rows if _key(r) in without]
        out.append({"first_trial": start, "trials": len(rows),
                    "updates_before": int(done[(start // ROUND_SIZE) * ROUND_SIZE]),
                    "with_updates": rate_of(rows).as_dict(),
                    "without_updates": rate_of(paired).as_dict() if paired else None,
                    "cumulative_with_updates": rate_of(with_updates[:start + len(rows)]).as_dict()})
    return out


def _pooled_rate(parts: Sequence[dict[str, Any] | None]) -> dict[str, Any] | None:
    if any(p is None for p in parts):
        return None
    return Rate(sum(p["successes"] for p in parts), sum(p["trials"] for p in parts)).as_dict()  # type: ignore[index]


def pool_orders(curves: Sequence[Sequence[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Block ``b`` of every order together: successes and trials summed, the updates before it averaged."""
    return [{"first_trial": blocks[0]["first_trial"], "trials": sum(b["trials"] for b in blocks),
             "orders": len(blocks), "updates_before": float(np.mean([b["updates_before"] for b in blocks])),
             "with_updates": _pooled_rate([b["with_updates"] for b in blocks]),
             "without_updates": _pooled_rate([b["without_updates"] for b in blocks])}
            for blocks in zip(*curves)]


def _key(row: dict[str, Any]) -> tuple:
    return (tuple(row["knife"]), row["yaw_deg"], row["task"])


def _built(kb: KnowledgeBase, codebook_name: str) -> tuple[Any, Codebook, dict[str, Any]]:
    table = kb.candidates()
    if len(table) == 0:
        raise UserError(f"{kb.path} holds no grasp candidates; run kbgrasp collect first")
    codebook, params = kb.load_built_codebook(codebook_name)
    return table, codebook, params


def _codebook_info(codebook: Codebook, name: str, params: dict[str, Any]) -> dict[str, Any]:
    return {"name": name, "codes": codebook.n_codes,
            "codes_per_task": {t.value: n for t, n in baselines.codes_per_task(codebook).items()},
            "parameters": params}


def evaluate(kb: KnowledgeBase, sizes: Sizes = Sizes(), seed: int = 0, executor: Executor | None = None,
             codebook_name: str = "som", progress: bool = True, ablations: bool = False,
             users: Sequence[tuple[str, type]] = (), worlds: Sequence[str] = ("paper",),
             world_kbs: dict[str, KnowledgeBase] | None = None) -> dict[str, Any]:
    """Run every experiment on an in-memory copy of the built codebook; JSON-able results.

    ``users``: (name, planner class) pairs run on the comparison's trials beside ours.
    ``worlds``: the paper's world runs every experiment (on ``kb``); every other world (on
    ``world_kbs[world]``, default ``kb``) runs the comparison on its own trials
    (:mod:`kbgrasp.evaluation.worlds`). With more than the paper's world, ``result["worlds"]``
    holds each world's comparison side by side, and the comparison adds our codebook built
    with each pose variant of the build (:func:`pose_variants`)."""
    from kbgrasp.evaluation import worlds as world_runs

    started = time.perf_counter()
    # the build's pose variants beside the paper's psi: in the worlds side by side only (the
    # paper's world alone runs what it always ran)
    variants = pose_variants() if tuple(worlds) != ("paper",) else ()
    experiments: list[Experiment] = []
    runs: list[world_runs.WorldRun] = []
    table = codebook = params = None
    for world in worlds:
        world_kb = kb if world == "paper" else (world_kbs or {}).get(world, kb)
        w_table, w_codebook, w_params = _built(world_kb, codebook_name)
        if world == "paper":
            table, codebook, params = w_table, w_codebook, w_params
            mine = plan(w_codebook, w_table, sizes, seed, ablations=ablations, users=users, variants=variants,
                        params=w_params)
            experiments += mine
            compared = [e for e in mine if e.group == "comparison"]
        else:
            queries = world_runs.SOURCES[world](sizes, seed)
            compared = comparison_experiments(w_codebook, w_table, queries, seed, ablations, users, variants,
                                              w_params)
            experiments += compared
        families = None
        if world == "paper" and "field" in worlds and OURS in {e.name for e in compared}:
            # the family rows' paper-world cells: ours on the field world's family knives at the paper's spot
            ours_planner = next(e.planner for e in compared if e.name == OURS)
            families = Experiment(world_runs.FAMILY_EXPERIMENT, "families",
                                  world_runs.paper_family_queries(sizes, seed), ours_planner)
            experiments.append(families)
        runs.append(world_runs.WorldRun(world, compared, {"path": str(world_kb.path), "candidates": len(w_table)},
                                        _codebook_info(w_codebook, codebook_name, w_params), families))
    if table is None:
        table, codebook, params = w_table, w_codebook, w_params
    total = sum(len(e.queries) for e in experiments)
    with warnings.catch_warnings(record=True) as caught, \
            tqdm(total=total, desc="evaluate", unit="trial", disable=None if progress else True,
                 dynamic_ncols=True) as bar:
        warnings.simplefilter("always", GrowthCapWarning)
        run(experiments, executor, bar)
    wall = time.perf_counter() - started
    side_by_side = None
    if tuple(worlds) != ("paper",):
        side_by_side = {r.world: world_runs.world_comparison(r) for r in runs}
        elsewhere = {id(e) for r in runs if r.world != "paper" for e in r.experiments}
        elsewhere |= {id(r.families) for r in runs if r.families is not None}  # reported with the worlds
        experiments = [e for e in experiments if id(e) not in elsewhere]  # the paper's world's, as before
    rows = {e.name: [trial_row(t, e.perceive(t.query) if e.perceive else None) for t in e.trials]
            for e in experiments}
    by_name = {e.name: e for e in experiments}
    result: dict[str, Any] = {
        "seed": seed, "sizes": sizes.as_dict(),
        "knowledge_base": {"path": str(kb.path), "candidates": len(table)},
        "codebook": _codebook_info(codebook, codebook_name, params),
        "groups": {}, "trials": rows,
    }
    for e in experiments:
        result["groups"].setdefault(e.group, {})[e.name] = summarize(rows[e.name])
    if OURS in rows:
        robust_keys = {(tuple(q.knife.as_cm), q.yaw_deg, q.task.value) for q in robust_queries(sizes)}
        nominal = [r for r in rows[OURS] if _key(r) in robust_keys]
        result["groups"]["robustness"] = {"nominal": summarize(nominal), **result["groups"].get("robustness", {})}
        result["groups"]["generalization"] = {"on-grid yaws (ours, no updates)": summarize(rows[OURS]),
                                              **result["groups"].get("generalization", {})}
        without = {_key(r): r for r in rows[OURS]}
        orders = [{"name": e.name, "blocks": learning_curve(rows[e.name], without, sizes.curve_block),
                   "updates": sum(r["success"] for r in rows[e.name])}
                  for e in experiments if e.group == "learning curve"]
        result["learning_curve"] = {"block": sizes.curve_block, "orders": orders,
                                    "pooled": pool_orders([o["blocks"] for o in orders])}
    result["sweep_knives"] = {name: sorted({tuple(q.knife.as_cm) for q in by_name[name].queries})
                              for name in ("random dims inside", "random dims outside") if name in by_name}
    if side_by_side is not None:
        result["worlds"] = side_by_side
    trial_wall = sum(r["wall_time"] for v in rows.values() for r in v)
    trial_wall += sum(r["wall_time"] for world, w in (side_by_side or {}).items() if world != "paper"
                      for v in w["trials"].values() for r in v)
    trial_wall += sum(r["wall_time"] for w in (side_by_side or {}).values() for r in w.get("family_trials", []))
    result["timing"] = {"wall_s": wall, "trials": total, "trial_wall_sum_s": trial_wall,
                        "workers": getattr(executor, "_max_workers", 1),
                        "growth_warnings": sum(issubclass(w.category, GrowthCapWarning) for w in caught),
                        "errors": sum(r["failure_stage"] == ERROR_STAGE for v in rows.values() for r in v)}
    return result
