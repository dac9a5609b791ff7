"""The comparison in several worlds side by side, and what decides success in each.

A world is a source of trials (a knife standing at a pose, a task) and the knowledge base
collected in it. The paper's world is today's setting (the Table IV knives at the
comparison's yaws, 0.70 m ahead of the base); the field world (:mod:`kbgrasp.world`)
draws held-out placements anywhere the robot can reach. In each world every method of the
comparison (:func:`kbgrasp.evaluation.experiments.comparison_planners`), the two ablations and
any user planner run on the same trials through the planner interface; each rate comes
with its 95 % Wilson interval and the failures by stage (:func:`world_comparison`).

:func:`success_factors` says from the trials which observable factor of the pose decides
success: the rate per level of each factor (the knife face toward the robot, the task,
the distance and the bearing from the base, the yaw, the knife, its family), pooled over the
methods that choose by the pose, and the factor whose levels differ most.

:func:`family_rows` gives success per knife family (issue 12) in each world: in the field
world ours and the pooled methods on the world's own trials; in the paper world, whose trials
are all of the paper shape, ours on the field world's evaluation knives (family, shape seed
and yaw) standing on the paper's spot (:func:`paper_family_queries`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from kbgrasp.evaluation.experiments import (
    ABLATIONS,
    METHODS,
    OURS,
    RANDOM,
    Experiment,
    comparison_queries,
    rate_of,
    summarize,
    trial_row,
)
from kbgrasp.evaluation.sizes import FIELD_HELD_OUT, WORLDS, Sizes, check_worlds, field_world, parse_worlds
from kbgrasp.planner.replay import Query

def paper_queries(sizes: Sizes, seed: int) -> list[Query]:
    """The paper's world: the comparison's knives x yaws x tasks at the one spot."""
    return comparison_queries(sizes)


def field_queries(sizes: Sizes, seed: int) -> list[Query]:
    """The field world's held-out evaluation placements (:mod:`kbgrasp.world`)."""
    world = field_world()
    placements = world.evaluation_placements(seed, knives=sizes.knives, per_knife=sizes.field_placements,
                                             held_out=FIELD_HELD_OUT)
    return [Query.at(placement, task) for placement in placements for task in sizes.tasks]


SOURCES: dict[str, Callable[[Sizes, int], list[Query]]] = {"paper": paper_queries, "field": field_queries}


# -- knife families in both worlds (issue 12) ---------------------------------------------------------

FAMILY_EXPERIMENT = "ours, no updates: the field world's family knives at the paper's spot"


def paper_family_queries(sizes: Sizes, seed: int) -> list[Query]:
    """The paper world's cells of the family rows: every knife of the field world's
    evaluation (the same dims, family and shape seed, the held-out santoku's too) standing
    on the paper's spot, 0.70 m straight ahead, at its field placement's yaw, both tasks.
    Only the place differs from the field world's trial (and the board, which hangs above
    the foam as in the paper's world); the planner is the paper world's, whose knowledge
    base holds paper-shaped knives only."""
    from kbgrasp.sim.scene import Placement

    placements = field_world().evaluation_placements(seed, knives=sizes.knives, per_knife=sizes.field_placements,
                                                     held_out=FIELD_HELD_OUT)
    return [Query.at(Placement(p.knife, p.yaw_deg, family=p.family, shape_seed=p.shape_seed), task)
            for p in placements for task in sizes.tasks]


def family_of(row: Mapping[str, Any]) -> str:
    """A trial row's family label: the family, "(held out)" for one collection never saw."""
    name = row.get("family", "paper")
    return f"{name} (held out)" if row.get("held_out_family") else name


