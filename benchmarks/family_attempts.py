"""First attempts by family in the field world: for the seeded training placements (6 per
Table III knife by default), each slot's first attempt (the jittered template) with the
placement's family knife, both tasks, and tool use again with the paper shape at the very same
placement (docs/world.md, "Knife families").

``--cleaver-parts`` asks why the cleavers' tool use fails: the cleaver slots' first tool-use
attempts again, each with one part of the drawn shape changed and the rest as drawn (the same
placement, the same jittered grasp), and with the stage, simulated time and stroke figures of
every attempt (docs/world.md, "Why the cleavers fail tool use"):

* ``drawn``: the shape as drawn;
* ``handle``: the handle of a chef's knife (26 mm tall, its top at the spine: no drop);
* ``edge``: the blade's outline of a chef's knife (30 % of the edge straight, a point at the spine);
* ``light``: the blade 2 mm thick (the paper knife's; the mass falls by about a third).

    python benchmarks/family_attempts.py              # seed 0, 6 placements per knife (about 2.5 min, loaded)
    python benchmarks/family_attempts.py --cleaver-parts drawn,handle,edge,light
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from dataclasses import replace

from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES
from kbgrasp.knowledge.collection import Slot, collect_slot
from kbgrasp.tasks import Task
from kbgrasp.world import training_placements

PARTS = {
    "drawn": {},
    "handle": {"handle_height_m": 0.026, "handle_drop": 0.0},
    "edge": {"straight_fraction": 0.3, "tip_height": 0.9, "front": 0.0},
    "light": {"blade_thickness_m": 0.002},
}


def first_attempts(seed: int, placements: int) -> None:
    rows: dict[tuple[str, str], list] = defaultdict(lambda: [0, 0, Counter()])
    for placement in training_placements(seed, [PRESETS[k] for k in TRAINING_KNIVES], placements):
        paper = replace(placement, family="paper", shape_seed=0)
        runs = [(f"family {placement.family}", placement, task) for task in Task]
        runs.append((f"paper shape at the {placement.family} placements", paper, Task.TOOL_USE))
        for label, place, task in runs:
            outcome = collect_slot(Slot.of(place, task), seed, max_attempts=1)
            row = rows[(label, task.value)]
            row[0] += outcome.success
            row[1] += 1
            if not outcome.success:
                row[2][outcome.attempts[0].result.stage] += 1
    for (label, task), (ok, n, stages) in sorted(rows.items()):
        print(f"{label:40s} {task:9s} first attempt {ok}/{n}  failed at {dict(stages)}")


def cleaver_parts(seed: int, placements: int, parts: list[str]) -> None:
    """The cleaver slots' first tool-use attempts with one part of the drawn shape changed."""
    import kbgrasp.knife.families as families
    from kbgrasp.knife import geometry
    from kbgrasp.knife.geometry import build_knife

    drawn_shape = families.family_shape
    cleavers = [p for p in training_placements(seed, [PRESETS[k] for k in TRAINING_KNIVES], placements)
                if p.family == "cleaver"]
    try:
        for part in parts:
            changes = PARTS[part]
            families.family_shape = (lambda f, d, s, c=changes: replace(drawn_shape(f, d, s), **c)
                                     if f == "cleaver" else drawn_shape(f, d, s))
            geometry._build_knife.cache_clear()  # knives are built once per process: again with this part
            ok, stages, lines = 0, Counter(), []
            for p in cleavers:
                g = build_knife(p.knife, p.family, p.shape_seed)
                a = collect_slot(Slot.of(p, Task.TOOL_USE), seed, max_attempts=1).attempts[0]
                r = a.result
                ok += r.success
                stages[r.stage] += 1
                stroke = r.metrics.get("stroke", {})
                lines.append(f"    {p.knife.as_cm} yaw {p.yaw_deg:5.1f}: {r.stage:8s} sim {r.sim_time:.2f} s, wall/sim "
                             f"{r.wall_time / r.sim_time:.3f}; mass {1000 * g.mass:.0f} g, handle "
                             f"{1000 * g.handle_height:.0f} mm tall, centre {1000 * sum(g.handle_z) / 2:+.1f} mm, "
                             f"straight edge to x = {1000 * g.straight_edge_x[1]:.0f} mm"
                             + (f"; stroke descent {1000 * stroke['descent']:.0f} mm, min force "
                                f"{stroke['min_force']:.1f} N, >= 5 N {100 * stroke['force_fraction']:.1f} %"
                                if stroke else "") + (f" ({r.reason})" if r.reason else ""))
            print(f"cleaver tool use, {part:6s}: first attempt {ok}/{len(cleavers)}  stages {dict(stages)}")
            print("\n".join(lines))
    finally:
        families.family_shape = drawn_shape
        geometry._build_knife.cache_clear()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--placements", type=int, default=6, help="per Table III knife")
    parser.add_argument("--cleaver-parts", help=f"comma-separated, of {', '.join(PARTS)}")
    args = parser.parse_args()
    if args.cleaver_parts:
        parts = [p.strip() for p in args.cleaver_parts.split(",") if p.strip()]
        unknown = [p for p in parts if p not in PARTS]
        if unknown:
            parser.error(f"unknown part {unknown[0]!r} (the parts are {', '.join(PARTS)})")
        cleaver_parts(args.seed, args.placements, parts)
    else:
        first_attempts(args.seed, args.placements)


if __name__ == "__main__":
    main()
