#!/usr/bin/env python3
"""Codebooks collected under one timestep, replayed under another: the step's share of a drop.

    MUJOCO_GL=egl .venv/bin/python benchmarks/codebook_step.py --kb 2ms=A.sqlite --kb 4ms=B.sqlite

For every knowledge base (built: ``kbgrasp build``) and every timestep in ``--timesteps``, ours
without updates (eq 13's nearest code) replays the Table IV knives at 36 yaws for ``--tasks``
(default delivery), each trial in a worker; it prints successes per (codebook, timestep), so the
table splits what the step does to the same codes from what a codebook collected under another
step does. Then, per knowledge base, the candidates whose G carries a finger that was never seen
closing freely (measured closing speed below 1 rad/s) with its gauge below zero: a replay asks
such a finger for a strain of 0 (targets are clipped at 0), which it reads at once, so it does not
squeeze (docs/evaluation.md, "The full study on the final physics"); and how many failed trials
selected a code that carries one. Costs nothing but trials: 108 a cell for one task.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from kbgrasp.knife.dims import NOVEL_KNIVES, PRESETS  # noqa: E402
from kbgrasp.knowledge.store import KnowledgeBase  # noqa: E402
from kbgrasp.planner.replay import Query, execute_grasp, select  # noqa: E402
from kbgrasp.sim.grasp import Grasp  # noqa: E402
from kbgrasp.sim.scene import DEFAULT_PHYSICS  # noqa: E402
from kbgrasp.tasks import Task  # noqa: E402

YAWS = tuple(float(y) for y in range(0, 360, 10))
SLOW = 1.0  # [rad/s] a measured closing speed below this: the finger never ran freely


def lazy_fingers(grasp: np.ndarray) -> list[int]:
    """Fingers (0-2) of G measured below SLOW with a gauge below zero."""
    g = Grasp.from_vector(grasp)
    return [i for i in range(3) if g.finger_speed[i] < SLOW and g.strain_target[i] < 0.0]


@functools.lru_cache(maxsize=None)
def _codebook(path: str):
    """The built codebook of ``path``, read once per worker."""
    return KnowledgeBase.open(path, readonly=True).load_built_codebook("som")[0]


def _trial(job: tuple) -> tuple:
    path, timestep, name, yaw, task = job
    codebook = _codebook(path)
    query = Query(PRESETS[name], yaw, Task(task))
    code = select(codebook, query)
    grasp = codebook.grasps[code].copy()
    trial = execute_grasp(query, grasp, code, replace(DEFAULT_PHYSICS, timestep=timestep))
    return bool(trial.result.success), bool(lazy_fingers(grasp))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kb", action="append", required=True, metavar="LABEL=PATH",
                        help="a built knowledge base and its label (repeat)")
    parser.add_argument("--timesteps", default="0.002,0.004", help="replay timesteps [s]")
    parser.add_argument("--tasks", default="delivery", help="comma-separated tasks")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    kbs = dict(item.split("=", 1) for item in args.kb)
    steps = [float(s) for s in args.timesteps.split(",")]
    tasks = [Task(t).value for t in args.tasks.split(",")]
    cells = [(label, step) for label in kbs for step in steps]
    jobs = [(kbs[label], step, name, yaw, task) for label, step in cells
            for name in NOVEL_KNIVES for yaw in YAWS for task in tasks]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(_trial, jobs, chunksize=4))
    per_cell = len(NOVEL_KNIVES) * len(YAWS) * len(tasks)
    print(f"ours, no updates, {', '.join(NOVEL_KNIVES)} x {len(YAWS)} yaws x {', '.join(tasks)}:")
    print(f"  {'codebook':<12}" + "".join(f"  replayed at {1000 * s:g} ms" for s in steps))
    for k, label in enumerate(kbs):
        row = results[k * len(steps) * per_cell:(k + 1) * len(steps) * per_cell]
        wins = [sum(ok for ok, _ in row[j * per_cell:(j + 1) * per_cell]) for j in range(len(steps))]
        failed = Counter(lazy for ok, lazy in row if not ok)
        print(f"  {label:<12}" + "".join(f"  {w:>7}/{per_cell:<10}" for w in wins)
              + f"  failures on a code with a lazy finger: {failed[True]} of {failed[True] + failed[False]}")
    for label, path in kbs.items():
        table = KnowledgeBase.open(path, readonly=True).candidates()
        for task in tasks:
            rows = table.psi[table.task == task, -16:]
            lazy = sum(bool(lazy_fingers(g)) for g in rows)
            print(f"  {label}: {lazy} of {len(rows)} {task} candidates carry a finger measured below "
                  f"{SLOW:g} rad/s with its gauge below zero")
    return 0


if __name__ == "__main__":
    sys.exit(main())
