"""Success against the number of codes (issue 14 item 2), every method on the same trials.

At each requested size N (:data:`SIZES`, then "all"):

* **ours**: the four-layer codebook built to exactly N codes (``kbgrasp build --codes N``,
  :func:`kbgrasp.planner.build.fit_to_budget`: layers 3 and 4 grown from one neuron, their
  deltas scaled by one factor). Where no scale gives exactly N the size is *not met*: the
  sweep says so with the nearest counts the knob reached, and measures ours at the nearest
  count reached instead, at its own number of codes (never silently rounded). "all" is the
  default build (eq 10's 2^K sizes);
* **k-means** and **k-medoids** with the same codes per task as ours at that size
  (:mod:`kbgrasp.planner.baselines`); where ours did not meet N, N split between the tasks
  in proportion to their candidates;
* **random subset**: that many candidates of each task drawn at random (seeded by the seed
  and N), eq 13 among them;
* **nearest raw candidate**: every candidate a code (the full size, once).

Every method answers the same queries (the Table IV knives x ``yaws`` x both tasks, 72 by
default); each (query, grasp) is simulated once (:class:`~kbgrasp.evaluation.trialcache.TrialCache`):
where two methods pick the same grasp for a query (a medoid, a subset's candidate and the
nearest raw candidate are all candidates) the one trial serves both, and each point says how
many of its trials it ran and how many it shared.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from typing import Any

import numpy as np

from kbgrasp.errors import UserError
from kbgrasp.evaluation.experiments import wilson_interval
from kbgrasp.evaluation.trialcache import TrialCache, trial_key
from kbgrasp.knife.dims import NOVEL_KNIVES, PRESETS, TRAINING_YAWS_DEG
from kbgrasp.planner import baselines
from kbgrasp.planner.build import NetworkParameters, fit_to_budget
from kbgrasp.planner.interface import Request
from kbgrasp.planner.ours import CodebookPlanner
from kbgrasp.planner.replay import Query, request_of
from kbgrasp.psi import SLICE_T, task_code
from kbgrasp.som import GrowthCapWarning
from kbgrasp.tasks import Task

SIZES = (12, 24, 36, 48, 96)  # then "all"
ALL = "all"
OURS, KMEANS, KMEDOIDS, SUBSET, NEAREST = ("ours (build --codes N)", "k-means", "k-medoids", "random subset",
                                           "nearest raw candidate")
SWEEP_METHODS = (OURS, KMEANS, KMEDOIDS, SUBSET, NEAREST)
DEFAULT_YAWS = TRAINING_YAWS_DEG[::3]  # 12 yaws x 3 knives x 2 tasks = 72 trials a point
FULL_YAWS = TRAINING_YAWS_DEG  # 216: the Table IV trials


def sweep_queries(yaws: Sequence[float] = DEFAULT_YAWS) -> list[Query]:
    return [Query(PRESETS[k], float(y), t) for k in NOVEL_KNIVES for y in yaws for t in Task]


class RandomSubsetPlanner(baselines.FlatPlanner):
    """Eq 13 among ``sizes[task]`` candidates of each task drawn at random without replacement:
    the first ``sizes[task]`` of one random order of the task's candidates (seeded by
    ``random_state`` and the task), so the subsets of one seed are **nested** across sizes (the
    12 are among the 24, the 24 among the 36, ...). Each is still a uniform random subset of its
    size; nested, a query whose nearest drawn candidate is among the smaller subset picks the
    same candidate at both sizes, and the trial cache runs that trial once (common random
    numbers: the sizes differ only by the candidates added)."""

    def __init__(self, sizes: Mapping[Task, int], random_state: int = 0) -> None:
        self.sizes, self.random_state = sizes, random_state

    def drawn(self, table: Any) -> np.ndarray:
        """The table rows drawn (indices, ascending within each task)."""
        out = []
        for k_task, task in enumerate(Task):
            k = self.sizes.get(task, 0)
            idx = np.flatnonzero(np.all(table.psi[:, SLICE_T] == task_code(task), axis=1))
            if not 0 <= k <= idx.size:
                raise ValueError(f"cannot draw {k} of {idx.size} {task.value} candidates")
            order = np.random.default_rng([self.random_state, 23, k_task]).permutation(idx.size)
            out.append(idx[np.sort(order[:k])])
        return np.concatenate(out)

    def _codebook(self, table: Any) -> baselines.FlatCodebook:
        return baselines.FlatCodebook(table.psi[self.drawn(table)])


def _split(n: int, table: Any) -> dict[Task, int]:
    """``n`` codes between the tasks in proportion to their candidates (largest remainder)."""
    counts = {t: int(np.sum(np.all(table.psi[:, SLICE_T] == task_code(t), axis=1))) for t in Task}
    total = sum(counts.values())
    raw = {t: n * c / total for t, c in counts.items()}
    out = {t: int(np.floor(v)) for t, v in raw.items()}
    for t in sorted(raw, key=lambda t: -(raw[t] - out[t]))[:n - sum(out.values())]:
        out[t] += 1
    return out


def ours_at(rows: np.ndarray, n: int | str, params: NetworkParameters = NetworkParameters()) -> dict[str, Any]:
    """Our codebook at ``n`` codes (or the default build for ``"all"``): ``{"codebook", "met",
    "scale", "note", "tried"}``; an unmet budget keeps the message and the nearest build."""
    built: dict[float, Any] = {}

    def fit(p: NetworkParameters):
        net = p.network().fit(rows)
        built[p.quat_delta[0] / params.quat_delta[0]] = net
        return net

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GrowthCapWarning)
        if n == ALL:
            return {"codebook": params.network().fit(rows).codebook_, "met": True, "scale": None,
                    "note": "the default build (eq 10's 2^K sizes)", "tried": []}
        try:
            net, budget = fit_to_budget(rows, params, int(n), fit=fit)
            return {"codebook": net.codebook_, "met": True, "scale": budget["scale"], "note": "",
                    "tried": budget["tried"]}
        except UserError as exc:
            scale, net = min(built.items(), key=lambda kv: (abs(kv[1].n_codes_ - int(n)), kv[1].n_codes_))
            return {"codebook": net.codebook_, "met": False, "scale": scale,
                    "note": f"{exc}; measured at the nearest count reached, {net.n_codes_} codes (s = {scale:.4g})",
                    "tried": sorted([s, b.n_codes_] for s, b in built.items())}


def plan_sweep(table: Any, sizes: Sequence[int | str] = (*SIZES, ALL), seed: int = 0) -> list[dict[str, Any]]:
    """The sweep's points, each with its fitted planner (``"planner"``), not yet run."""
    return [p for n in sizes for p in plan_size(table, n, seed)] + [plan_nearest(table)]


