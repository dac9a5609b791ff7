"""Updates that can learn (issue 14 item 5): learn on a stream, measure on a held-out set.

A planner is replayed on a *stream* of queries with exploration on failure (after a failed
execution its next best choices, up to ``max_attempts`` executions a query,
:func:`kbgrasp.planner.replay.replay`), and its successes update it (Section V-B). At
several points along the stream (``checkpoints``: queries of the stream seen so far, whole
rounds) it is frozen and measured, **without updates**, on a *held-out* set of queries
disjoint from the stream (:func:`check_disjoint`). Three planners:

* **ours**: the four-layer codebook with Section V-B's updates (the changed branch rebuilt);
* **nearest neighbour, appending**: the nearest raw candidate by eq 13, each success appended
  as a new candidate (:class:`AppendingNearestPlanner`); explored the same way (its next
  nearest candidates);
* **no updates**: ours as built, at every point (checkpoint 0 of ours).

The stream and the held-out set come from the *training* distribution, never from the
Table IV knives: in the paper's world, knives of random dims inside the box of the Table III
knives, each at a random yaw (:func:`paper_sets`); in the field world, the Table III knives
at the field world's training placements of seeds that are not the knowledge base's
(:func:`field_sets`). The held-out trials go through a :class:`~kbgrasp.evaluation.trialcache.TrialCache`:
a held-out query whose chosen grasp did not change since the last point is not simulated again;
the stream's executions go through the same cache (:class:`~kbgrasp.evaluation.trialcache.CachedReplayExecutor`),
so a stopped study resumes without simulating them again.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np

from kbgrasp.evaluation.experiments import wilson_interval
from kbgrasp.evaluation.trialcache import CachedReplayExecutor, TrialCache
from kbgrasp.planner import baselines
from kbgrasp.planner.interface import Choice, Outcome, Planner, Request
from kbgrasp.planner.ours import CodebookPlanner
from kbgrasp.planner.replay import ROUND_SIZE, Query, replay, request_of
from kbgrasp.psi import SLICE_D, SLICE_O, SLICE_T, task_code
from kbgrasp.som import Codebook, GrowthCapWarning
from kbgrasp.tasks import Task

OURS, NEAREST, FROZEN = "ours, with updates", "nearest neighbour, appending", "no updates (ours as built)"
LEARNERS = (OURS, NEAREST)
# Seeds of the stream and of the held-out set, offset from the knowledge base's collection
# seed: never the collection's own placements, never each other's.
STREAM_SEED, HELD_OUT_SEED = 1000, 2000


class AppendingNearestPlanner(Planner):
    """The nearest raw candidate of the task by eq 13 (as :class:`baselines.NearestCandidatePlanner`);
    each success of a round is appended as a candidate (what it was told, G as measured)."""

    def fit(self, table: Any) -> AppendingNearestPlanner:
        self.rows_ = np.array(table.psi, dtype=float)
        self.codebook_ = baselines.FlatCodebook(self.rows_)
        self.appended_ = 0
        return self

    def _costs(self, request: Request) -> tuple[np.ndarray, np.ndarray]:
        idx = np.flatnonzero(np.all(self.rows_[:, SLICE_T] == task_code(request.task), axis=1))
        q = np.asarray(request.pose.quat, dtype=float)
        q = q / np.linalg.norm(q)
        diff = self.rows_[idx][:, SLICE_D] - np.asarray(request.dims_cm, dtype=float)
        cost = np.einsum("ij,ij->i", diff, diff) + 2.0 - 2.0 * np.abs(self.rows_[idx][:, SLICE_O] @ q)
        return idx, cost

    def plan(self, request: Request) -> Choice:
        code = self.codebook_.select(request.task, request.dims_cm, request.pose.quat)
        return Choice(self.rows_[code, 24 - 16:].copy(), int(code))

    def alternatives(self, request: Request, n: int) -> list[Choice]:
        """The ``n`` nearest candidates of the task, distinct rows, nearest first (ties in table order)."""
        idx, cost = self._costs(request)
        order = idx[np.argsort(cost, kind="stable")][:n]
        return [Choice(self.rows_[i, 24 - 16:].copy(), int(i)) for i in order]

    def update(self, outcomes: Sequence[Outcome]) -> None:
        new = [o.candidate() for o in outcomes if o.success]
        if new:
            self.rows_ = np.vstack([self.rows_, *new])
            self.codebook_ = baselines.FlatCodebook(self.rows_)
            self.appended_ += len(new)


# -- the stream and the held-out set ----------------------------------------------------------


def query_key(q: Query) -> tuple:
    """What makes two queries the same trial setting (placement and task)."""
    p = q.placement
    return (tuple(float(v) for v in q.knife.as_cm), round(float(q.yaw_deg), 6), round(float(p.x), 6),
            round(float(p.y), 6), str(p.world), str(p.family), int(p.shape_seed), q.task.value)


def check_disjoint(stream: Sequence[Query], held: Sequence[Query], known: Sequence[Query] = ()) -> None:
    """Refuse a held-out set that shares a placement with the stream (or either with ``known``,
    e.g. the knowledge base's own slots).

    Raises:
        ValueError: the shared placements.
    """
    def places(qs: Sequence[Query]) -> set:  # dims, yaw, x, y, world: the pose, whatever the shape
        return {query_key(q)[:5] for q in qs}

    s, h, k = places(stream), places(held), places(known)
    clash = (s & h) | (s & k) | (h & k)
    if clash:
        raise ValueError(f"the stream, the held-out set and the knowledge base share {len(clash)} placements, "
                         f"e.g. {sorted(clash)[0]}")


def _shuffled(queries: list[Query], seed: int) -> list[Query]:
    order = np.random.default_rng([seed, 31]).permutation(len(queries))
    return [queries[i] for i in order]


def paper_sets(kb_seed: int, stream_placements: int, held_placements: int,
               tasks: Sequence[Task] = tuple(Task)) -> tuple[list[Query], list[Query]]:
    """The paper's world: knives of random dims (to 0.1 cm) inside the Table III knives' box,
    each at one random yaw (to 0.1 deg), times ``tasks``; the stream from seed
    ``STREAM_SEED + kb_seed``, the held-out set from ``HELD_OUT_SEED + kb_seed``, in a seeded order."""
    from kbgrasp.evaluation.experiments import sample_knives

    out = []
    for base, n in ((STREAM_SEED, stream_placements), (HELD_OUT_SEED, held_placements)):
        rng = np.random.default_rng([base + kb_seed, 41])
        knives = sample_knives(rng, n, 0.0, outside=False)
        yaws = np.round(rng.uniform(0.0, 360.0, n), 1) % 360.0
        qs = [Query(k, float(y), t) for k, y in zip(knives, yaws) for t in tasks]
        out.append(_shuffled(qs, base + kb_seed))
    return out[0], out[1]


def field_sets(kb_seed: int, stream_per_knife: int, held_per_knife: int,
               tasks: Sequence[Task] = tuple(Task)) -> tuple[list[Query], list[Query]]:
    """The field world: the Table III knives at the field world's training placements
    (:func:`kbgrasp.world.training_placements`: positions, yaws, families and training shape
    seeds) of seed ``STREAM_SEED + kb_seed`` for the stream and ``HELD_OUT_SEED + kb_seed``
    for the held-out set, times ``tasks``, in a seeded order."""
    from kbgrasp.world import training_placements

    out = []
    for base, n in ((STREAM_SEED, stream_per_knife), (HELD_OUT_SEED, held_per_knife)):
        qs = [Query.at(p, t) for p in training_placements(base + kb_seed, per_knife=n) for t in tasks]
        out.append(_shuffled(qs, base + kb_seed))
    return out[0], out[1]


def kb_queries(table: Any) -> list[Query]:
    """The knowledge base's own slots as queries (to check the sets never repeat them)."""
    from kbgrasp.knife.dims import KnifeDims

    out = []
    for knife, yaw, task, world, (x, y) in zip(table.knife, table.yaw_deg, table.task, table.world, table.axis_xy):
        from kbgrasp.sim.scene import Placement

        out.append(Query(KnifeDims(*map(float, knife)), float(yaw), Task(str(task)),
                         Placement(KnifeDims(*map(float, knife)), float(yaw), x=float(x), y=float(y),
                                   world=str(world) or "paper")))
    return out


# -- the study ------------------------------------------------------------------------------------


def checkpoints_of(stream_len: int, points: int) -> list[int]:
    """``points`` positions along the stream (0 and its end included), whole rounds."""
    rounds = math.ceil(stream_len / ROUND_SIZE)
    marks = sorted({min(stream_len, ROUND_SIZE * round(rounds * k / (points - 1))) for k in range(points)})
    return marks


def held_out_rate(planner: Any, held: Sequence[Query], cache: TrialCache, executor: Executor | None) -> dict[str, Any]:
    """``planner`` frozen (only ``plan`` is called) on every held-out query; trials through ``cache``."""
    jobs = [(q, np.array(planner.plan(request_of(q)).grasp, dtype=float)) for q in held]
    before = cache.stats.executed
    outcomes = cache.run(jobs, executor=executor)
    wins = sum(o.success for o in outcomes)
    low, high = wilson_interval(wins, len(held))
    return {"successes": wins, "trials": len(held), "rate": wins / len(held), "low": low, "high": high,
            "ran": cache.stats.executed - before, "outcomes": [bool(o.success) for o in outcomes],
            "grasps": [hashlib.sha256(g.tobytes()).hexdigest()[:12] for _, g in jobs]}


def _copy(codebook: Codebook) -> Codebook:
    return Codebook.from_bytes(codebook.to_bytes(), codebook.layout)


def run_learning(codebook: Codebook, table: Any, stream: Sequence[Query], held: Sequence[Query], cache: TrialCache,
                 executor: Executor | None = None, max_attempts: int = 3, points: int = 3) -> dict[str, Any]:
    """Learn on ``stream``, measure on ``held`` at :func:`checkpoints_of` (see the module docstring).

    Returns per planner the held-out rate at each checkpoint (and which held-out queries
    succeeded, for paired comparisons), the stream's own successes and executions, and the
    codes / candidates it had."""
    check_disjoint(stream, held, kb_queries(table))
    marks = checkpoints_of(len(stream), points)
    out: dict[str, Any] = {"checkpoints": marks, "stream": len(stream), "held_out": len(held),
                           "max_attempts": max_attempts, "planners": {}}
    frozen = CodebookPlanner.prefit(_copy(codebook), learn=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GrowthCapWarning)
        base = held_out_rate(frozen, held, cache, executor)
        out["planners"][FROZEN] = {"curve": [{"seen": m, **base} for m in marks]}
        for name in LEARNERS:
            planner = CodebookPlanner.prefit(_copy(codebook), learn=True) if name == OURS \
                else AppendingNearestPlanner().fit(table)
            curve, stream_rows = [], []
            for a, b in zip([0, *marks[:-1]], marks):
                for t in replay(planner, list(stream[a:b]), CachedReplayExecutor(cache, executor),
                                max_attempts=max_attempts):
                    stream_rows.append({"success": bool(t.result.success), "executions": max(1, len(t.tried)),
                                        "first_try": bool(t.result.success) and len(t.tried) <= 1})
                size = planner.codebook_.n_codes
                point = held_out_rate(planner, held, cache, executor)
                point["changed"] = sum(g != g0 for g, g0 in zip(point["grasps"], base["grasps"]))
                curve.append({"seen": b, "size": size, **point})
            out["planners"][name] = {
                "curve": curve, "stream_successes": sum(r["success"] for r in stream_rows),
                "stream_first_try": sum(r["first_try"] for r in stream_rows),
                "stream_executions": sum(r["executions"] for r in stream_rows)}
    return out


# -- what the updates did to the held-out queries ---------------------------------------------
# How the code a held-out query selects after the stream relates to the updates:
UNCHANGED = "the same G as built"
NEW_MODEL = "a code of a generalized model made of stream successes only"
STREAM_CODE = "a code of stream successes only, in a model of collected candidates"
MIXED_CODE = "a code mixing stream successes and collected candidates"
RESHUFFLED = "a rebuilt code of collected candidates only"
EFFECT_KINDS = (UNCHANGED, NEW_MODEL, STREAM_CODE, MIXED_CODE, RESHUFFLED)


def learned_codebook(codebook: Codebook, stream: Sequence[Query], cache: TrialCache, executor: Executor | None = None,
                     max_attempts: int = 3, points: int = 3) -> Codebook:
    """Ours after the whole stream, replayed as :func:`run_learning` does (the same rounds and
    slices, through ``cache``: nothing is simulated again that the study ran)."""
    planner = CodebookPlanner.prefit(_copy(codebook), learn=True)
    marks = checkpoints_of(len(stream), points)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GrowthCapWarning)
        for a, b in zip([0, *marks[:-1]], marks):
            list(replay(planner, list(stream[a:b]), CachedReplayExecutor(cache, executor), max_attempts=max_attempts))
    return planner.codebook_


