"""Trace the cleavers' strokes (docs/world.md, "Why the cleavers fail tool use"): the first tool-use
attempt at the first N seed-0 training placements of train-1 and train-2, with the drawn cleaver
and with the paper shape at the same placement; per physics step of the stroke the board's force
and the knife geoms touching it; at the stroke's start the knife's pitch (nose down > 0). Prints
per attempt: the samples at 0 N, the lengths of their runs, the least mean over a control
period (5 steps of 4 ms = 20 ms) and the contacts' range. A diagnostic: it wraps the
simulator's private methods (kbgrasp/sim is not changed).

    python benchmarks/stroke_trace.py 3
"""
import json, sys
import numpy as np
import kbgrasp.sim.execution as ex
import kbgrasp.sim.protocols as pr
from kbgrasp.knife.dims import PRESETS
from kbgrasp.knowledge.collection import Slot, collect_slot
from kbgrasp.tasks import Task
from kbgrasp.world import training_placements

trace = {}
orig_run_sampled = ex.Simulation.run_sampled
def run_sampled(self, duration, sample):
    if self.stage != "stroke":
        return orig_run_sampled(self, duration, sample)
    def s():
        v = sample()
        found = self._contacts_with(self._board_mask)
        names = sorted({self.model.geom(int(g)).name for i in found for g in self.data.contact.geom[i]
                        if self._knife_geom_mask[g]})
        trace.setdefault("samples", []).append((v, len(found), names))
        return v
    return orig_run_sampled(self, duration, s)
ex.Simulation.run_sampled = run_sampled
orig_stroke = pr._stroke
def stroke(sim, monitor, max_descent=pr.BOARD_DROP + 0.03):
    pos, mat = sim.knife_pose()
    x_axis = mat[:, 0]
    trace["pitch_deg_nose_down"] = float(np.degrees(np.arcsin(-x_axis[2])))
    pp, pm = sim.knife_in_palm()
    ref = sim.reference
    trace["drop_in_hand_mm"] = float(1000 * np.linalg.norm(pp - ref[0]))  # the knife's shift in the hand so far
    return orig_stroke(sim, monitor, max_descent)
pr._stroke = stroke
n = int(sys.argv[1]) if len(sys.argv) > 1 else 3
for place in training_placements(0, [PRESETS["train-1"], PRESETS["train-2"]], n):
    for fam in ("drawn", "paper"):
        from dataclasses import replace
        p = place if fam == "drawn" else replace(place, family="paper", shape_seed=0)
        trace.clear()
        r = collect_slot(Slot.of(p, Task.TOOL_USE), 0, max_attempts=1).attempts[0].result
        smp = trace.get("samples", [])
        f = np.array([s[0] for s in smp]) if smp else np.zeros(0)
        zeros = np.flatnonzero(f <= 0)
        runs = []
        if zeros.size:
            start = zeros[0]; prev = zeros[0]
            for z in zeros[1:]:
                if z != prev + 1:
                    runs.append(int(prev - start + 1)); start = z
                prev = z
            runs.append(int(prev - start + 1))
        win = f[: len(f) // 5 * 5].reshape(-1, 5).mean(1) if len(f) >= 5 else f
        geoms = sorted({g for s in smp for g in s[2]})
        ncon = [s[1] for s in smp]
        print(json.dumps({"shape": fam, "knife": p.knife.as_cm, "yaw": p.yaw_deg, "stage": r.stage, "reason": r.reason[:60],
                          "pitch_nose_down_deg": round(trace.get("pitch_deg_nose_down", float("nan")), 2),
                          "shift_in_hand_mm": round(trace.get("drop_in_hand_mm", float("nan")), 2),
                          "samples": len(f), "zero_samples": int(zeros.size), "zero_runs": runs[:10],
                          "min_control_period_mean": round(float(win.min()), 2) if len(win) else None,
                          "contacts_min_max": [min(ncon), max(ncon)] if ncon else None, "geoms": geoms}), flush=True)
