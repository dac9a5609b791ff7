"""Benchmark ``kbgrasp collect``: the paper's full 432 slots on N workers, and where the time goes.

    MUJOCO_GL=egl .venv/bin/python benchmarks/collect.py              # 432 slots, 2 workers
    .venv/bin/python benchmarks/collect.py --workers 2 --json results/bench_collect.json
    .venv/bin/python benchmarks/collect.py --profile-only             # only the per-part breakdown
    .venv/bin/python benchmarks/collect.py --world field --compare-only  # field vs paper attempt per simulated second

``--world field`` runs the field world's default collection instead (432 slots at seeded
placements, docs/world.md), and adds part 3: the same knives and tasks collected in this
process in both worlds (``--compare-placements`` placements or yaws per knife, one core),
each world's cost per simulated second of attempt in bare-arm steps, and their ratio
(issue 11's target: field <= 1.3 x paper).

Part 1 runs ``python -m kbgrasp collect --workers N`` as a subprocess into a temporary
database and reports its wall time (whole process, spawn and imports included), trials/s,
attempts, the per-attempt success rate, attempts per slot, failures by stage, and the
share of time inside ``mj_step``: the sum of TrialResult.step_time over attempts divided by
(a) the sum of the trials' wall_time and (b) the process wall time x workers.

Part 2 runs a sample of slots in this process with timers around the parts of a trial
(scene build, Simulation setup, IK and path planning, mj_step, the rest: Python per-step
work such as the finger controller, contact scans, fault checks) and prints cProfile's
top functions of one tool-use slot. Every cost is also given in bare-arm-step equivalents
(wall x the bare WAM's steps/s measured in this run, ``kbgrasp.robot.yardstick``), which
compare across machines; target (issue 10): an attempt <= 20 000 of them.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import io
import json
import os
import pstats
import resource
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

TARGET_ATTEMPT_BARE_STEPS = 20_000  # issue 10: an attempt costs at most this many bare-arm steps


def run_collection(workers: int, seed: int, extra: list[str]) -> dict:
    """The full default collection in a subprocess; figures from its database."""
    with tempfile.TemporaryDirectory(prefix="kbgrasp-bench-") as tmp:
        db, js = Path(tmp) / "kb.sqlite", Path(tmp) / "summary.json"
        cmd = [sys.executable, "-m", "kbgrasp", "collect", "--workers", str(workers), "--seed", str(seed),
               "--db", str(db), "--json", str(js), "--quiet", *extra]
        load_before = os.getloadavg()[0]
        cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run(cmd, check=False, cwd=ROOT, capture_output=True, text=True)
        process_wall = time.perf_counter() - start
        cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
        load_after = os.getloadavg()[0]
        cpu = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
        if done.returncode not in (0, 1):
            raise SystemExit(f"collect failed ({done.returncode}):\n{done.stderr[-3000:]}")
        summary = json.loads(js.read_text())
        conn = sqlite3.connect(db)
        step, wall, sim, n = conn.execute(
            "SELECT SUM(step_time), SUM(wall_time), SUM(sim_time), COUNT(*) FROM attempts").fetchone()
        per_task = conn.execute(
            "SELECT s.task, COUNT(*), SUM(a.wall_time), SUM(a.step_time), SUM(a.sim_time) "
            "FROM attempts a JOIN slots s USING (slot_key) GROUP BY s.task").fetchall()
        conn.close()
    return {
        "command": "python " + " ".join(cmd[1:8]) + " --db <tmp>/kb.sqlite" + "".join(" " + e for e in extra),
        "cpu_s": cpu,
        "cpu_of_process_wall_x_workers": cpu / (process_wall * workers),
        "loadavg_1min_before_after": [load_before, load_after],
        "workers": workers,
        "process_wall_s": process_wall,
        "collect_wall_s": summary["run"]["wall_s"],
        "attempts": n,
        "trials_per_s": n / process_wall,
        "trial_wall_s": wall,
        "trial_sim_s": sim,
        "mj_step_s": step,
        "mj_step_of_trial_wall": step / wall,
        "mj_step_of_process_wall_x_workers": step / (process_wall * workers),
        "trial_wall_of_process_wall_x_workers": wall / (process_wall * workers),
        "per_task": {t: {"attempts": c, "wall_s": w, "mj_step_s": s, "sim_s": si} for t, c, w, s, si in per_task},
        "summary": summary,
        "stdout": done.stdout,
    }


class PartTimer:
    """Wall time per part; a part entered inside another part counts for the outer one."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: Counter = Counter()
        self._depth = 0

    def wrap(self, name: str, fn):
        timer = self

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            if timer._depth:
                return fn(*args, **kwargs)
            timer._depth += 1
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                timer.seconds[name] += time.perf_counter() - start
                timer.calls[name] += 1
                timer._depth -= 1

        return wrapper