def update_effects(codebook: Codebook, after: Codebook, held: Sequence[Query], cache: TrialCache,
                   executor: Executor | None = None) -> list[dict[str, Any]]:
    """Per held-out query: the code selected as built (``codebook``) and after the stream
    (``after``, :func:`learned_codebook`), each's success (through ``cache``), which of
    :data:`EFFECT_KINDS` the code after is, its members and stream successes among them, its
    model's dims, and the yaw between the query and the code's orientation neuron."""
    n0 = codebook.X.shape[0]
    rows_of_model = {}
    for root in after.roots:
        for d in root.children:
            for o in d.children:
                for g in o.children:
                    rows_of_model[tuple(np.sort(g.rows))] = d.rows
    out = []
    picks = [(q, codebook.select(q.task, q.knife.as_cm, q.placement.quat),
              after.select(q.task, q.knife.as_cm, q.placement.quat)) for q in held]
    trials = cache.run([(q, np.array(g, dtype=float)) for q, c0, c1 in picks
                        for g in (codebook.grasps[c0], after.grasps[c1])], executor=executor)
    for k, (q, c0, c1) in enumerate(picks):
        members = after.members(c1)
        stream_rows = int(np.sum(members >= n0))
        model = rows_of_model[tuple(np.sort(members))]
        if np.array_equal(codebook.grasps[c0], after.grasps[c1]):
            kind = UNCHANGED
        elif not np.any(model < n0):
            kind = NEW_MODEL
        elif stream_rows == members.size:
            kind = STREAM_CODE
        elif stream_rows:
            kind = MIXED_CODE
        else:
            kind = RESHUFFLED
        o = after.codes[c1, SLICE_O]
        yaw = float(np.degrees(2.0 * np.arctan2(o[3], o[0])) % 360.0)
        out.append({"task": q.task.value, "dims": [float(v) for v in q.knife.as_cm], "yaw": float(q.yaw_deg),
                    "before": bool(trials[2 * k].success), "after": bool(trials[2 * k + 1].success),
                    "stage_after": trials[2 * k + 1].stage, "kind": kind, "members": int(members.size),
                    "stream_members": stream_rows, "code_dims": [float(v) for v in after.codes[c1, SLICE_D]],
                    "code_yaw": yaw, "yaw_gap": abs((yaw - float(q.yaw_deg) + 180.0) % 360.0 - 180.0)})
    return out


