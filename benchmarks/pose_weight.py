"""The position's weight in psi^O (``kbgrasp build --pose position``), chosen on a validation
split of the field world's training placements (kbgrasp.evaluation.pose_weight): every 4th
training placement of each Table III knife held out, our codebook built on the rest with each
weight, the held-out placements' grasps executed. Never the Table IV knives.

    kbgrasp collect --world field --placements 12 --db /tmp/kb_field.sqlite
    python benchmarks/pose_weight.py --db /tmp/kb_field.sqlite --placements 12 --workers 2
"""

from __future__ import annotations

import argparse
import json
import time

from kbgrasp.evaluation.pose_weight import WEIGHTS, validate_weights
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.robot import yardstick
from kbgrasp.workers import spawn_executor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--db", required=True, help="a field world's knowledge base (kbgrasp collect --world field)")
    parser.add_argument("--seed", type=int, default=0, help="the seed it was collected with")
    parser.add_argument("--placements", type=int, required=True, help="the placements per knife it was collected with")
    parser.add_argument("--folds", type=int, default=4)
    parser.add_argument("--fold", type=int, default=0, help="which fold is held out (0 .. folds-1)")
    parser.add_argument("--weights", default=",".join(f"{w:g}" for w in WEIGHTS))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--json")
    args = parser.parse_args()
    bare = yardstick.bare_arm_steps_per_second()
    weights = [float(w) for w in args.weights.split(",")]
    start = time.perf_counter()
    executor = spawn_executor(args.workers) if args.workers > 1 else None
    try:
        with KnowledgeBase.open(args.db, readonly=True) as kb:
            result = validate_weights(kb.candidates(), args.seed, args.placements, weights, args.folds,
                                      args.fold, executor=executor)
    finally:
        if executor is not None:
            executor.shutdown()
    wall = time.perf_counter() - start
    print(f"{result['held_out_placements']} held-out training placements x 2 tasks = {result['queries']} queries; "
          f"codebooks on the other {result['kept_candidates']} candidates; {result['executed']} distinct trials run")
    print("| weight [1/m] | success [95 % Wilson] | failures by stage |")
    print("|---:|---|---|")
    for w, r in result["weights"].items():
        print(f"| {w:g} | {r['successes']}/{r['trials']} = {100 * r['rate']:.1f} % [{100 * r['low']:.1f}, "
              f"{100 * r['high']:.1f}] | {r['failures_by_stage'] or '-'} |")
    print(f"best: {result['best']:g} per metre; wall {wall:.0f} s x bare arm {bare:.0f} steps/s = "
          f"{wall * bare:.3g} bare-arm steps ({args.workers} worker(s))")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**result, "wall_s": wall, "bare_steps_per_s": bare}, f, indent=1, default=str)


if __name__ == "__main__":
    main()