def profile_parts(seed: int, yaws: list[float]) -> dict:
    """Run every training knife x ``yaws`` x task in this process with timers on the parts."""
    from kbgrasp.knowledge import collection
    from kbgrasp.sim import execution
    from kbgrasp.sim import ik
    from kbgrasp.knowledge.collection import Slot, collect_slot
    from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES
    from kbgrasp.tasks import Task

    timer = PartTimer()
    patches = [
        (collection, "build_scene", "scene build"),
        (execution, "straight_path", "IK + paths"),
        (ik.PalmIK, "solve_best", "IK + paths"),
        (ik.PalmIK, "nudge", "IK + paths"),
        (ik.PalmIK, "palm_pose", "IK + paths"),
        (ik.PalmIK, "__init__", "Simulation setup"),
        (execution.Simulation, "__init__", "Simulation setup"),
    ]
    saved = [(obj, attr, getattr(obj, attr)) for obj, attr, _ in patches]
    for obj, attr, name in patches:
        setattr(obj, attr, timer.wrap(name, getattr(obj, attr)))
    from kbgrasp.robot.yardstick import bare_arm_steps_per_second

    slots = [Slot(PRESETS[k], y, t) for k in TRAINING_KNIVES for y in yaws for t in Task]
    step = wall_trials = 0.0
    attempts = 0
    # The yardstick is measured again before every slot (best of 2 short runs, kept out of the
    # parts' times) and each slot's wall time is costed at the rate measured next to it: the
    # machine's speed drifts during a run (turbo, other load), and a yardstick taken once
    # at the start misprices everything after it.
    costed = yardstick_s = 0.0
    rates = []
    total = 0.0
    try:
        for slot in slots:
            t0 = time.perf_counter()
            rates.append(bare_arm_steps_per_second(repeats=2))
            yardstick_s += time.perf_counter() - t0
            t0 = time.perf_counter()
            outcome = collect_slot(slot, seed)
            wall = time.perf_counter() - t0
            total += wall
            costed += wall * rates[-1]
            attempts += len(outcome.attempts)
            step += sum(a.result.step_time for a in outcome.attempts)
            wall_trials += sum(a.result.wall_time for a in outcome.attempts)
    finally:
        for obj, attr, fn in saved:
            setattr(obj, attr, fn)
    parts = {"mj_step": step, **timer.seconds}
    parts["rest: Python per-step work (controller, contacts, faults, protocol)"] = total - sum(parts.values())
    return {"slots": len(slots), "attempts": attempts, "total_s": total, "trial_wall_s": wall_trials,
            "parts_s": parts, "calls": dict(timer.calls), "attempt_bare_steps_interleaved": costed / attempts,
            "yardstick_per_slot": {"min": min(rates), "median": float(np.median(rates)), "max": max(rates)}}


def cprofile_slot(seed: int) -> str:
    from kbgrasp.knowledge.collection import Slot, collect_slot
    from kbgrasp.knife.dims import PRESETS
    from kbgrasp.tasks import Task

    prof = cProfile.Profile()
    prof.enable()
    for task in Task:
        collect_slot(Slot(PRESETS["train-3"], 50.0, task), seed)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(14)
    return out.getvalue()


