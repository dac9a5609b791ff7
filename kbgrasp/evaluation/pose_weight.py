"""The position's weight in psi^O (``kbgrasp build --pose position``), chosen on a validation
split of the field world's training placements, never on the Table IV knives.

The training placements of each Table III knife (:func:`kbgrasp.world.training_placements`,
the placements a field collection with the same seed and count collected) are split by
placement: every ``folds``-th one of each knife (both tasks) is held out, the rest of the
knowledge base's candidates are kept. For each candidate weight, our codebook is built with
``pose="position"`` on the kept candidates and asked for every held-out placement and task
(eq 13); the chosen grasp is executed on that placement's knife (its family shape and all), as
an evaluation trial is. A grasp two weights both choose is executed once (a trial is a
function of the placement, task and G). The weight with the most successes wins; a tie goes to
the smaller weight (the nearer to the paper's psi, which is weight 0).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import fields
from typing import Any

import numpy as np

from kbgrasp.evaluation.experiments import Rate, rate_of
from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES
from kbgrasp.planner.build import NetworkParameters
from kbgrasp.planner.ours import CodebookPlanner
from kbgrasp.planner.replay import Query, _execute_job, _job, request_of
from kbgrasp.sim.scene import DEFAULT_PHYSICS
from kbgrasp.tasks import Task

WEIGHTS = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0)  # [1/m]: 0 is the paper's psi; 2 turns 10 cm into a chord of 0.2 (~23 deg of yaw)


def _subset(table: Any, keep: np.ndarray) -> Any:
    """The candidate table's rows where ``keep`` is True (every per-row field)."""
    return type(table)(**{f.name: getattr(table, f.name)[keep] for f in fields(table)})


def _key(knife: Sequence[float], x: float, y: float, yaw: float) -> tuple:
    return (*np.round(np.asarray(knife, dtype=float), 3), round(float(x), 4), round(float(y), 4), round(float(yaw), 3))


@functools.lru_cache(maxsize=4)
def _training_placements(seed: int, placements: int) -> tuple:
    from kbgrasp.world import training_placements

    return tuple(training_placements(seed, [PRESETS[k] for k in TRAINING_KNIVES], placements))


def validation_split(table: Any, seed: int, placements: int, folds: int = 4, fold: int = 0) -> tuple[Any, list]:
    """(the kept candidates, the held-out training placements) of a field knowledge base
    collected with ``seed`` and ``placements`` per Table III knife.

    Raises:
        ValueError: the knowledge base holds none of the held-out placements (another seed or count).
    """
    drawn = _training_placements(seed, placements)
    held = [p for i, p in enumerate(drawn) if i % placements % folds == fold]
    held_keys = {_key(p.knife.as_cm, p.x, p.y, p.yaw_deg) for p in held}
    rows = np.array([_key(k, x, y, yaw) in held_keys
                     for k, (x, y), yaw in zip(table.knife, table.axis_xy, table.yaw_deg)], dtype=bool)
    if not rows.any():
        raise ValueError(f"the knowledge base holds none of the held-out training placements of seed {seed} "
                         f"with {placements} placements per knife")
    return _subset(table, ~rows), held


def validate_weights(table: Any, seed: int, placements: int, weights: Sequence[float] = WEIGHTS,
                     folds: int = 4, fold: int = 0, executor: Executor | None = None,
                     params: NetworkParameters | None = None) -> dict[str, Any]:
    """Success on the held-out training placements for each weight (see the module docstring).

    Returns ``{"weights": {w: rate}, "best": w, "queries": n, "executed": distinct trials,
    "kept_candidates": n, "wall_time": [s] summed over the executed trials}``.
    """
    kept, held = validation_split(table, seed, placements, folds, fold)
    queries = [Query.at(p, task) for p in held for task in Task]
    requests = [request_of(q) for q in queries]
    chosen: dict[float, list[tuple[int, bytes]]] = {}
    jobs: dict[tuple[int, bytes], tuple] = {}
    for w in weights:
        planner = CodebookPlanner(params=params, learn=False, pose="position", weight=float(w)).fit(kept)
        picks = []
        for i, (q, r) in enumerate(zip(queries, requests)):
            g = planner.plan(r).grasp
            key = (i, g.tobytes())
            jobs.setdefault(key, _job(q, g, -1, DEFAULT_PHYSICS, False, None))
            picks.append(key)
        chosen[float(w)] = picks
    keys = list(jobs)
    runs = map(_execute_job, [jobs[k] for k in keys]) if executor is None else executor.map(
        _execute_job, [jobs[k] for k in keys])
    outcome = {}
    wall = 0.0
    for k, trial in zip(keys, runs):
        outcome[k] = {"success": bool(trial.result.success),
                      "failure_stage": None if trial.result.success else trial.result.stage}
        wall += trial.result.wall_time
    rates: dict[float, Rate] = {w: rate_of([outcome[k] for k in picks]) for w, picks in chosen.items()}
    best = max(rates, key=lambda w: (rates[w].successes, -w))
    stages: dict[float, dict[str, int]] = {}
    for w, picks in chosen.items():
        failed = [outcome[k]["failure_stage"] for k in picks if not outcome[k]["success"]]
        stages[w] = {s: failed.count(s) for s in sorted(set(failed))}
    return {"weights": {w: {**rates[w].as_dict(), "failures_by_stage": stages[w]} for w in rates},
            "best": best, "queries": len(queries), "executed": len(keys), "kept_candidates": len(kept),
            "held_out_placements": len(held), "wall_time": wall}