def by_family(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Rate [95 % Wilson] and failures by stage per family of ``rows``, families sorted by name."""
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(family_of(r), []).append(r)
    return {name: summarize(groups[name]) for name in sorted(groups)}


def family_rows(comparison_rows: Mapping[str, Sequence[Mapping[str, Any]]],
                family_trials: Sequence[Mapping[str, Any]] | None = None,
                skip: Sequence[str] = (RANDOM,)) -> dict[str, Any]:
    """One world's family cells: ours (no updates) per family, and every method that chooses
    by the pose pooled; in the paper world (``family_trials``) ours on the family knives at
    the paper's spot, since the paper world's own trials are all of the paper shape."""
    if family_trials is not None:
        return {"ours": by_family(family_trials), "pooled": None, "trials": "family knives at the paper's spot"}
    pooled = [r for name, rs in comparison_rows.items() if name not in skip for r in rs]
    return {"ours": by_family(comparison_rows.get(OURS, [])), "pooled": by_family(pooled),
            "trials": "the world's own comparison trials"}


@dataclass
class WorldRun:
    """One world's comparison: its experiments (one per method, on the world's trials)."""

    world: str
    experiments: list[Experiment]
    knowledge_base: dict[str, Any]
    codebook: dict[str, Any]
    families: Experiment | None = None  # the paper world: ours on the field world's family knives (FAMILY_EXPERIMENT)


def pose_row(trial: Any) -> dict[str, Any]:
    """A trial row with the pose the planner was told and the side the robot faces."""
    q = trial.query
    row = trial_row(trial)
    p = q.placement
    row.update({"x": q.x, "y": q.y, "robot_facing_side": p.robot_facing_side(p.axis_xy),
                "family": p.family, "shape_seed": int(p.shape_seed),
                "held_out_family": p.family == _held_out_family()})
    return row


def _held_out_family() -> str:
    from kbgrasp.knife.families import HELD_OUT_FAMILY

    return HELD_OUT_FAMILY


def world_comparison(run: WorldRun) -> dict[str, Any]:
    """A world's comparison as JSON: summaries, rows with poses, and what decides success."""
    rows = {e.name: [pose_row(t) for t in e.trials] for e in run.experiments}
    summaries = {name: summarize(r) for name, r in rows.items()}
    out = {"knowledge_base": run.knowledge_base, "codebook": run.codebook, "comparison": summaries,
           "equal": methods_equal(summaries), "factors": success_factors(rows), "trials": rows}
    if run.families is not None:
        family_trials = [pose_row(t) for t in run.families.trials]
        out["families"] = family_rows(rows, family_trials)
        out["family_trials"] = family_trials
    elif any(r.get("family", "paper") != "paper" for rs in rows.values() for r in rs):
        out["families"] = family_rows(rows)
    return out


# -- what decides success ------------------------------------------------------------------------


def methods_equal(summaries: Mapping[str, Mapping[str, Any]], skip: Sequence[str] = (RANDOM,)) -> dict[str, Any]:
    """Whether the methods that choose by the pose come out equal: every one's 95 % interval
    overlaps the best one's."""
    chosen = {n: s for n, s in summaries.items() if n not in skip and s["trials"]}
    if not chosen:
        return {"equal": None, "best": None, "apart": []}
    best = max(chosen, key=lambda n: (chosen[n]["rate"], -list(chosen).index(n)))
    low = chosen[best]["low"]
    apart = [n for n, s in chosen.items() if s["high"] < low]
    return {"equal": not apart, "best": best, "apart": apart}


def _bearing_deg(row: Mapping[str, Any]) -> float:
    return math.degrees(math.atan2(row["y"], row["x"]))


def _bins(values: Sequence[float], edges: Sequence[float], unit: str) -> list[str]:
    if not edges:
        return [f"all{unit}"] * len(values)
    labels = []
    for v in values:
        i = int(np.searchsorted(edges, v, side="right"))
        lo = edges[i - 1] if i > 0 else None
        hi = edges[i] if i < len(edges) else None
        labels.append(f"< {hi:g}{unit}" if lo is None else f">= {lo:g}{unit}" if hi is None
                      else f"{lo:g} to {hi:g}{unit}")
    return labels


def _quantile_edges(values: Sequence[float], n: int, digits: int) -> list[float]:
    """Inner edges splitting ``values`` into about ``n`` equal groups (rounded; distinct)."""
    if len(set(values)) < 2:
        return []
    edges = np.round(np.quantile(values, np.linspace(0, 1, n + 1)[1:-1]), digits)
    return sorted(set(float(e) for e in edges if min(values) < e <= max(values)))


FACTOR_MIN_TRIALS = 4  # a level with fewer trials is listed but not compared