def compare_worlds(seed: int, per_knife: int) -> dict:
    """Cost per simulated second of attempt, paper vs field world, on one core in this process."""
    from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES, TRAINING_YAWS_DEG
    from kbgrasp.knowledge.collection import Slot, collect_slot
    from kbgrasp.tasks import Task
    from kbgrasp.world import training_placements

    knives = [PRESETS[k] for k in TRAINING_KNIVES]
    yaws = TRAINING_YAWS_DEG[::max(1, len(TRAINING_YAWS_DEG) // per_knife)][:per_knife]
    worlds = {
        "paper": [Slot(k, y, t) for k in knives for y in yaws for t in Task],
        "field": [Slot.of(p, t) for p in training_placements(seed, knives, per_knife) for t in Task],
    }
    out = {name: {"slots": len(slots), "attempts": 0, "successes": 0, "wall_s": 0.0, "sim_s": 0.0, "by_task": {}}
           for name, slots in worlds.items()}
    # Interleaved (a paper slot, then a field slot, ...) so a change in foreign load hits both alike.
    for pair in zip(*worlds.values()):
        for name, slot in zip(worlds, pair):
            w = out[name]
            for a in collect_slot(slot, seed).attempts:
                w["wall_s"] += a.result.wall_time
                w["sim_s"] += a.result.sim_time
                w["attempts"] += 1
                w["successes"] += int(a.result.success)
                for part, key in (("by_task", slot.task.value), ("by_stage", f"{slot.task.value} {a.result.stage}"),
                                  ("by_family", slot.family)):
                    t = w.setdefault(part, {}).setdefault(key, [0.0, 0.0, 0])
                    t[0] += a.result.wall_time
                    t[1] += a.result.sim_time
                    t[2] += 1
    return out


def matched_ratio(c: dict, bare: float) -> dict:
    """The field/paper ratio per simulated second with the field's attempts weighed by task as the
    paper's are (the same share of delivery and tool-use attempts), and the ratio of the passing
    attempts alone (an attempt that fails early spreads its fixed planning cost over less
    simulated time)."""
    def per_sim(parts: dict, keys) -> float:
        wall = sum(parts[k][0] for k in keys if k in parts)
        sim = sum(parts[k][1] for k in keys if k in parts)
        return wall / sim * bare if sim else float("nan")

    paper, field = c["paper"], c["field"]
    share = {t: v[2] / paper["attempts"] for t, v in paper["by_task"].items()}
    mixed = sum(share[t] * per_sim(field["by_task"], [t]) for t in share)
    paper_mixed = sum(share[t] * per_sim(paper["by_task"], [t]) for t in share)
    done = [k for k in set(paper["by_stage"]) | set(field["by_stage"]) if k.endswith(" done")]
    return {"task_mix_matched": mixed / paper_mixed,
            "passing_attempts": per_sim(field["by_stage"], done) / per_sim(paper["by_stage"], done)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--profile-only", action="store_true", help="skip the full collection")
    parser.add_argument("--profile-yaws", default="0,90,180,270", help="yaws of the in-process breakdown")
    parser.add_argument("--json", type=Path, help="write the figures here")
    parser.add_argument("--world", choices=("paper", "field"), default="paper",
                        help="the world of the full collection; field also compares the worlds (part 3)")
    parser.add_argument("--compare-only", action="store_true", help="only part 3 (the two worlds compared)")
    parser.add_argument("--compare-placements", type=int, default=2,
                        help="placements (field) and yaws (paper) per knife in part 3 (default 2)")
    args, extra = parser.parse_known_args()
    if args.world == "field":
        extra = ["--world", "field", *extra]
    report: dict = {"cpu_count": os.cpu_count(), "python": sys.version.split()[0]}
    import mujoco

    from kbgrasp.robot.yardstick import bare_arm_steps_per_second, describe

    report["mujoco"] = mujoco.__version__
    bare = bare_arm_steps_per_second()
    report["bare_arm_steps_per_s"] = bare
    print(describe(bare) + " (the yardstick: costs below are wall x this rate)")
    if args.world == "field" or args.compare_only:
        n = args.compare_placements
        print(f"\npart 3: 6 Table III knives x {n} placements (field) / {n} yaws (paper) x 2 tasks, in this process ...",
              flush=True)
        c = compare_worlds(args.seed, n)
        report["worlds"] = c
        per_sim = {}
        for name, w in c.items():
            per_sim[name] = w["wall_s"] / w["sim_s"] * bare
            tasks = ", ".join(f"{t} {v[2]} attempts {v[0] / v[1] * bare:,.0f}/sim s" for t, v in sorted(w["by_task"].items()))
            print(f"  {name}: {w['slots']} slots, {w['attempts']} attempts ({w['successes']} passed), "
                  f"{w['sim_s'] / w['attempts']:.2f} s simulated and {w['wall_s'] / w['attempts'] * bare:,.0f} bare-arm "
                  f"steps per attempt; {per_sim[name]:,.0f} bare-arm steps per simulated second ({tasks})")
        ratio = per_sim["field"] / per_sim["paper"]
        report["field_over_paper_per_sim_second"] = ratio
        print(f"  field / paper, per simulated second of attempt: {ratio:.2f} (target <= 1.3: "
              f"{'met' if ratio <= 1.3 else 'NOT met'})")
        for name, w in c.items():
            for part in ("by_stage", "by_family"):
                print(f"  {name} {part.replace('_', ' ')}: " + "; ".join(
                    f"{k} {v[2]} attempts, {v[1] / v[2]:.2f} s simulated each, {v[0] / v[1] * bare:,.0f}/sim s"
                    for k, v in sorted(w[part].items())))
        matched = matched_ratio(c, bare)
        report["field_over_paper_matched"] = matched
        print(f"  field / paper with the field's attempts weighed by task as the paper's: "
              f"{matched['task_mix_matched']:.2f}; passing attempts alone: {matched['passing_attempts']:.2f}")
        if args.compare_only:
            if args.json:
                args.json.write_text(json.dumps(report, indent=2) + "\n")
            return 0
    if not args.profile_only:
        print(f"running the full default collection on {args.workers} workers ...", flush=True)
        r = run_collection(args.workers, args.seed, extra)
        report["collection"] = {k: v for k, v in r.items() if k != "stdout"}
        s = r["summary"]
        print(r["stdout"].rstrip())
        print()
        # The yardstick again right after the run: on a machine whose speed drifts, one
        # reading at the start can sit far from the speed the run had; part 1's costs use
        # the mean of the two (as the demo's summary does), and both readings are printed.
        after = bare_arm_steps_per_second()
        run_bare = (bare + after) / 2
        report["bare_arm_steps_per_s_after_collection"] = after
        print(f"bare arm {bare:,.0f} steps/s before the collection, {after:,.0f} after: part 1 costs at "
              f"their mean, {run_bare:,.0f}")
        print(f"full collection ({r['command']}):")
        print(f"  slots {s['slots']['requested']}, candidates {s['slots']['candidates']}, "
              f"exhausted {s['slots']['exhausted']}")
        print(f"  attempts {r['attempts']}, per-attempt success rate {100 * s['attempts']['success_rate']:.1f} %, "
              f"attempts per slot mean {s['attempts']['per_slot_mean']:.3f} max {s['attempts']['per_slot_max']} "
              f"(histogram {s['attempts']['per_slot_histogram']})")
        print(f"  failures by stage: {s['failures_by_stage']}")
        per_attempt = r["trial_wall_s"] / r["attempts"] * run_bare
        per_attempt_all = r["process_wall_s"] * args.workers / r["attempts"] * run_bare
        report["attempt_bare_steps"] = {"trial": per_attempt, "process_x_workers": per_attempt_all}
        print(f"  an attempt costs {per_attempt:,.0f} bare-arm steps (its trial's wall time), "
              f"{per_attempt_all:,.0f} with the process's share (wall x workers / attempts: spawn, imports, "
              f"scene builds, writes); target <= {TARGET_ATTEMPT_BARE_STEPS:,}: "
              f"{'met' if per_attempt_all <= TARGET_ATTEMPT_BARE_STEPS else 'NOT met'}")
        print(f"  wall time {r['process_wall_s']:.1f} s (process; collect's own loop {r['collect_wall_s']:.1f} s) "
              f"= {r['process_wall_s'] * run_bare:.2e} bare-arm-step equivalents")
        print(f"  trials/s {r['trials_per_s']:.2f}; simulated {r['trial_sim_s']:.0f} s "
              f"({r['trial_sim_s'] / r['process_wall_s']:.1f}x real time)")
        print(f"  mj_step: {r['mj_step_s']:.1f} s = {100 * r['mj_step_of_trial_wall']:.1f} % of the trials' wall time, "
              f"{100 * r['mj_step_of_process_wall_x_workers']:.1f} % of process wall x {args.workers} workers")
        print(f"  CPU time of collect and its workers {r['cpu_s']:.1f} s = "
              f"{100 * r['cpu_of_process_wall_x_workers']:.1f} % of process wall x {args.workers} "
              f"(below 100 %: other processes took cores; 1-min load {r['loadavg_1min_before_after'][0]:.2f} "
              f"before, {r['loadavg_1min_before_after'][1]:.2f} after, {os.cpu_count()} cores)")
        print(f"  trials themselves fill {100 * r['trial_wall_of_process_wall_x_workers']:.1f} % of process wall x "
              f"workers (the rest: spawn + imports, scene builds, DB writes, idle tail)")
        for task, t in sorted(r["per_task"].items()):
            n = t["attempts"]
            print(f"  {task}: {n} attempts, {t['wall_s'] / n * run_bare:,.0f} bare-arm steps ({t['wall_s'] / n:.3f} s) "
                  f"and {t['sim_s'] / n:.2f} s sim per attempt; mj_step {100 * t['mj_step_s'] / t['wall_s']:.1f} %, "
                  f"Python + IK {(t['wall_s'] - t['mj_step_s']) / n * run_bare:,.0f} bare-arm steps per attempt")
    yaws = [float(y) for y in args.profile_yaws.split(",")]
    print(f"\nin-process breakdown (6 knives x yaws {args.profile_yaws} x 2 tasks, one core):", flush=True)
    p = profile_parts(args.seed, yaws)
    report["breakdown"] = p
    for name, sec in sorted(p["parts_s"].items(), key=lambda kv: -kv[1]):
        calls = p["calls"].get(name)
        print(f"  {name:<70s} {sec:7.2f} s  {100 * sec / p['total_s']:5.1f} %"
              + (f"  ({calls} calls)" if calls else ""))
    print(f"  total {p['total_s']:.2f} s for {p['slots']} slots / {p['attempts']} attempts "
          f"({p['total_s'] / p['slots']:.3f} s per slot)")
    y = p["yardstick_per_slot"]
    print(f"  an attempt costs {p['attempt_bare_steps_interleaved']:,.0f} bare-arm steps, each slot costed at the "
          f"yardstick measured just before it (bare arm {y['min']:,.0f} / {y['median']:,.0f} / {y['max']:,.0f} "
          f"steps/s min / median / max over the slots); target <= {TARGET_ATTEMPT_BARE_STEPS:,}: "
          f"{'met' if p['attempt_bare_steps_interleaved'] <= TARGET_ATTEMPT_BARE_STEPS else 'NOT met'}")
    text = cprofile_slot(args.seed)
    report["cprofile"] = text
    print("\ncProfile, train-3 at yaw 50, both tasks (cProfile inflates Python-side costs):")
    print("\n".join(line for line in text.splitlines() if line.strip())[:4000])
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