def effects_table(effects: Sequence[dict[str, Any]]) -> str:
    """Markdown: per kind of code after the stream, the held-out queries, kept / gained / lost,
    and how many are more than 30 deg of yaw from the code's orientation neuron."""
    lines = ["| the code a held-out query selects after the stream | queries | succeeded before -> after: kept | "
             "gained | lost | failed both | yaw gap > 30 deg |", "|---|---:|---:|---:|---:|---:|---:|"]
    for kind in EFFECT_KINDS:
        e = [x for x in effects if x["kind"] == kind]
        if not e:
            continue
        lines.append(f"| {kind} | {len(e)} | {sum(x['before'] and x['after'] for x in e)} | "
                     f"{sum(x['after'] and not x['before'] for x in e)} | {sum(x['before'] and not x['after'] for x in e)} | "
                     f"{sum(not x['before'] and not x['after'] for x in e)} | {sum(x['yaw_gap'] > 30 for x in e)} |")
    return "\n".join(lines)


def sign_test(before: Sequence[bool], after: Sequence[bool]) -> dict[str, Any]:
    """Paired: held-out queries gained (failed before, succeeded after) and lost, and the
    two-sided exact binomial p of as uneven a split of the discordant pairs."""
    gained = sum((not b) and a for b, a in zip(before, after))
    lost = sum(b and (not a) for b, a in zip(before, after))
    n = gained + lost
    k = min(gained, lost)
    p = min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n) if n else 1.0
    return {"gained": gained, "lost": lost, "p": p}