def success_factors(rows_by_method: Mapping[str, Sequence[Mapping[str, Any]]],
                    skip: Sequence[str] = (RANDOM,)) -> dict[str, Any]:
    """Success per level of each factor, pooled over the methods not in ``skip``, and the
    factor whose levels' rates differ most (among levels with >= FACTOR_MIN_TRIALS trials).

    Factors: the knife face toward the robot (+y or -y), the task, the distance and the
    bearing of the knife's yaw axis from the base (in about three equal groups, when they
    vary), the yaw (four quadrants) and the knife.
    """
    rows = [r for name, rs in rows_by_method.items() if name not in skip for r in rs]
    if not rows:
        return {"pooled_over": [], "factors": {}, "decisive": None}
    distance = [math.hypot(r["x"], r["y"]) for r in rows]
    bearing = [_bearing_deg(r) for r in rows]
    levels: dict[str, list[str]] = {
        "face toward the robot": ["+y face" if r["robot_facing_side"] > 0 else "-y face" for r in rows],
        "task": [r["task"] for r in rows],
        "distance from the base": _bins(distance, _quantile_edges(distance, 3, 2), " m"),
        "bearing from the base": _bins(bearing, _quantile_edges(bearing, 3, 0), " deg"),
        "yaw": _bins([r["yaw_deg"] % 360 for r in rows], [90.0, 180.0, 270.0], " deg"),
        "knife": [r["name"] for r in rows],
        "knife family": [family_of(r) for r in rows],
    }
    factors: dict[str, Any] = {}
    for factor, labels in levels.items():
        groups: dict[str, list] = {}
        for label, r in zip(labels, rows):
            groups.setdefault(label, []).append(r)
        if len(groups) < 2:
            continue
        rates = {label: rate_of(g).as_dict() for label, g in sorted(groups.items())}
        compared = [v["rate"] for v in rates.values() if v["trials"] >= FACTOR_MIN_TRIALS]
        spread = max(compared) - min(compared) if len(compared) >= 2 else None
        factors[factor] = {"levels": rates, "spread": spread}
    ranked = sorted((f for f in factors if factors[f]["spread"] is not None), key=lambda f: -factors[f]["spread"])
    pooled = [n for n in rows_by_method if n not in skip]
    return {"pooled_over": pooled, "factors": factors, "decisive": ranked[0] if ranked else None}


def decisive_sentence(world: str, comparison: Mapping[str, Any]) -> str:
    """One sentence: are the methods equal in ``world``, and which factor decides success."""
    eq, fac = comparison["equal"], comparison["factors"]
    if eq["equal"] is None:
        return f"{world}: no trials."
    if eq["equal"]:
        head = (f"In the {world} world the methods that choose by the pose come out equal (every 95 % "
                f"interval overlaps that of the best, {eq['best']})")
    else:
        head = (f"In the {world} world the methods differ: {', '.join(eq['apart'])} fall below the 95 % "
                f"interval of the best, {eq['best']}")
    name = fac.get("decisive")
    if name is None:
        return head + "; no factor of the pose varies enough to compare."
    levels = {k: v for k, v in fac["factors"][name]["levels"].items() if v["trials"] >= FACTOR_MIN_TRIALS}
    hi = max(levels, key=lambda k: levels[k]["rate"])
    lo = min(levels, key=lambda k: levels[k]["rate"])
    fmt = lambda v: f"{v['successes']}/{v['trials']} = {100 * v['rate']:.0f} %"  # noqa: E731
    return (f"{head}. Success depends most on the {name}: highest {hi} {fmt(levels[hi])}, lowest {lo} {fmt(levels[lo])} "
            f"(pooled over {len(fac['pooled_over'])} methods; the random candidate left out).")


def method_order(names: Sequence[str]) -> list[str]:
    """Ours and the baselines first (METHODS), then the ablations, then anything else as given."""
    known = [m for m in (*METHODS, *ABLATIONS) if m in names]
    return known + [n for n in names if n not in known]


__all__ = ["WORLDS", "parse_worlds", "check_worlds", "field_world", "SOURCES", "WorldRun", "world_comparison",
           "methods_equal", "success_factors", "decisive_sentence", "method_order", "OURS", "FAMILY_EXPERIMENT",
           "paper_family_queries", "by_family", "family_rows", "family_of"]
