"""The comparison with the cameras against the oracle, on the same trials (issue 13).

:func:`perception_comparison` runs every method of the comparison twice on the same
queries: once told the true knife (``--perception oracle``) and once acting on what the
cameras saw (``--perception camera``: the planner selects from the estimate and the hand is
placed from the estimated pose, :func:`kbgrasp.planner.replay.replay`). It reports each
method's success in both modes with Wilson intervals, the estimate's error per trial, and
how the camera's failures follow that error (failure rate by yaw-error and position-error
bins, beside the oracle's on the same trials). Its cost is stated against the bare-arm
yardstick measured in the same run.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np

from kbgrasp.evaluation.experiments import _built, comparison_experiments, rate_of, run
from kbgrasp.evaluation.sizes import Sizes
from kbgrasp.knowledge.store import KnowledgeBase

MODES = ("oracle", "camera")
YAW_BINS = (0.0, 1.0, 3.0, 10.0, 90.0, 180.01)  # |yaw error| [deg]; past 90: the handle taken for the tip
POSITION_BINS = (0.0, 2.0, 5.0, 10.0, 20.0, float("inf"))  # box-centre error in the table plane [mm]


def _key(row: dict[str, Any]) -> tuple:
    """One trial's identity: knife, yaw, task and (the field world) where it stands."""
    return (tuple(row["knife"]), row["yaw_deg"], row["task"], row.get("x"), row.get("y"))


def _bin_label(lo: float, hi: float) -> str:
    return f"{lo:g} to {hi:g}" if np.isfinite(hi) else f"{lo:g} and more"


def error_bins(camera: Sequence[dict[str, Any]], oracle: dict[tuple, dict[str, Any]], what: str,
               edges: Sequence[float]) -> list[dict[str, Any]]:
    """Camera trials grouped by |``what``| of their estimate's error: failure rate with the
    camera, and the oracle's on the same trials (same method, same query). Trials whose
    knife was not made out are their own bin (``perception failed``)."""
    out = []
    groups: list[tuple[str, list]] = [(_bin_label(lo, hi), []) for lo, hi in zip(edges[:-1], edges[1:])]
    failed: list = []
    for row in camera:
        err = (row.get("perception") or {}).get("error")
        if err is None:
            failed.append(row)
            continue
        v = abs(err[what])
        for (label, rows), lo, hi in zip(groups, edges[:-1], edges[1:]):
            if lo <= v < hi:
                rows.append(row)
                break
    for label, rows in [*groups, ("perception failed", failed)]:
        if not rows:
            continue
        paired = [oracle[(r["method"], *_key(r))] for r in rows if (r["method"], *_key(r)) in oracle]
        out.append({"bin": label, "trials": len(rows),
                    "camera_failure": 1.0 - rate_of(rows).rate,  # type: ignore[operator]
                    "oracle_failure": (1.0 - rate_of(paired).rate) if paired else None})  # type: ignore[operator]
    return out


