"""``kbgrasp smoke``: build the knife scene and run the scripted smoke grasps."""

from __future__ import annotations

import argparse
import math

from kbgrasp.cli.options import add_json, add_knife, add_tasks, add_yaws, knives_or_default
from kbgrasp.files import check_output, write_json
from kbgrasp.knife.dims import knife_label

DEFAULT_KNIVES = ("train-1", "train-3", "train-6")
DEFAULT_YAWS = (0.0, 90.0, 180.0, 270.0)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "smoke",
        help="scripted grasps: does the simulated hand hold a knife?",
        description=(
            "Build the knife-in-foam scene for each knife and yaw and run one scripted grasp per "
            "task: a top pinch of the blade (delivery) and a side wrap of the handle (tool use). "
            "The hand lifts the knife 15 cm out of the foam and holds it 3 s; a grasp passes when "
            "the knife moved < 5 mm and < 5 deg in the hand. Exit status 1 if any grasp fails."
        ),
    )
    add_knife(parser, default=",".join(DEFAULT_KNIVES))
    add_yaws(parser, default_help=",".join(f"{y:g}" for y in DEFAULT_YAWS))
    add_tasks(parser)
    parser.add_argument("--noslip", type=int, default=None, metavar="N",
                        help="MuJoCo noslip_iterations in every stage (default: the scene's per-stage "
                             "settings, models/README.md; 0 turns NoSlip off)")
    add_json(parser)
    parser.set_defaults(func=run)


def _row(trial) -> dict:
    r = trial.result
    hold = r.metrics.get("hold", r.metrics.get("lift", {}))
    return {
        "knife": list(trial.knife.as_cm), "name": knife_label(trial.knife), "yaw_deg": trial.yaw_deg,
        "task": trial.task.value, "success": r.success, "stage": r.stage, "reason": r.reason,
        "drop_mm": 1000 * hold.get("slip", math.nan), "rotation_deg": math.degrees(hold.get("rotation", math.nan)),
        "sim_time": r.sim_time, "wall_time": r.wall_time,
    }


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from kbgrasp.sim.scene import DEFAULT_PHYSICS, Physics
    from kbgrasp.sim.smoke import run_smoke

    if args.noslip is not None and args.noslip < 0:
        raise ValueError(f"--noslip must be >= 0, got {args.noslip}")
    check_output(args.json, "--json")  # before the grasps, not after them
    physics = DEFAULT_PHYSICS if args.noslip is None else Physics(
        noslip_iterations=args.noslip, noslip_wrap=args.noslip, noslip_unheld=args.noslip)
    knives = knives_or_default(args.knife, DEFAULT_KNIVES)
    yaws = args.yaws or list(DEFAULT_YAWS)
    total = len(knives) * len(yaws) * len(args.tasks)
    rows = []
    print(f"{'knife':<14} {'yaw':>6} {'task':<9} {'result':<6} {'drop mm':>8} {'rot deg':>8}  note")
    trials = run_smoke(knives, yaws, args.tasks, physics)
    for trial in tqdm(trials, total=total, desc="smoke grasps", unit="grasp", leave=False,
                      disable=None):
        row = _row(trial)
        rows.append(row)
        note = "" if row["success"] else f"{row['stage']}: {row['reason']}"
        tqdm.write(f"{row['name']:<14} {row['yaw_deg']:>6g} {row['task']:<9} {'pass' if row['success'] else 'FAIL':<6} "
                   f"{row['drop_mm']:>8.2f} {row['rotation_deg']:>8.2f}  {note}")
    passed = sum(r["success"] for r in rows)
    noslip = "per stage" if args.noslip is None else args.noslip
    print(f"{passed}/{len(rows)} smoke grasps held the knife (NoSlip iterations: {noslip})")
    if args.json:
        write_json(args.json, {"trials": rows, "summary": {"trials": len(rows), "passed": passed}}, "--json")
    return 0 if passed == len(rows) else 1