def plan_nearest(table: Any) -> dict[str, Any]:
    """The nearest raw candidate's point (every candidate a code)."""
    return {"requested": ALL, "method": NEAREST, "codes": len(table), "met": True, "note": "every candidate",
            "per_task": _split(len(table), table), "planner": baselines.NearestCandidatePlanner().fit(table)}


def plan_size(table: Any, n: int | str, seed: int = 0) -> list[dict[str, Any]]:
    """The points of one size ``n``: ours and the three others at its codes per task."""
    points: list[dict[str, Any]] = []
    ours = ours_at(table.psi, n)
    cb = ours["codebook"]
    per_task = baselines.codes_per_task(cb) if ours["met"] else _split(int(n), table)
    base = {"requested": n}
    points.append({**base, "method": OURS, "codes": cb.n_codes, "per_task": baselines.codes_per_task(cb),
                   "met": ours["met"], "scale": ours["scale"], "note": ours["note"], "tried": ours["tried"],
                   "planner": CodebookPlanner.prefit(cb, learn=False)})
    for method, cls in ((KMEANS, baselines.KMeansPlanner), (KMEDOIDS, baselines.KMedoidsPlanner),
                        (SUBSET, RandomSubsetPlanner)):
        points.append({**base, "method": method, "codes": sum(per_task.values()), "per_task": per_task,
                       "met": True, "note": "" if ours["met"] else "ours not met: N split by candidates",
                       "planner": cls(per_task, random_state=seed).fit(table)})
    return points


def run_sweep(table: Any, queries: Sequence[Query], cache: TrialCache, executor: Executor | None = None,
              sizes: Sequence[int | str] = (*SIZES, ALL), seed: int = 0) -> dict[str, Any]:
    """Every point of :func:`plan_sweep` on ``queries``; trials shared through ``cache``.

    Returns ``{"points": [...], "queries": n, "cache": {...}}``; each point has its
    successes, trials, 95 % Wilson interval, and how many of its trials were first run for
    it (``ran``) or shared with an earlier point (``shared``)."""
    requests: list[Request] = [request_of(q) for q in queries]
    before = cache.stats.executed
    known = set(cache.trials)
    points: list[dict[str, Any]] = []
    jobs, owner, outcomes = [], [], []
    # The next size is fitted (a thread) while this size's trials run in the workers: the
    # fits of ours, k-means and k-medoids are what would otherwise leave the workers idle.
    with ThreadPoolExecutor(1) as fitting:
        planned = [fitting.submit(plan_size, table, n, seed) for n in sizes] + [fitting.submit(plan_nearest, table)]
        for future in planned:
            got = future.result()
            batch = []
            for p in got if isinstance(got, list) else [got]:
                points.append(p)
                for q, r in zip(queries, requests):
                    batch.append((q, p["planner"].plan(r).grasp))
                    owner.append(len(points) - 1)
            jobs += batch
            outcomes += cache.run(batch, executor=executor)
    first: dict[str, int] = {}
    for i, (q, g) in zip(owner, jobs):
        first.setdefault(trial_key(q, g, _physics()), i)
    out = []
    for i, p in enumerate(points):
        mine = [k for k, o in enumerate(owner) if o == i]
        keys = [trial_key(*jobs[k], _physics()) for k in mine]
        wins = sum(outcomes[k].success for k in mine)
        low, high = wilson_interval(wins, len(mine))
        stages: dict[str, int] = {}
        for k in mine:
            if not outcomes[k].success:
                stages[outcomes[k].stage] = stages.get(outcomes[k].stage, 0) + 1
        row = {k: v for k, v in p.items() if k != "planner"}
        row["per_task"] = {t.value if isinstance(t, Task) else t: v for t, v in row["per_task"].items()}
        ran = sum(first[k] == i and k not in known for k in set(keys))
        row.update({"successes": wins, "trials": len(mine), "rate": wins / len(mine) if mine else None,
                    "low": low, "high": high, "failures_by_stage": stages, "ran": ran, "shared": len(mine) - ran})
        out.append(row)
    return {"points": out, "queries": len(queries), "trials_asked": len(jobs),
            "cache": {"executed": cache.stats.executed - before, "distinct_trials": len(set(
                trial_key(q, g, _physics()) for q, g in jobs))}}


