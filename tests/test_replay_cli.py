"""``kbgrasp replay`` on a tiny knowledge base (1 knife x 4 yaws x 2 tasks): bad input is one
line, exit status 2, and leaves the knowledge base as it was; two replay processes updating
the same knowledge base at once lose no update."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from kbgrasp import psi as layout
from kbgrasp.cli import main
from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.tasks import Task

ROOT = Path(__file__).resolve().parent.parent
COLLECT = ["--knife", "train-3", "--yaws", "0,90,180,270", "--max-attempts", "3", "--workers", "1", "--quiet"]
N_CANDIDATES = 8


def _run(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _state(directory: Path) -> dict[str, str]:
    """Every file in ``directory`` and the hash of its bytes."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def kbs(tmp_path_factory):
    """(collected, no codebook yet) and (collected and built) knowledge bases, each alone in its directory."""
    root = tmp_path_factory.mktemp("replay")
    (root / "raw").mkdir()
    (root / "built").mkdir()
    raw = root / "raw" / "kb.sqlite"
    assert _run(["collect", "--db", str(raw), *COLLECT]) == 0
    built = root / "built" / "kb.sqlite"
    shutil.copy(raw, built)
    assert _run(["build", "--db", str(built)]) == 0
    with KnowledgeBase.open(built) as kb:  # read-write: its close leaves no -wal / -shm behind
        assert kb.count("candidates") == N_CANDIDATES
    return raw, built


def _bad(argv, directory, capsys, expect):
    capsys.readouterr()
    before = _state(directory)
    assert _run(argv) == 2
    _out, err = capsys.readouterr()
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert expect in err, err
    assert _state(directory) == before  # nothing created, nothing changed
    return err


def test_no_knowledge_base(tmp_path, capsys):
    _bad(["replay", "--db", str(tmp_path / "missing.sqlite")], tmp_path, capsys, "no knowledge base at")


def test_empty_knowledge_base(tmp_path, capsys):
    db = tmp_path / "kb.sqlite"
    KnowledgeBase.open(db, create=True).close()
    _bad(["replay", "--db", str(db), "--workers", "1"], tmp_path, capsys,
         "holds no grasp candidates; run kbgrasp collect first")


def test_no_codebook_yet(kbs, capsys):
    raw, _ = kbs
    _bad(["replay", "--db", str(raw), "--workers", "1"], raw.parent, capsys, "run kbgrasp build first")


@pytest.mark.parametrize("option, expect", [
    (["--knife", "5,10,20"], "knife width 10 cm is larger than its length 5 cm"),
    (["--knife", "29,x,2"], "not three numbers"),
    (["--knife", "novel-9"], "neither a preset"),
    (["--tasks", "cut"], "unknown task 'cut'"),
    (["--yaws", "0,abc"], "yaw 'abc' is not a number"),
    (["--yaws", "nan"], "must be a finite number"),
    (["--workers", "0"], "workers must be >= 1"),
    (["--codebook", "other"], "holds no codebook named 'other'"),
])
def test_bad_options_change_nothing(kbs, capsys, option, expect):
    _, built = kbs
    _bad(["replay", "--db", str(built), "--workers", "1", *option], built.parent, capsys, expect)


def test_unwritable_json_refused_before_work(kbs, tmp_path, capsys):
    _, built = kbs
    _bad(["replay", "--db", str(built), "--workers", "1", "--json", str(tmp_path / "no" / "such" / "r.json")],
         built.parent, capsys, "does not exist")


def _spawn(args):
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "kbgrasp", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _tdo(task: str, dims, yaw_deg: float) -> tuple:
    """A candidate's (T, D, O), rounded, as the multiset key of a stored row."""
    row = np.concatenate([layout.task_code(Task(task)), dims, layout.yaw_quat(yaw_deg)])
    return tuple(np.round(row, 6))


def test_two_concurrent_replays_lose_no_update(kbs, tmp_path):
    _, built = kbs
    db = tmp_path / "kb.sqlite"
    shutil.copy(built, db)
    with KnowledgeBase.open(db, readonly=True) as kb:
        before, _ = kb.load_codebook("som")
    # Two knives, so each stored row can be traced to its run; 16 trials = 2 update rounds each.
    runs = {"a": "train-3", "b": "29.2,5.3,2"}
    yaws = "0,10,80,90,180,190,270,280"
    procs = {name: _spawn(["replay", "--db", str(db), "--knife", knife, "--yaws", yaws, "--workers", "1",
                           "--json", str(tmp_path / f"{name}.json")]) for name, knife in runs.items()}
    for proc in procs.values():
        _out, err = proc.communicate(timeout=240)
        assert proc.returncode == 0, err
    rows = {name: json.loads((tmp_path / f"{name}.json").read_text())["trials"] for name in runs}
    successes = [r for name in runs for r in rows[name] if r["success"]]
    assert all(any(r["success"] for r in rows[name]) for name in runs), "each run needs a success to test"
    with KnowledgeBase.open(db, readonly=True) as kb:
        after, params = kb.load_codebook("som")
        built_again, _ = kb.load_built_codebook("som")
    assert params["updates"] == len(successes)
    n0 = before.X.shape[0]
    assert n0 == N_CANDIDATES
    assert after.X.shape[0] == n0 + len(successes)
    np.testing.assert_array_equal(after.X[:n0], before.X)  # the built candidates, unchanged
    np.testing.assert_array_equal(built_again.X, before.X)  # the built codebook is kept
    stored = Counter(tuple(np.round(x[:layout.SLICE_O.stop], 6)) for x in after.X[n0:])
    expected = Counter(_tdo(r["task"], r["knife"], r["yaw_deg"]) for r in successes)
    assert stored == expected