def error_distribution(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Median, 95th percentile and worst |error| of each estimated quantity, one row per query."""
    seen: dict[tuple, dict[str, float]] = {}  # one estimate per trial (every method sees the same)
    for r in rows:
        err = (r.get("perception") or {}).get("error")
        if err is not None:
            seen[_key(r)] = err
    out: dict[str, Any] = {"queries": len({_key(r) for r in rows}), "perceived": len(seen)}
    for what in ("length_mm", "width_mm", "thickness_mm", "position_mm", "yaw_deg"):
        v = np.abs([e[what] for e in seen.values()])
        out[what] = ({"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "worst": float(v.max())}
                     if len(v) else None)
    out["flips"] = int(sum(abs(e["yaw_deg"]) > 90.0 for e in seen.values()))
    return out


def world_perception(world: str, kb: KnowledgeBase, sizes: Sizes, seed: int, executor: Executor | None,
                     codebook_name: str, bare_steps_per_s: float | None = None) -> tuple[dict[str, Any], dict]:
    """One world's comparison in both modes, on that world's trials
    (:data:`kbgrasp.evaluation.worlds.SOURCES`) and knowledge base: (its JSON block, its rows)."""
    from kbgrasp.evaluation.worlds import SOURCES, pose_row

    table, codebook, params = _built(kb, codebook_name)
    queries = SOURCES[world](sizes, seed)
    rows: dict[str, dict[str, list[dict[str, Any]]]] = {}
    walls: dict[str, float] = {}
    for mode in MODES:
        experiments = comparison_experiments(codebook, table, queries, seed, params=params)
        started = time.perf_counter()
        run(experiments, executor, camera_seed=seed if mode == "camera" else None)
        walls[mode] = time.perf_counter() - started
        rows[mode] = {e.name: [{**pose_row(t), "method": e.name} for t in e.trials] for e in experiments}
    methods = list(rows["oracle"])
    oracle_by = {(r["method"], *_key(r)): r for m in methods for r in rows["oracle"][m]}
    camera_all = [r for m in methods for r in rows["camera"][m]]
    n = sum(len(v) for v in rows["oracle"].values())
    cost: dict[str, Any] = {"wall_s": walls, "trials_per_mode": n,
                            "camera_over_oracle": walls["camera"] / walls["oracle"] if walls["oracle"] else None}
    if bare_steps_per_s:
        cost["bare_steps_per_s"] = bare_steps_per_s
        cost["per_trial_bare_steps"] = {m: walls[m] * bare_steps_per_s / max(n, 1) for m in MODES}
    block = {
        "world": world, "knowledge_base": {"path": str(kb.path), "candidates": len(table)},
        "methods": {m: {mode: rate_of(rows[mode][m]).as_dict() for mode in MODES} for m in methods},
        "errors": error_distribution(camera_all),
        "per_trial": per_trial_errors(camera_all, oracle_by),
        "failure_by_yaw_error": error_bins(camera_all, oracle_by, "yaw_deg", YAW_BINS),
        "failure_by_position_error": error_bins(camera_all, oracle_by, "position_mm", POSITION_BINS),
        "perception_failures": sum(r["failure_stage"] == "perception" for r in camera_all),
        "cost": cost,
    }
    return block, rows


def per_trial_errors(camera: Sequence[dict[str, Any]], oracle: dict[tuple, dict[str, Any]]) -> list[dict[str, Any]]:
    """Each distinct trial once: where it stood, its estimate's error (None: not made out), and
    how many methods succeeded with the camera and with the oracle on it."""
    by: dict[tuple, dict[str, Any]] = {}
    for r in camera:
        k = _key(r)
        row = by.setdefault(k, {"knife": list(k[0]), "yaw_deg": k[1], "task": k[2], "x": k[3], "y": k[4],
                                "error": (r.get("perception") or {}).get("error"),
                                "failure": (r.get("perception") or {}).get("failure"),
                                "methods": 0, "camera_successes": 0, "oracle_successes": 0})
        row["methods"] += 1
        row["camera_successes"] += bool(r["success"])
        paired = oracle.get((r["method"], *k))
        row["oracle_successes"] += bool(paired and paired["success"])
    return list(by.values())


def perception_comparison(kb: KnowledgeBase, sizes: Sizes, seed: int = 0, executor: Executor | None = None,
                          codebook_name: str = "som", bare_steps_per_s: float | None = None,
                          worlds: Sequence[str] = ("paper",),
                          world_kbs: dict[str, KnowledgeBase] | None = None) -> dict[str, Any]:
    """Every comparison method on the same trials in both modes, in each world of ``worlds``
    (each on ``world_kbs[world]``, default ``kb``); JSON-able results: ``result["perception"]``
    is the first world's block (per method and mode the rate, the error distribution, the
    error per trial, the failure-by-error bins, the cost); with more than one world,
    ``result["perception"]["worlds"]`` holds every world's block."""
    blocks, trials = {}, {}
    for world in worlds:
        world_kb = kb if world == "paper" else (world_kbs or {}).get(world, kb)
        blocks[world], trials[world] = world_perception(world, world_kb, sizes, seed, executor, codebook_name,
                                                        bare_steps_per_s)
    first = blocks[worlds[0]]
    perception = {**first, **({"worlds": blocks} if len(worlds) > 1 else {})}
    return {"seed": seed, "sizes": sizes.as_dict(), "knowledge_base": first["knowledge_base"],
            "perception": perception, "trials": trials[worlds[0]] if len(worlds) == 1 else trials}


def run_perception_evaluation(db: Any, sizes: Sizes, seed: int, workers: int, codebook: str, out: Any,
                              json_path: Any = None, backend: Any = None, worlds: Sequence[str] = ("paper",),
                              world_dbs: dict[str, Any] | None = None) -> tuple[dict[str, Any], str, Any]:
    """``kbgrasp evaluate --perception camera``: :func:`perception_comparison` on read-only
    knowledge bases (``db``; a world's own from ``world_dbs``), written to
    ``out/evaluation.json`` (or ``json_path``) and ``out/evaluation.md``. Returns (the result,
    its tables as markdown, the JSON's path)."""
    from contextlib import ExitStack

    from kbgrasp.errors import UserError
    from kbgrasp.evaluation.report import perception_section
    from kbgrasp.files import write_atomic, write_json
    from kbgrasp.robot.yardstick import bare_arm_steps_per_second
    from kbgrasp.workers import LOCAL, runs_elsewhere, spawn_executor

    backend = backend or LOCAL
    with ExitStack() as stack:
        kb = stack.enter_context(KnowledgeBase.open(db, readonly=True))
        world_kbs = {w: stack.enter_context(KnowledgeBase.open(path, readonly=True))
                     for w, path in (world_dbs or {}).items() if w in worlds}
        for one in [kb, *world_kbs.values()]:  # refuse before any work
            if one.count("candidates") == 0:
                raise UserError(f"{one.path} holds no grasp candidates; run kbgrasp collect first")
            one.load_built_codebook(codebook)
        bare = bare_arm_steps_per_second()
        executor = spawn_executor(workers, backend) if runs_elsewhere(workers, 2, backend) else None
        try:
            result = perception_comparison(kb, sizes, seed, executor, codebook, bare_steps_per_s=bare,
                                           worlds=tuple(worlds), world_kbs=world_kbs)
        finally:
            if executor is not None:
                executor.shutdown(cancel_futures=True)
    result["timing"] = {"workers": workers, "backend": backend.kind}
    tables = "\n".join(perception_section(result))
    json_path = json_path or out / "evaluation.json"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write the results: {exc}") from None
    write_json(json_path, result, "the evaluation", indent=1)
    write_atomic(out / "evaluation.md", ("# Evaluation\n\n" + tables + "\n").encode(), "the tables")
    return result, tables, json_path