def _physics():
    from kbgrasp.sim.scene import DEFAULT_PHYSICS

    return DEFAULT_PHYSICS


def sweep_table(results: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown: one row per (size, method), one column per knowledge base, then pooled."""
    names = list(results)
    header = "| N requested | method | " + " | ".join(names) + " | pooled |"
    lines = [header, "|---|---|" + "---:|" * (len(names) + 1)]
    keys = [(p["requested"], p["method"]) for p in next(iter(results.values()))["points"]]
    for n, method in keys:
        cells, s, t = [], 0, 0
        for name in names:
            p = next((x for x in results[name]["points"] if x["requested"] == n and x["method"] == method), None)
            if p is None:
                cells.append("-")
                continue
            met = "" if p["met"] else " (not met)"
            cells.append(f"{p['codes']} codes{met}: {p['successes']}/{p['trials']} [{100 * p['low']:.0f}, "
                         f"{100 * p['high']:.0f}]")
            s, t = s + p["successes"], t + p["trials"]
        low, high = wilson_interval(s, t)
        pooled = f"{s}/{t} = {100 * s / t:.1f} % [{100 * low:.1f}, {100 * high:.1f}]" if t else "-"
        lines.append(f"| {n} | {method} | " + " | ".join(cells) + f" | {pooled} |")
    return "\n".join(lines)


def unmet(results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """One line per budget ours could not meet, per knowledge base."""
    return [f"{name}: --codes {p['requested']}: {p['note']}" for name, r in results.items() for p in r["points"]
            if p["method"] == OURS and not p["met"]]


def plot_sweep(results: Mapping[str, Mapping[str, Any]], path: Any) -> None:
    """Success against codes, per method: pooled over the knowledge bases (line, 95 % Wilson
    band of the pooled counts) and each knowledge base's point (small markers, its interval)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    colours = dict(zip(SWEEP_METHODS, ("C0", "C1", "C2", "C3", "k")))
    names = list(results)
    for m_i, method in enumerate(SWEEP_METHODS):
        by_n: dict[Any, list] = {}
        for k, name in enumerate(names):
            for p in results[name]["points"]:
                if p["method"] != method:
                    continue
                by_n.setdefault(p["requested"], []).append(p)
                jitter = 1 + 0.025 * (k - (len(names) - 1) / 2) + 0.012 * (m_i - 2)
                x = p["codes"] * jitter
                ax.errorbar([x], [100 * p["rate"]], yerr=[[max(0.0, 100 * (p["rate"] - p["low"]))],
                                                            [max(0.0, 100 * (p["high"] - p["rate"]))]],
                            fmt="o" if p["met"] else "x", ms=3, color=colours[method], alpha=0.35, lw=0.8)
        xs, ys, lo, hi = [], [], [], []
        for n, ps in by_n.items():
            s, t = sum(p["successes"] for p in ps), sum(p["trials"] for p in ps)
            low, high = wilson_interval(s, t)
            xs.append(float(np.mean([p["codes"] for p in ps])))
            ys.append(100 * s / t)
            lo.append(100 * low)
            hi.append(100 * high)
        order = np.argsort(xs)
        xs, ys, lo, hi = (np.asarray(v)[order] for v in (xs, ys, lo, hi))
        shift = 1 + 0.012 * (m_i - 2)
        ax.errorbar(xs * shift, ys, yerr=[np.maximum(0, ys - lo), np.maximum(0, hi - ys)], fmt="-o" if len(xs) > 1
                    else "s", color=colours[method], label=method, ms=5, capsize=3, lw=1.6)
    ax.set_xscale("log")
    ticks = sorted({int(round(p["codes"])) for r in results.values() for p in r["points"]} | set(SIZES))
    ax.set_xticks(ticks)
    ax.set_xticklabels([str(t) for t in ticks], fontsize=7, rotation=45)
    ax.set_xlabel("codes (log scale)")
    ax.set_ylabel("success [%] (95 % Wilson)")
    n_q = next(iter(results.values()))["queries"]
    ax.set_title(f"Success against the number of codes: {len(names)} knowledge bases x {n_q} Table IV trials a point\n"
                 "lines: pooled over the knowledge bases; markers: each one (x: a budget ours could not meet)",
                 fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
