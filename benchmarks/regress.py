"""Regression fixture: a small seeded job whose results must not change by accident.

Runs, through the installed ``kbgrasp`` command (so it checks what a user runs and does
not depend on the library's module paths):

1. ``collect``: 2 training knives x 6 yaws x 2 tasks (24 slots, seed 0);
2. ``build``: the four-layer codebook;
3. ``replay``: novel-2 at 3 yaws x 2 tasks, with updates;
4. ``evaluate``: a small evaluation of novel-1 (every method, sweep, robustness, curve).

It then compares grasps, outcomes, codes and selections with the committed fixture
``benchmarks/fixtures/regress.json`` -- never wall or step times, versions, dates or
paths. Floats are compared exactly: on one machine and one MuJoCo build the job is
deterministic to the bit.

    python benchmarks/regress.py              # compare; exit 1 and list differences on a change
    python benchmarks/regress.py --update     # regenerate the fixture (say why in the commit)

Any change that alters results on purpose regenerates the fixture in the same commit.
About 1 minute on 2 cores.
"""
from __future__ import annotations

import argparse
import io
import json
import math
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
FIXTURE = HERE / "fixtures" / "regress.json"

COLLECT = ["--knife", "train-1", "--knife", "train-4", "--yaws", "0,50,100,170,260,330", "--seed", "0"]
REPLAY = ["--knife", "novel-2", "--yaws", "45,160,280"]
EVALUATE = ["--knife", "novel-1", "--yaws", "30,250", "--seed", "0", "--sweep-knives", "1",
            "--sweep-yaws", "1", "--robust-stride", "2", "--frictions", "0.8",
            "--curve-block", "2", "--curve-orders", "1"]

# Keys that depend on the machine, the clock, the file system or the package versions.
VOLATILE = {"wall_time", "step_time", "wall_s", "trial_wall_sum_s", "timing", "created", "run",
            "database", "path", "knowledge_base", "kbgrasp_version", "mujoco_version",
            "python_version", "machine", "trial_time", "workers"}


def _strip(obj):
    """``obj`` without volatile keys, recursively."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _kbgrasp(*args: str, cwd: Path) -> None:
    cmd = [sys.executable, "-m", "kbgrasp", *args]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    if proc.returncode not in (0,):
        sys.stderr.write(proc.stdout[-2000:] + proc.stderr[-4000:])
        raise SystemExit(f"regress: `kbgrasp {' '.join(args)}` exited {proc.returncode}")


def _codebook(db: Path, which: str) -> dict:
    """The stored codebook ``som`` (``which``: 'first' as built, 'last' after updates) as lists."""
    order = "ASC" if which == "first" else "DESC"
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        schema, data, params = con.execute(
            f"SELECT schema, data, parameters FROM codebooks WHERE name = 'som' ORDER BY id {order} LIMIT 1"
        ).fetchone()
    arrays = np.load(io.BytesIO(data), allow_pickle=False)
    out = {"schema": schema, "parameters": _strip(json.loads(params))}
    for name in sorted(arrays.files):
        a = arrays[name]
        out[name] = {"shape": list(a.shape), "dtype": str(a.dtype), "values": a.ravel().tolist()}
    return out


def _attempts(db: Path) -> list:
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        rows = con.execute(
            "SELECT slot_key, attempt, grasp, measured_grasp, success, stage, reason "
            "FROM attempts ORDER BY slot_key, attempt").fetchall()
    return [{"slot": r[0], "attempt": r[1], "grasp": json.loads(r[2]),
             "measured_grasp": json.loads(r[3]) if r[3] else None,
             "success": bool(r[4]), "stage": r[5], "reason": r[6]} for r in rows]


def run_job(work: Path) -> dict:
    """Run the seeded job in ``work`` and return its comparable results."""
    db = work / "kb.sqlite"
    t0 = time.perf_counter()
    _kbgrasp("collect", *COLLECT, "--db", str(db), "--workers", "2", "--quiet", cwd=work)
    _kbgrasp("export", "--db", str(db), "--out", str(work / "candidates.csv"), cwd=work)
    _kbgrasp("build", "--db", str(db), cwd=work)
    built = _codebook(db, "first")
    _kbgrasp("replay", "--db", str(db), *REPLAY, "--workers", "2", "--json", str(work / "replay.json"), cwd=work)
    _kbgrasp("evaluate", "--db", str(db), *EVALUATE, "--workers", "2", "--out", str(work / "evaluation"), cwd=work)
    result = {
        "candidates": (work / "candidates.csv").read_text().splitlines(),
        "attempts": _attempts(db),
        "codebook_built": built,
        "replay": _strip(json.loads((work / "replay.json").read_text())),
        "codebook_after_replay": _codebook(db, "last"),
        "evaluation": _strip(json.loads((work / "evaluation" / "evaluation.json").read_text())),
    }
    result["_seconds"] = round(time.perf_counter() - t0, 1)
    return result


def diff(a, b, path="", out=None, limit=20):
    """Paths where ``a`` and ``b`` differ (exact, floats included)."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'fixture' if k in a else 'this run'}")
            else:
                diff(a[k], b[k], f"{path}/{k}", out, limit)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} in the fixture, {len(b)} now")
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", out, limit)
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        pass
    elif a != b:
        out.append(f"{path}: {a!r} in the fixture, {b!r} now")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--update", action="store_true", help="regenerate the committed fixture")
    ap.add_argument("--keep", type=Path, help="run in this directory and keep its files")
    args = ap.parse_args(argv)
    if args.keep:
        args.keep.mkdir(parents=True, exist_ok=True)
        result = run_job(args.keep)
    else:
        with tempfile.TemporaryDirectory(prefix="kbgrasp-regress-") as tmp:
            result = run_job(Path(tmp))
    seconds = result.pop("_seconds")
    if args.update:
        FIXTURE.parent.mkdir(parents=True, exist_ok=True)
        FIXTURE.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
        print(f"regress: wrote {FIXTURE.relative_to(HERE.parent)} ({seconds} s)")
        return 0
    if not FIXTURE.exists():
        print(f"regress: no fixture at {FIXTURE}; run with --update", file=sys.stderr)
        return 2
    expected = json.loads(FIXTURE.read_text())
    result = json.loads(json.dumps(result))  # the same float/list normalisation as the fixture
    differences = diff(expected, result)
    if differences:
        print(f"regress: FAILED, results differ from the fixture ({seconds} s):")
        for d in differences:
            print("  " + d)
        return 1
    n = len(result["attempts"])
    print(f"regress: ok, {n} attempts, {len(result['candidates']) - 1} candidates, codes, replay and "
          f"evaluation identical to the fixture ({seconds} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
