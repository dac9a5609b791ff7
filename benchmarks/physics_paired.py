"""Paired comparison of two physics settings on the same slots: does a cheaper setting
keep the grasp evidence?

    MUJOCO_GL=egl .venv/bin/python benchmarks/physics_paired.py                 # reference vs defaults
    .venv/bin/python benchmarks/physics_paired.py --b '{"noslip_wrap": 0}'     # any Physics fields (JSON)
    .venv/bin/python benchmarks/physics_paired.py --quick                       # 1/6 of the slots
    .venv/bin/python benchmarks/physics_paired.py --against OLD.json            # A = an earlier commit's rows

``--against FILE`` takes setting A's rows from a ``--json`` file written on an earlier commit
(its setting B's rows): the paired comparison of a change to the code rather than to the
``Physics`` fields (issue 10's timestep, control period, IK and sensor changes were checked so).

Runs, under setting A (default: the reference, NoSlip 3 in every stage) and setting B
(default: the scene's defaults, ``kbgrasp.sim.scene.DEFAULT_PHYSICS``):

- the smoke grasps of ``models/README.md``: 6 training knives x 36 yaws x 2 tasks (432),
  top pinch and side wrap, lift 15 cm, hold 3 s (pass: < 5 mm, < 5 deg in the hand);
- the task tests: the seeded first attempts of ``kbgrasp collect`` on 4 knives x 12 yaws x
  2 tasks (96 slots), the delivery and tool-use protocols in full.

It prints per setting the passes, the worst drop and rotation, and the cost per grasp in
bare-arm-step equivalents (wall x the bare arm's steps/s measured in this run), then the
slots whose outcome flipped between A and B, by knife and yaw band, so a systematic flip
shows. A change of the physics defaults quotes this output in its commit.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from yardstick import bare_arm_steps_per_second, describe  # noqa: E402

KNIVES = ("train-1", "train-2", "train-3", "train-4", "train-5", "train-6")
TASK_KNIVES = ("train-1", "train-3", "train-4", "train-6")
REFERENCE = {"timestep": 0.002, "noslip_iterations": 3, "noslip_wrap": 3, "noslip_unheld": 3}  # before issue 10


def _smoke_job(job: tuple[str, float, dict]) -> list[dict]:
    from kbgrasp.knife.dims import PRESETS
    from kbgrasp.sim.scene import Physics
    from kbgrasp.sim.smoke import run_smoke
    from kbgrasp.tasks import Task

    knife, yaw, physics = job
    rows = []
    start = time.perf_counter()
    for trial in run_smoke([PRESETS[knife]], [yaw], list(Task), Physics(**physics)):
        r = trial.result
        hold = r.metrics.get("hold", r.metrics.get("lift", {}))
        rows.append({"kind": "smoke", "knife": knife, "yaw": yaw, "task": trial.task.value, "success": r.success,
                     "stage": r.stage, "drop_mm": 1000 * hold.get("slip", math.nan),
                     "rotation_deg": math.degrees(hold.get("rotation", math.nan)), "wall": r.wall_time,
                     "sim": r.sim_time})
    rows[0]["wall_with_build"] = time.perf_counter() - start
    return rows


def _task_job(job: tuple[str, float, str, dict]) -> list[dict]:
    from kbgrasp.knife.dims import PRESETS
    from kbgrasp.knowledge.collection import Slot, collect_slot
    from kbgrasp.sim.scene import Physics
    from kbgrasp.tasks import Task

    knife, yaw, task, physics = job
    outcome = collect_slot(Slot(PRESETS[knife], yaw, Task(task)), 0, max_attempts=1, physics=Physics(**physics))
    r = outcome.attempts[0].result
    slip = r.metrics.get("slip", {})
    return [{"kind": "task", "knife": knife, "yaw": yaw, "task": task, "success": r.success, "stage": r.stage,
             "drop_mm": 1000 * slip.get("max_slip", math.nan),
             "rotation_deg": math.degrees(slip.get("max_rotation", math.nan)), "wall": r.wall_time, "sim": r.sim_time}]


def run(physics: dict, workers: int, quick: bool) -> tuple[list[dict], float]:
    yaws = [10.0 * i for i in range(36)][:: 6 if quick else 1]
    task_yaws = [30.0 * i for i in range(12)][:: 6 if quick else 1]
    smoke = [(k, y, physics) for k in KNIVES for y in yaws]
    tasks = [(k, y, t, physics) for k in TASK_KNIVES for y in task_yaws for t in ("delivery", "tool-use")]
    start = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        rows = [r for rs in pool.map(_smoke_job, smoke) for r in rs]
        rows += [r for rs in pool.map(_task_job, tasks) for r in rs]
    return rows, time.perf_counter() - start


def summary(rows: list[dict], bare: float) -> list[str]:
    lines = []
    for kind in ("smoke", "task"):
        for task in ("delivery", "tool-use"):
            sel = [r for r in rows if r["kind"] == kind and r["task"] == task]
            ok = [r for r in sel if r["success"]]
            drops = [r["drop_mm"] for r in sel if not math.isnan(r["drop_mm"])]
            rots = [r["rotation_deg"] for r in sel if not math.isnan(r["rotation_deg"])]
            wall = sum(r["wall"] for r in sel) / len(sel)
            lines.append(f"  {kind:<5} {task:<9} passed {len(ok):3d}/{len(sel):<3d} worst drop {max(drops):6.2f} mm "
                         f"rotation {max(rots):6.2f} deg  median rotation {sorted(rots)[len(rots) // 2]:5.2f} deg  "
                         f"{wall * bare:8.0f} bare-arm steps per grasp ({wall:.2f} s)")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--a", default=json.dumps(REFERENCE), help="setting A as Physics fields in JSON (the reference)")
    ap.add_argument("--b", default="{}", help="setting B as Physics fields in JSON (default: the scene's defaults)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--quick", action="store_true", help="every 6th yaw only")
    ap.add_argument("--json", type=Path, help="write every row here")
    ap.add_argument("--against", type=Path, metavar="FILE",
                    help="setting A = the B rows of FILE (a --json file written on an earlier commit); A is not run")
    ap.add_argument("--rows", type=Path, metavar="FILE",
                    help="with --against: setting B = the B rows of FILE too (compare two saved runs, run nothing)")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from kbgrasp.sim.scene import Physics

    settings = {"A": json.loads(args.a), "B": json.loads(args.b)}
    against = json.loads(args.against.read_text()) if args.against else None
    if against is not None:
        settings["A"] = {"rows of": str(args.against), "commit": against.get("commit", "?")}
        print(f"setting A: the B rows of {args.against} (commit {against.get('commit', '?')})")
        print(f"setting B: {Physics(**settings['B'])}")
    else:
        for name, fields in settings.items():
            print(f"setting {name}: {Physics(**fields)}")
    bare = bare_arm_steps_per_second()
    print(describe(bare))
    results = {}
    for name, fields in settings.items():
        saved = against if name == "A" else (json.loads(args.rows.read_text()) if args.rows else None)
        if against is not None and saved is not None:
            results[name] = saved["B"]
            print(f"setting {name}: {len(saved['B'])} grasps from a saved run (commit {saved.get('commit', '?')})")
            print("\n".join(summary(saved["B"], bare)) + "\n  (wall times: that run's machine and load)")
            continue
        rows, wall = run(fields, args.workers, args.quick)
        results[name] = rows
        print(f"setting {name}: {len(rows)} grasps in {wall:.0f} s on {args.workers} workers")
        print("\n".join(summary(rows, bare)))
    bare_after = bare_arm_steps_per_second()
    print(describe(bare_after) + " (after)")
    key = lambda r: (r["kind"], r["knife"], r["yaw"], r["task"])  # noqa: E731
    b_by_key = {key(r): r for r in results["B"]}
    paired = [a for a in results["A"] if key(a) in b_by_key]  # all of them unless A came from a fuller run
    flips = [(a, b_by_key[key(a)]) for a in paired if a["success"] != b_by_key[key(a)]["success"]]
    n = len(paired)
    print(f"flipped outcomes: {len(flips)}/{n} ({100 * len(flips) / n:.1f} %)")
    for a, b in flips:
        print(f"  {a['kind']:<5} {a['knife']} yaw {a['yaw']:5.0f} {a['task']:<9} A {'pass' if a['success'] else a['stage']:<8} "
              f"B {'pass' if b['success'] else b['stage']:<8} rotation A {a['rotation_deg']:.2f} B {b['rotation_deg']:.2f} deg")
    by_knife = Counter(a["knife"] for a, _ in flips)
    by_band = Counter(int(a["yaw"] // 90) * 90 for a, _ in flips)
    print(f"flips by knife: {dict(by_knife)}; by yaw band (deg): {dict(by_band)}")
    cost = {name: sum(r["wall"] for r in rows if key(r) in b_by_key) for name, rows in results.items()}
    print(f"cost B / A: {cost['B'] / cost['A']:.2f} (sum of grasp wall times"
          + (", A's from its own run: compare in bare-arm steps above)" if against is not None else ")"))
    if args.json:
        args.json.write_text(json.dumps({"settings": settings, "bare_steps_per_s": [bare, bare_after], **results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
