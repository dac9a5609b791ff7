"""The paper's claims under measurement (issue 14): every study, on several knowledge bases.

    MUJOCO_GL=egl nice -n 10 .venv/bin/python benchmarks/claims.py --db KB [--db KB2 ...]
        [--field-db FKB ...] [--studies cpu,validate,sweep,learning] [--out results/claims]
        [--workers 2] [--full] [--write-notes]
    MUJOCO_GL=egl nice -n 10 .venv/bin/python benchmarks/claims.py --studies all --out OUT --kb-dir OUT/kbs \
        [--full] [--write-notes]     # everything, the knowledge bases' collection included

``--studies all`` runs the whole study at its sizes as steps (each a process of this script with
one worker: the collection of each knowledge base, then per knowledge base the sweep, the
learning study in each world, the validation, and the CPU study on all three), ``--workers`` of
them side by side, the longest chain first, so no worker waits on another's tail; it prints the
run's cost (wall time x the bare arm's steps/s at its start and end) with each step's share and
the idle cores'. Rerun the same command to resume: finished steps (``OUT/steps/``) are skipped,
a stopped one goes on from the trial cache and the collections' databases.

Studies (``--studies``, comma-separated; default ``cpu``), each writing its JSON into ``--out``
(a rerun of a study replaces its file; every simulated trial is kept in ``--out``/trials.jsonl,
:class:`kbgrasp.evaluation.trialcache.TrialCache`, so a stopped study resumes and no (query,
grasp) is simulated twice):

* ``collect``: the knowledge bases themselves, ``--kb-dir DIR --kb-seeds 0,1,2``: the paper's 432
  slots (``DIR/paper_s{S}.sqlite``) and the field world's 6 knives x ``--field-placements`` x 2
  tasks (``DIR/field_s{S}.sqlite``, at most ``--field-max-attempts`` attempts a slot), each
  with the default codebook built; resumed like ``kbgrasp collect``. They become the
  ``--db`` / ``--field-db`` of the other studies when those are not given.
* ``cpu``: :func:`kbgrasp.evaluation.claims.run_claims` on every ``--db``: sign, the 36,
  convergence (``--seeds``, ``--epochs``), Figs. 4/5, codes after updates (``claims.json``,
  ``convergence.png``); no trial.
* ``validate``: the delta readings by leave-one-knife-out on every ``--db``
  (``--validate-deltas`` yaws, default 0,60,...,300: 144 trials a knowledge base).
* ``sweep``: success against the number of codes (:mod:`kbgrasp.evaluation.budget_sweep`)
  on every ``--db``: 72 Table IV trials a point (``--full``: 216).
* ``learning``: updates that can learn (:mod:`kbgrasp.evaluation.learning`) on every ``--db``
  (the paper's world) and ``--field-db`` (the field world): ``--stream`` knives (the field
  world: ``--field-stream`` placements a knife; x 2 tasks) learned with exploration
  (``--max-attempts``), measured on ``--held-out`` (``--field-held-out``) at ``--points`` points
  (default 2: as built and after the stream; ``--full``: twice the sets and 3 points).

After the studies the claims table is rendered from every JSON in ``--out``, and the sweep's
and the learning study's plots (``code_budget.png``, ``learning.png``); ``--write-notes``
puts the table at the top of docs/paper-notes.md, the plots into docs/img/ and the summary the
demo's report reads into kbgrasp/evaluation/claims_measured.json. Each run appends its cost
(wall time x the bare arm's steps/s measured at its start and end, the lower,
kbgrasp.robot.yardstick) to ``--out``/costs.jsonl; the rendered table states their sum.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


ROOT = Path(__file__).resolve().parent.parent
NOTES = ROOT / "docs" / "paper-notes.md"
BEGIN, END = "<!-- claims table: benchmarks/claims.py --write-notes -->", "<!-- end of the claims table -->"


def write_notes(table: str, command: str) -> None:
    text = NOTES.read_text()
    block = f"{BEGIN}\n## The paper's claims, measured\n\n{table}\n\nReproduce: {command}.\n{END}\n"
    if BEGIN in text:
        head, rest = text.split(BEGIN, 1)
        text = head + block + rest.split(END, 1)[1].lstrip("\n")
    else:
        first, rest = text.split("\n", 1)
        text = f"{first}\n\n{block}{rest}"
    NOTES.write_text(text)


STUDIES = ("collect", "cpu", "validate", "sweep", "learning")


def _name(db: Path) -> str:
    return db.stem


def log_cost(out: Path, part: str, cost: dict) -> None:
    with (out / "costs.jsonl").open("a") as f:
        f.write(json.dumps({"part": part, **cost}) + "\n")


def collect_kbs(args) -> None:
    """The paper's 432 slots and the field world's slots, per seed, each built."""
    from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES, TRAINING_YAWS_DEG
    from kbgrasp.knowledge.collect import build_slots, collect, field_slots
    from kbgrasp.knowledge.store import KnowledgeBase
    from kbgrasp.planner.build import DEFAULT_NAME, NetworkParameters, build_codebook
    from kbgrasp.tasks import Task

    args.kb_dir.mkdir(parents=True, exist_ok=True)
    for seed in args.kb_seeds:
        for world in args.collect_worlds:
            db = args.kb_dir / f"{world}_s{seed}.sqlite"
            if world == "paper":
                slots = build_slots([PRESETS[k] for k in TRAINING_KNIVES], TRAINING_YAWS_DEG, list(Task))
                attempts = 10
            else:
                if args.field_placements == 0:
                    continue
                slots = field_slots(seed, None, list(Task), args.field_placements)
                attempts = args.field_max_attempts
            summary = collect(db, slots, seed, attempts, args.workers)
            args.attempts_run = getattr(args, "attempts_run", 0) + summary["run"]["attempts_run"]
            with KnowledgeBase.open(db) as kb:
                if "som" not in kb.codebook_names() or summary["run"]["slots_run"]:
                    build_codebook(kb, NetworkParameters(), DEFAULT_NAME)
                n = len(kb.candidates())
            print(f"  {db}: {len(slots)} slots, {n} candidates ({summary['run']['attempts_run']} attempts run now)",
                  flush=True)
            if summary["run"]["interrupted"]:
                raise KeyboardInterrupt


def load_built(db: Path):
    from kbgrasp.knowledge.store import KnowledgeBase

    with KnowledgeBase.open(db, readonly=True) as kb:
        table = kb.candidates()
        codebook, _ = kb.load_built_codebook("som")
        return kb.seed, table, codebook


def run_sweep_study(args, cache, executor) -> None:
    from kbgrasp.evaluation.budget_sweep import DEFAULT_YAWS, FULL_YAWS, run_sweep, sweep_queries

    (args.out / "sweep").mkdir(exist_ok=True)
    from kbgrasp.evaluation.budget_sweep import ALL, SIZES

    yaws = [float(y) for y in args.sweep_yaws.split(",")] if args.sweep_yaws else FULL_YAWS if args.full else DEFAULT_YAWS
    queries = sweep_queries(yaws)
    sizes = [ALL if s.strip() == ALL else int(s) for s in args.sweep_sizes.split(",")] if args.sweep_sizes \
        else [*SIZES, ALL]
    for db in args.db:
        seed, table, _ = load_built(db)
        t0 = time.perf_counter()
        r = run_sweep(table, queries, cache, executor, sizes=sizes, seed=seed or 0)
        r.update({"db": str(db), "kb_seed": seed, "candidates": len(table), "wall_s": time.perf_counter() - t0})
        (args.out / "sweep" / f"{_name(db)}.json").write_text(json.dumps(r, indent=1) + "\n")
        print(f"  sweep {db.name}: {r['trials_asked']} trials asked, {r['cache']['executed']} simulated now "
              f"({r['cache']['distinct_trials']} distinct)", flush=True)


def run_learning_study(args, cache, executor) -> None:
    from kbgrasp.evaluation.learning import field_sets, paper_sets, run_learning

    (args.out / "learning").mkdir(exist_ok=True)
    scale = 2 if args.full else 1
    for world, dbs in (("paper", args.db), ("field", args.field_db)):
        if world not in args.worlds:
            continue
        for db in dbs:
            seed, table, codebook = load_built(db)
            make = paper_sets if world == "paper" else field_sets
            per = (args.stream if world == "paper" else args.field_stream) * scale
            held = (args.held_out if world == "paper" else args.field_held_out) * scale
            stream, held_out = make(seed or 0, per, held)
            t0 = time.perf_counter()
            r = run_learning(codebook, table, stream, held_out, cache, executor, args.max_attempts, args.points)
            r.update({"db": str(db), "kb_seed": seed, "world": world, "candidates": len(table),
                      "wall_s": time.perf_counter() - t0})
            (args.out / "learning" / f"{world}_{_name(db)}.json").write_text(json.dumps(r, indent=1) + "\n")
            curve = {n: [c["successes"] for c in p["curve"]] for n, p in r["planners"].items()}
            print(f"  learning {world} {db.name}: held-out successes at {r['checkpoints']}: {curve}", flush=True)


# -- --studies all: every step of the study, side by side ------------------------------------------

# Rough seconds of one core a step takes on the quiet machine, to start the long ones (and
# the collections that unlock them) first: a step's priority is its own estimate plus its
# longest dependent's, so the workers are not left with one long step at the end.
TRIAL_S, COLLECT_S = 0.35, 0.5
FORWARD = ("kb_dir", "field_placements", "field_max_attempts", "seeds", "epochs", "validate_deltas", "sweep_yaws",
           "sweep_sizes", "stream", "held_out", "field_stream", "field_held_out", "points", "max_attempts")


@dataclass(frozen=True)
class Step:
    """One process of ``--studies all``: ``benchmarks/claims.py`` with ``args`` and one worker."""

    name: str
    args: tuple[str, ...]
    after: tuple[str, ...]  # the steps it needs finished (the collections of its knowledge bases)
    estimate_s: float  # one core, the quiet machine: only the order depends on it


def plan_steps(args) -> list[Step]:
    """The steps of the whole study at ``args``' sizes: the six collections, then per
    knowledge base the sweep, the learning study (each world), the validation, and the CPU study."""
    from kbgrasp.evaluation.budget_sweep import DEFAULT_YAWS, FULL_YAWS, SIZES

    scale = 2 if args.full else 1
    sweep_q = 6 * (len(args.sweep_yaws.split(",")) if args.sweep_yaws else len(FULL_YAWS if args.full else DEFAULT_YAWS))
    sizes = len(args.sweep_sizes.split(",")) if args.sweep_sizes else len(SIZES) + 1
    paper = {s: args.kb_dir / f"paper_s{s}.sqlite" for s in args.kb_seeds}
    field = {s: args.kb_dir / f"field_s{s}.sqlite" for s in args.kb_seeds} if args.field_placements else {}
    steps = []
    for s in args.kb_seeds:
        steps.append(Step(f"collect-paper-s{s}", ("--studies", "collect", "--kb-seeds", str(s), "--collect-worlds",
                                                 "paper"), (), 440 * COLLECT_S * 1.3))
        if field:
            steps.append(Step(f"collect-field-s{s}", ("--studies", "collect", "--kb-seeds", str(s), "--collect-worlds",
                                                     "field"), (), 12 * args.field_placements * 1.5 * COLLECT_S * 1.3))
    dbs = tuple(x for s in args.kb_seeds for x in ("--db", str(paper[s])))
    steps.append(Step("cpu", ("--studies", "cpu", *dbs), tuple(f"collect-paper-s{s}" for s in args.kb_seeds),
                      30.0 * scale * len(args.kb_seeds)))
    for s in args.kb_seeds:
        coll = (f"collect-paper-s{s}",)
        steps.append(Step(f"sweep-s{s}", ("--studies", "sweep", "--db", str(paper[s])), coll,
                          (5 * sizes - 5) * sweep_q * 0.67 * TRIAL_S + 30))
        steps.append(Step(f"learning-paper-s{s}", ("--studies", "learning", "--worlds", "paper", "--db", str(paper[s])),
                          coll, scale * (5.6 * args.stream + 6.4 * args.held_out) * TRIAL_S))
        if field:
            steps.append(Step(f"learning-field-s{s}", ("--studies", "learning", "--worlds", "field", "--field-db",
                                                      str(field[s])), (f"collect-field-s{s}",),
                              scale * 12 * (3.8 * args.field_stream + 2.4 * args.field_held_out) * TRIAL_S))
        steps.append(Step(f"validate-s{s}", ("--studies", "validate", "--db", str(paper[s])), coll,
                          24 * len(args.validate_deltas.split(",")) * 0.63 * TRIAL_S + 15))
    return steps


def forwarded(args) -> list[str]:
    """The size options every step gets (as given: ``--full`` doubles them in the step)."""
    out = ["--full"] if args.full else []
    for name in FORWARD:
        value = getattr(args, name)
        if value is not None:
            out += [f"--{name.replace('_', '-')}", str(value)]
    return out


def _priorities(steps: list[Step]) -> dict[str, float]:
    after = {s.name: [t for t in steps if s.name in t.after] for s in steps}
    memo: dict[str, float] = {}

    def chain(s: Step) -> float:
        if s.name not in memo:
            memo[s.name] = s.estimate_s + max((chain(t) for t in after[s.name]), default=0.0)
        return memo[s.name]

    return {s.name: chain(s) for s in steps}


def run_all(args) -> int:  # noqa: C901 (a scheduler, read top to bottom)
    """Every step of :func:`plan_steps` as its own process (one worker each), ``--workers`` at
    a time, the longest chain first; a step already done with the same arguments and physics
    (``OUT/steps/NAME.json``) is skipped, a stopped one resumes (the trial cache, the
    collections' databases). The run's cost is its wall time x the bare arm's steps/s at its
    start and end (nothing of the study runs while the yardstick is measured), with each step's
    share (its wall time / the workers) and the cores left idle."""
    import signal
    import subprocess

    from kbgrasp.evaluation.trialcache import Cost, TrialCache, physics_fingerprint

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "steps").mkdir(exist_ok=True)
    (args.out / "logs").mkdir(exist_ok=True)
    fingerprint = physics_fingerprint()
    cache = TrialCache(args.out / "trials.jsonl", fingerprint)  # the file's header, before any step appends
    if cache.discarded:
        print(f"trial cache: outcomes of other physics ({cache.discarded}) set aside as trials.jsonl.stale")
    common = ["--out", str(args.out), "--workers", "1", *forwarded(args)]
    steps = plan_steps(args)
    argv = {s.name: [*s.args, *common] for s in steps}
    done: set[str] = set()
    for s in steps:
        marker = args.out / "steps" / f"{s.name}.json"
        if marker.is_file():
            m = json.loads(marker.read_text())
            if m.get("argv") == argv[s.name] and m.get("fingerprint") == fingerprint:
                done.add(s.name)
    if done:
        print(f"already done (skipped): {', '.join(sorted(done))}", flush=True)
    priority = _priorities(steps)
    pending = [s for s in steps if s.name not in done]
    running: dict[str, tuple] = {}
    failed: dict[str, int] = {}
    record: dict[str, dict] = {}

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    cost = Cost.start()
    print(f"{len(pending)} steps, {args.workers} at a time (one worker each); logs in {args.out / 'logs'}", flush=True)
    try:
        while pending or running:
            ready = [s for s in pending if all(d in done for d in s.after)]
            blocked = [s for s in pending if any(d in failed for d in s.after)]
            for s in blocked:
                pending.remove(s)
                failed[s.name] = -1
            for s in sorted(ready, key=lambda s: -priority[s.name])[:max(0, args.workers - len(running))]:
                pending.remove(s)
                log = (args.out / "logs" / f"{s.name}.log").open("a")
                cmd = [sys.executable, str(Path(__file__).resolve()), *argv[s.name], "--child", s.name]
                running[s.name] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT), time.perf_counter(),
                                   log)
                print(f"[{time.perf_counter() - cost.started:6.0f} s] start {s.name}", flush=True)
            time.sleep(0.5)
            for name, (proc, t0, log) in list(running.items()):
                rc = proc.poll()
                if rc is None:
                    continue
                log.close()
                del running[name]
                wall = time.perf_counter() - t0
                marker = args.out / "steps" / f"{name}.json"
                m = json.loads(marker.read_text()) if marker.is_file() else {}
                record[name] = {"wall_s": wall, "cpu_s": m.get("cpu_s"), "trials_simulated": m.get("trials_simulated"),
                                "rc": rc}
                if rc == 0 and m.get("argv") == argv[name]:
                    done.add(name)
                else:
                    failed[name] = rc
                print(f"[{time.perf_counter() - cost.started:6.0f} s] {'done' if name in done else f'FAILED ({rc})'} "
                      f"{name}: {wall:.0f} s wall, {m.get('cpu_s', 0):.0f} s CPU, {m.get('trials_simulated')} trials "
                      "simulated", flush=True)
    except KeyboardInterrupt:
        print("stopping the running steps (they keep what they ran)", flush=True)
        for proc, _, _ in running.values():
            proc.send_signal(signal.SIGTERM)
        for name, (proc, t0, log) in running.items():
            try:
                proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                proc.kill()
            log.close()
            record[name] = {"wall_s": time.perf_counter() - t0, "rc": "stopped"}
        raise
    finally:
        spent = cost.done()
        busy = sum(r["wall_s"] for r in record.values())
        log_cost(args.out, "all", {**spent, "workers": args.workers, "steps": record,
                                   "idle_core_s": max(0.0, args.workers * spent["wall_s"] - busy)})
    print("\n" + cost_breakdown(args.out), flush=True)
    if failed:
        print(f"\nfailed: {', '.join(f'{k} ({v})' for k, v in failed.items())}; rerun the same command to resume")
        return 1
    return 0


def cost_breakdown(out: Path) -> str:
    """Markdown: the ``--studies all`` runs in ``out``, each step's wall and CPU time, trials and
    share of the cost (its wall time / the workers x the run's mean yardstick), the idle
    cores' share, by study, and the total."""
    runs = [json.loads(line) for line in (out / "costs.jsonl").read_text().splitlines()] \
        if (out / "costs.jsonl").is_file() else []
    runs = [r for r in runs if r["part"] == "all"]
    if not runs:
        return "(no --studies all run in this folder)"
    lines = ["| step | wall [s] | CPU [s] | trials simulated | bare-arm-step equivalents: share of the wall | "
             "of the CPU |", "|---|---:|---:|---:|---:|---:|"]
    by_study: dict[str, list[float]] = {}
    total = total_low = wall = cpu_total = 0.0
    for r in runs:
        mean = sum(r["bare_arm_steps_per_s_before_after"]) / 2
        run_cpu = 0.0
        for name, st in r["steps"].items():
            share = st["wall_s"] / r["workers"] * mean
            on_cpu = (st.get("cpu_s") or 0.0) / r["workers"] * mean
            study = name.rsplit("-s", 1)[0] if name != "cpu" else "cpu"  # trials: a collection's attempts too
            acc = by_study.setdefault(study, [0.0, 0.0, 0.0])
            acc[0] += share
            acc[1] += st.get("trials_simulated") or 0
            acc[2] += on_cpu
            run_cpu += on_cpu
            cpu = f"{st['cpu_s']:.0f}" if st.get("cpu_s") is not None else "-"
            lines.append(f"| {name} | {st['wall_s']:.0f} | {cpu} | {st.get('trials_simulated') or 0} | {share:.3g} | "
                         f"{on_cpu:.3g} |")
        idle = r["idle_core_s"] / r["workers"] * mean
        by_study.setdefault("idle cores", [0.0, 0.0, 0.0])[0] += idle
        lines.append(f"| (cores idle: {r['idle_core_s']:.0f} core-s) | | | | {idle:.3g} | |")
        cpu_total += run_cpu
        total += r["bare_arm_step_equivalents_mean_yardstick"]
        total_low += r["bare_arm_step_equivalents"]
        wall += r["wall_s"]
        sticks = " / ".join(f"{v:,.0f}" for v in r["bare_arm_steps_per_s_before_after"])
        lines.append(f"| **run: {r['wall_s']:.0f} s wall, bare arm at start / end {sticks} steps/s** | | | | "
                     f"**{r['bare_arm_step_equivalents_mean_yardstick']:.3g}** | **{run_cpu:.3g}** |")
    study = "; ".join(f"{k} {v[0]:.2g}" + (f" ({v[1]:.0f} trials; {v[2]:.2g} of CPU)" if k != "idle cores" else "")
                      for k, v in by_study.items())
    return ("\n".join(lines) + f"\n\nBy study (share of the wall at the mean yardstick): {study}.\n**Total: {total:.3g} "
            f"bare-arm-step equivalents at the mean of each run's two yardsticks ({total_low:.3g} at the lower), "
            f"{wall:.0f} s wall.** The steps' own CPU time / the workers x the mean yardstick, what the run costs "
            f"with both cores to itself: {cpu_total:.3g}.")


def gather(out: Path) -> dict:
    """Every study's JSON in ``out`` as one result for claims_table."""
    import numpy as np

    result = json.loads((out / "claims.json").read_text()) if (out / "claims.json").is_file() else {}
    sweeps = {p.stem: json.loads(p.read_text()) for p in sorted((out / "sweep").glob("*.json"))}
    if sweeps:
        result["budget_sweep"] = {"knowledge_bases": sweeps}
    learning: dict = {}
    for p in sorted((out / "learning").glob("*.json")):
        r = json.loads(p.read_text())
        learning.setdefault(r["world"], {})[p.stem] = r
    if learning:
        result["learning"] = learning
    validation = {p.stem: json.loads(p.read_text()) for p in sorted((out / "validate").glob("*.json"))}
    if validation:
        result["delta_validation_by_kb"] = validation
        result["delta_validation"] = next(iter(validation.values()))
    costs = [json.loads(line) for line in (out / "costs.jsonl").read_text().splitlines()] \
        if (out / "costs.jsonl").is_file() else []
    # Each run is costed at the lower of its two yardsticks (Cost.done) and, as the demo is, at their
    # mean; under a load that comes and goes the two differ, so both are stated.
    result["costs"] = {"runs": costs, "bare_arm_step_equivalents": sum(c["bare_arm_step_equivalents"] for c in costs),
                       "bare_arm_step_equivalents_mean_yardstick": sum(
                           c["wall_s"] * float(np.mean(c.get("bare_arm_steps_per_s_before_after",
                                                             [c["bare_arm_steps_per_s"]]))) for c in costs),
                       "wall_s": sum(c["wall_s"] for c in costs)}
    return result


def summary_for_report(result: dict) -> dict:
    """What the demo's report carries from the benchmark: the studies' JSON without trial lists."""
    keep = {k: result[k] for k in ("budget_sweep", "learning", "delta_validation", "delta_validation_by_kb", "costs")
            if k in result}
    for world in keep.get("learning", {}).values():
        for r in world.values():
            for p in r["planners"].values():
                for c in p["curve"]:
                    c.pop("grasps", None)  # the outcomes stay: the verdict pairs them
    if "costs" in keep:
        keep["costs"] = {k: v for k, v in keep["costs"].items() if k != "runs"}
    return keep


def main(argv=None) -> int:  # noqa: C901 (one script, read top to bottom)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--db", action="append", type=Path, default=[], help="a paper-world knowledge base (repeatable)")
    ap.add_argument("--field-db", action="append", type=Path, default=[], help="a field-world knowledge base (repeatable)")
    ap.add_argument("--studies", default="cpu", help=f"comma-separated, of {', '.join(STUDIES)} (default cpu); or "
                    "all: every study at once, collection included, as steps side by side (--workers at a time)")
    ap.add_argument("--kb-dir", type=Path, default=Path("results/claims/kbs"))
    ap.add_argument("--kb-seeds", default="0,1,2")
    ap.add_argument("--collect-worlds", default="paper,field", help="collect: the worlds (paper, field)")
    ap.add_argument("--field-placements", type=int, default=4, help="collect: field placements per knife")
    ap.add_argument("--field-max-attempts", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--out", type=Path, default=Path("results/claims"))
    ap.add_argument("--write-notes", action="store_true")
    ap.add_argument("--full", action="store_true",
                    help="cpu: twice the seeds and epochs; sweep: 216 trials a point; learning: twice the sets")
    ap.add_argument("--validate-deltas", metavar="YAWS", default="0,60,120,180,240,300",
                    help="validate: the held-out knife's yaws (default 6: 144 trials a knowledge base)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sweep-yaws", metavar="YAWS", help="sweep: the Table IV knives' yaws (default every 30 deg: "
                    "72 trials a point; --full every 10: 216)")
    ap.add_argument("--sweep-sizes", metavar="N,...", help="sweep: the code counts (default 12,24,36,48,96,all)")
    ap.add_argument("--stream", type=int, default=16, help="learning: the paper world's stream knives (x 2 tasks)")
    ap.add_argument("--held-out", type=int, default=16, help="learning: the paper world's held-out knives (x 2 tasks)")
    ap.add_argument("--field-stream", type=int, default=3,
                    help="learning: the field world's stream placements a knife (x 6 knives x 2 tasks)")
    ap.add_argument("--field-held-out", type=int, default=3,
                    help="learning: the field world's held-out placements a knife (x 6 knives x 2 tasks)")
    ap.add_argument("--worlds", default="paper,field", help="learning: the worlds (paper: every --db, field: every --field-db)")
    ap.add_argument("--points", type=int, help="learning: points along the stream, 0 and the end included "
                    "(default 2; --full 3)")
    ap.add_argument("--max-attempts", type=int, default=3, help="learning: executions a stream query at most")
    ap.add_argument("--validation-json", type=Path, metavar="FILE",
                    help="take the leave-one-knife-out result from FILE (a previous run's delta_validation) instead")
    ap.add_argument("--child", metavar="STEP", help=argparse.SUPPRESS)  # a step of --studies all
    args = ap.parse_args(argv)
    studies = [s.strip() for s in args.studies.split(",") if s.strip()]
    bad = [s for s in studies if s not in STUDIES and s != "all"]
    if bad:
        ap.error(f"unknown study {bad[0]!r} (of {', '.join(STUDIES)}, or all)")
    if "all" in studies and len(studies) > 1:
        ap.error("--studies all runs every study; give it alone")
    args.kb_seeds = [int(s) for s in args.kb_seeds.split(",") if s.strip()]
    args.collect_worlds = [w.strip() for w in args.collect_worlds.split(",") if w.strip()]
    if any(w not in ("paper", "field") for w in args.collect_worlds):
        ap.error("--collect-worlds: paper, field")
    if studies == ["all"]:
        rc = run_all(args)
        if rc:
            return rc
        studies = []
    if args.points is None:
        args.points = 3 if args.full else 2
    if args.full:
        args.seeds, args.epochs = 2 * args.seeds, 2 * args.epochs

    from kbgrasp.evaluation.claims import claims_table, jsonable, render_claims, run_claims
    from kbgrasp.evaluation.trialcache import Cost, TrialCache
    from kbgrasp.knowledge.store import KnowledgeBase
    from kbgrasp.workers import spawn_executor

    args.out.mkdir(parents=True, exist_ok=True)
    if not args.db:
        args.db = sorted(args.kb_dir.glob("paper_s*.sqlite")) if "collect" not in studies else \
            [args.kb_dir / f"paper_s{s}.sqlite" for s in args.kb_seeds]
    if not args.field_db:
        args.field_db = sorted(args.kb_dir.glob("field_s*.sqlite")) if "collect" not in studies else \
            [args.kb_dir / f"field_s{s}.sqlite" for s in args.kb_seeds if args.field_placements]
    import signal

    def stop(signum, frame):  # a timeout's SIGTERM: keep what ran (the trial cache, the cost line)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    # A step of --studies all is costed by the run around it (its wall time, side by side with the others).
    cost = None if args.child or not studies else Cost.start()
    cache = TrialCache(args.out / "trials.jsonl")
    if cache.discarded:
        print(f"trial cache: outcomes of other physics ({cache.discarded}) set aside as trials.jsonl.stale")
    executor = spawn_executor(args.workers) if args.workers > 1 and set(studies) & {"validate", "sweep", "learning"} \
        else None
    try:
        if "collect" in studies:
            print("== collect", flush=True)
            collect_kbs(args)
        if "cpu" in studies:
            print("== cpu: sign, the 36, convergence, Figs. 4/5, updates", flush=True)
            from kbgrasp.som.study.convergence import plot

            sets = {}
            for db in args.db:
                with KnowledgeBase.open(db, readonly=True) as kb:
                    sets[f"collected seed {kb.seed} ({db.name})"] = kb.candidates().psi
            result = run_claims(sets, seeds=args.seeds, epochs=args.epochs)
            plot([(name, c["runs"]) for name, c in result["convergence"].items()], args.out / "convergence.png")
            (args.out / "claims.json").write_text(json.dumps(jsonable(result), indent=1) + "\n")
            for name, rows in result["thirty_six"].items():
                print(f"\nthe 36, {name}:")
                for r in rows:
                    print(f"  {r['deltas']:<36} {r['start']:<26} {r['log']:<6} dims {r['dims']:>3} orientation "
                          f"{r['orientation']:>3} codes {r['grasp']:>4}")
            for name, c in result["convergence"].items():
                print(f"\nconvergence, {name}:")
                for m, s in c["summary"].items():
                    print(f"  {m:<16} epochs mean {s['epochs_mean']:.1f} median {s['epochs_median']:.1f} "
                          f"[{s['epochs_min']}, {s['epochs_max']}]  QE initial {s['qe_initial_mean']:.4f} "
                          f"final {s['qe_final_mean']:.4f}")
        if "validate" in studies:
            print("== validate: the delta readings by leave-one-knife-out", flush=True)
            from kbgrasp.evaluation.claims import leave_one_knife_out

            (args.out / "validate").mkdir(exist_ok=True)
            yaws = [float(y) for y in args.validate_deltas.split(",")]
            for db in args.db:
                if args.validation_json:
                    loaded = json.loads(args.validation_json.read_text())
                    v = {k: x for k, x in loaded.get("delta_validation", loaded).items() if k != "cost"}
                else:
                    with KnowledgeBase.open(db, readonly=True) as kb:
                        table = kb.candidates()
                    before = cache.stats.executed
                    v = leave_one_knife_out(table, yaws, args.workers, cache=cache, executor=executor,
                                            on_trial=lambda n, k, w, t: print(f"  {n}: {k} {w}/{t}", flush=True))
                    print(f"  validate {db.name}: {cache.stats.executed - before} trials simulated now", flush=True)
                (args.out / "validate" / f"{_name(db)}.json").write_text(json.dumps(v, indent=1) + "\n")
                if args.validation_json:
                    break
        if "sweep" in studies:
            print("== sweep: success against the number of codes", flush=True)
            run_sweep_study(args, cache, executor)
        if "learning" in studies:
            print("== learning: a stream with updates, a held-out set without", flush=True)
            run_learning_study(args, cache, executor)
    finally:
        if executor is not None:
            executor.shutdown(cancel_futures=True)
        if cost is not None and studies:
            spent = cost.done()
            log_cost(args.out, ",".join(studies), {**spent, "trials_simulated": cache.stats.executed,
                                                   "trials_reused": cache.stats.reused})
            print(f"\nthis run: {spent['wall_s']:.0f} s wall x {spent['bare_arm_steps_per_s']:,.0f} bare-arm steps/s = "
                  f"{spent['bare_arm_step_equivalents']:.3g} bare-arm-step equivalents; {cache.stats.executed} trials "
                  f"simulated, {cache.stats.reused} reused (machine shared)", flush=True)
    if args.child:  # done: the scheduler reads this (and skips the step when it is run again)
        marker = {"step": args.child, "argv": list(argv if argv is not None else sys.argv[1:])[:-2],
                  "fingerprint": cache.fingerprint, "cpu_s": time.process_time(),
                  "trials_simulated": cache.stats.executed + getattr(args, "attempts_run", 0),
                  "collection_attempts": getattr(args, "attempts_run", 0), "trials_reused": cache.stats.reused}
        (args.out / "steps" / f"{args.child}.json").write_text(json.dumps(marker, indent=1) + "\n")
        return 0

    result = gather(args.out)
    from kbgrasp.evaluation.budget_sweep import plot_sweep, sweep_table, unmet
    from kbgrasp.evaluation.learning import plot_learning

    if "budget_sweep" in result:
        sw = result["budget_sweep"]["knowledge_bases"]
        plot_sweep(sw, args.out / "code_budget.png")
        print("\n" + sweep_table(sw))
        for line in unmet(sw):
            print("  not met: " + line)
    if "learning" in result:
        from kbgrasp.evaluation.learning import learning_table

        plot_learning(result["learning"], args.out / "learning.png")
        print("\n" + learning_table(result["learning"]))
    table = render_claims(claims_table(jsonable(result))) if "thirty_six" in result else \
        render_claims([r for r in claims_table_partial(result)])
    print("\n" + table)
    total = result["costs"]
    print(f"\nall runs in {args.out}: {total['wall_s']:.0f} s, {total['bare_arm_step_equivalents']:.3g} "
          f"bare-arm-step equivalents ({total['bare_arm_step_equivalents_mean_yardstick']:.3g} at the mean of each "
          "run's two yardsticks)")
    if args.write_notes:
        whole = [r for r in total["runs"] if r["part"] == "all"]
        if whole and len(whole) == len(total["runs"]):
            command = (f"`benchmarks/claims.py --studies all --out {args.out} --kb-dir {args.kb_dir} --write-notes` "
                       f"(every study at its defaults, the collection of the {len(args.kb_seeds)} x 2 knowledge bases "
                       f"included: {total['bare_arm_step_equivalents_mean_yardstick']:.2g} bare-arm-step equivalents at "
                       f"the mean of the run's two yardsticks, {total['bare_arm_step_equivalents']:.2g} at the lower, "
                       f"{total['wall_s']:.0f} s on the shared machine; the breakdown under \"Seeds\" below)")
        else:
            command = (f"`benchmarks/claims.py --out {args.out} --studies ...` (the steps under \"Seeds\" below; "
                       f"{len(total['runs'])} runs, {total['bare_arm_step_equivalents']:.2g} bare-arm-step equivalents "
                       f"at the lower of each run's two yardsticks, "
                       f"{total['bare_arm_step_equivalents_mean_yardstick']:.2g} at their mean, "
                       f"in {total['wall_s']:.0f} s on the shared machine), then `--studies \"\" --write-notes`")
        write_notes(table, command)
        for png in ("convergence.png", "code_budget.png", "learning.png"):
            if (args.out / png).is_file():
                (ROOT / "docs" / "img" / png).write_bytes((args.out / png).read_bytes())
        measured = ROOT / "kbgrasp" / "evaluation" / "claims_measured.json"
        measured.write_text(json.dumps(summary_for_report(result), indent=1) + "\n")
        print(f"wrote the table into {NOTES.relative_to(ROOT)}, the plots into docs/img/, "
              f"{measured.relative_to(ROOT)}")
    return 0


def claims_table_partial(result: dict):
    """The rows of the studies that ran, when the CPU-only part has not (no claims.json)."""
    from kbgrasp.evaluation.claims import learning_claims, sweep_claims

    return sweep_claims(result.get("budget_sweep")) + learning_claims(result.get("learning"))


if __name__ == "__main__":
    sys.exit(main())