def learning_verdict(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Ours at the end of the stream against ours as built, pooled over ``runs`` (paired on
    the held-out queries): "holds" when more are gained than lost with p < 0.05, "does not"
    when no more are gained than lost, else "cannot tell"."""
    before, after = [], []
    for r in runs:
        before += r["planners"][FROZEN]["curve"][-1]["outcomes"]
        after += r["planners"][OURS]["curve"][-1]["outcomes"]
    t = sign_test(before, after)
    verdict = "holds" if t["gained"] > t["lost"] and t["p"] < 0.05 else \
        "does not" if t["gained"] <= t["lost"] else "cannot tell"
    return {**t, "before": sum(before), "after": sum(after), "trials": len(before), "verdict": verdict}


def plot_learning(runs: dict[str, dict[str, dict[str, Any]]], path: Any) -> None:
    """One panel per world: held-out success against queries of the stream seen, per planner;
    each knowledge base a thin line, pooled a thick one with its 95 % Wilson band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = list(runs)
    fig, axes = plt.subplots(1, len(worlds), figsize=(6 * len(worlds), 4.2), squeeze=False)
    colours = {OURS: "C0", NEAREST: "C1", FROZEN: "0.4"}
    for ax, world in zip(axes[0], worlds):
        per_kb = runs[world]
        for k, name in enumerate((FROZEN, NEAREST, OURS)):
            pooled: dict[int, list[int]] = {}
            for kb, r in per_kb.items():
                xs = [c["seen"] for c in r["planners"][name]["curve"]]
                ys = [100 * c["rate"] for c in r["planners"][name]["curve"]]
                ax.plot(xs, ys, "-", color=colours[name], alpha=0.3, lw=0.8)
                for c in r["planners"][name]["curve"]:
                    s = pooled.setdefault(c["seen"], [0, 0])
                    s[0] += c["successes"]
                    s[1] += c["trials"]
            xs = sorted(pooled)
            ys = np.array([100 * pooled[x][0] / pooled[x][1] for x in xs])
            band = np.array([wilson_interval(*pooled[x]) for x in xs]) * 100
            dx = 0.25 * (k - 1)
            ax.errorbar(np.array(xs) + dx, ys, yerr=[np.maximum(0, ys - band[:, 0]), np.maximum(0, band[:, 1] - ys)],
                        fmt="-o", color=colours[name], label=f"{name} (pooled, 95 % Wilson)", lw=2, ms=4, capsize=3)
        n_held = next(iter(per_kb.values()))["held_out"]
        ax.set_title(f"{world} world: {len(per_kb)} knowledge bases, {n_held} held-out queries each", fontsize=9)
        ax.set_xlabel("stream queries learned from (with exploration on failure)")
        ax.set_ylabel("held-out success without updates [%]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def learning_table(runs: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Markdown: per world and planner, the held-out successes at each point, per knowledge
    base and pooled (95 % Wilson); then the stream's own successes and executions."""
    lines = []
    for world, per_kb in runs.items():
        names = list(per_kb)
        marks = next(iter(per_kb.values()))["checkpoints"]
        lines += [f"**{world} world** ({', '.join(names)}; {next(iter(per_kb.values()))['held_out']} held-out "
                  f"queries each; the stream's own successes / executions in the last column)", "",
                  "| planner | " + " | ".join(f"after {m}" for m in marks) + " | stream |",
                  "|---|" + "---:|" * (len(marks) + 1)]
        for name in (FROZEN, NEAREST, OURS):
            cells = []
            for k in range(len(marks)):
                per = [r["planners"][name]["curve"][k] for r in per_kb.values()]
                s, t = sum(c["successes"] for c in per), sum(c["trials"] for c in per)
                low, high = wilson_interval(s, t)
                cells.append(f"{' + '.join(str(c['successes']) for c in per)} = {s}/{t} = {100 * s / t:.0f} % "
                             f"[{100 * low:.0f}, {100 * high:.0f}]")
            if name != FROZEN:
                last = [r["planners"][name]["curve"][-1] for r in per_kb.values()]
                cells[-1] += f" ({sum(c.get('changed', 0) for c in last)} with another G than as built)"
            ps = [r["planners"][name] for r in per_kb.values()]
            stream = "-" if name == FROZEN else (f"{sum(p['stream_successes'] for p in ps)}/"
                                                 f"{sum(r['stream'] for r in per_kb.values())} "
                                                 f"({sum(p['stream_executions'] for p in ps)} executions)")
            lines.append(f"| {name} | " + " | ".join(cells) + f" | {stream} |")
        lines.append("")
    return "\n".join(lines)
