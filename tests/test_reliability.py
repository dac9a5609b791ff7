"""Every case of benchmarks/reliability.py (docs/reliability.md), asserted: the exact exit
status, one line naming the file and the cause (no traceback), and the file left byte for
byte as it was. Cases on a read-only mount or a full disk run for real in a private mount
namespace (``unshare -m``: CI runs as root); the others run in this process.

Also here: the pieces those cases rest on (slot keys, seeds, atomic writes, the busy
timeout, the crash log) and concurrent collects on one new file.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import require
from kbgrasp import cli
from kbgrasp.cli import main
from kbgrasp.errors import UserError
from kbgrasp.files import check_output, write_atomic
from kbgrasp.knife.dims import PRESETS, TRAINING_KNIVES, TRAINING_YAWS_DEG, canonical_yaw
from kbgrasp.knowledge.keys import dims_key, slot_key
from kbgrasp.knowledge.store import KnowledgeBase, check_seed, inspect
from kbgrasp.tasks import Task

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import reliability as R  # noqa: E402

IN_PROCESS = [c for c in R.CASES if c.mount is None]
MOUNTED = [c for c in R.CASES if c.mount is not None]


def _sha(path: Path) -> str:
    return R.sha256(path)


def _run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return int(exc.code)


def _prepare(case: R.Case, kb: Path, tmp_path: Path) -> Path:
    directory = tmp_path / "case"
    directory.mkdir()
    shutil.copy(kb, directory / "kb.sqlite")
    if case.setup is not None:
        case.setup(directory)
    return directory


def _check(case: R.Case, rc: int, out: str, err: str, before: str, after: str) -> None:
    assert rc == case.rc, (rc, out, err)
    assert "Traceback" not in err, err
    if rc != 0:
        assert len(err.strip().splitlines()) == 1, err  # one line, nothing else
    assert case.words in R.one_line(rc, out, err, case.words), (out, err)
    assert before == after or case.changes_db, "the file was changed"


@pytest.mark.parametrize("case", IN_PROCESS, ids=lambda c: c.name)
def test_case(case, tiny_kb, tmp_path, capsys, monkeypatch):
    directory = _prepare(case, tiny_kb, tmp_path)
    for name, value in case.env.items():
        monkeypatch.setenv(name, value)
    monkeypatch.chdir(directory)
    before = _sha(directory / case.db)
    holder = None
    if case.name == "locked":
        holder = subprocess.Popen([sys.executable, "-c", R.LOCK_HOLDER, str(directory / "kb.sqlite")],
                                  stdout=subprocess.PIPE, text=True)
        assert holder.stdout.readline().strip() == "locked"
    capsys.readouterr()
    try:
        if case.argv[0] == "@crash":
            rc = _crash(directory, monkeypatch)
        else:
            rc = _run(case.command(directory))
    finally:
        if holder is not None:
            holder.kill()
            holder.wait()
    out, err = capsys.readouterr()
    _check(case, rc, out, err, before, _sha(directory / case.db))
    if case.name == "locked":
        assert f"pid {holder.pid}" in err  # says who holds the lock


def _crash(directory: Path, monkeypatch) -> int:
    """An unexpected error: one line naming a log file that holds the whole traceback."""
    import kbgrasp.cli.kb as kb

    def broken(args):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(kb, "run", broken)
    monkeypatch.setenv("XDG_CACHE_HOME", str(directory / "cache"))
    rc = _run(["kb", "check", "--db", str(directory / "kb.sqlite")])
    logs = list((directory / "cache" / "kbgrasp").glob("crash-*.log"))
    assert len(logs) == 1
    text = logs[0].read_text()
    assert "Traceback" in text and "RuntimeError: simulated bug" in text and "'kb', 'check'" in text
    return rc


@pytest.mark.parametrize("case", MOUNTED, ids=lambda c: c.name)
def test_mounted_case(case, tiny_kb, tmp_path):
    require(R.mount_namespaces_work(), "mount namespaces (root and unshare -m)")
    outcome = R.run_case(case, tiny_kb, tmp_path)
    _check(case, outcome.rc, outcome.stdout, outcome.stderr, outcome.before, outcome.after)
    assert case.words in outcome.line


def test_every_case_has_a_distinct_name_and_the_list_is_long_enough():
    names = [c.name for c in R.CASES]
    assert len(names) == len(set(names))
    assert sum(c.origin == "issue" for c in R.CASES) >= 15 and sum(c.origin == "own" for c in R.CASES) >= 20


# -- what the cases rest on --------------------------------------------------------------------


def test_slot_keys_of_every_ordinary_slot_are_unchanged():
    """The key (and so the seeded grasps) of every training and novel slot is today's %g key."""
    for name in (*TRAINING_KNIVES, "novel-1", "novel-2", "novel-3"):
        length, width, thickness = PRESETS[name].as_cm
        for yaw in (*TRAINING_YAWS_DEG, 5.0, 123.25, 359.5):
            for task in Task:
                assert slot_key(PRESETS[name].as_cm, yaw, task.value) == \
                    f"{length:g},{width:g},{thickness:g}|{yaw:g}|{task.value}"


def test_yaws_are_canonical_and_dims_keyed_at_a_hundredth_of_a_millimetre():
    assert [canonical_yaw(y) for y in (-0.0, 720.0, -90.0, 360.0, 359.99999999, 10.0)] == [0, 0, 270, 0, 0, 10]
    assert str(canonical_yaw(-0.0)) == "0.0"  # not -0.0
    assert canonical_yaw(123.456) == 123.456  # bit for bit
    with pytest.raises(ValueError, match="finite"):
        canonical_yaw(float("inf"))
    assert [dims_key(v) for v in (29.6, 2.0, 0.5, 29.61234, 29.6001, 29.601)] == \
        ["29.6", "2", "0.5", "29.612", "29.6", "29.601"]
    keys = {slot_key((29.6, 5.1, 2.1), y, "delivery") for y in (0.0, -0.0, 720.0, 360.0)}
    assert keys == {"29.6,5.1,2.1|0|delivery"}


def test_seeds_a_knowledge_base_can_hold():
    assert check_seed(0) == 0 and check_seed(2**63 - 1) == 2**63 - 1
    for bad in (-1, 2**63, 1.5, True, "3"):
        with pytest.raises(UserError):
            check_seed(bad)


def test_collect_refuses_a_bad_seed_before_creating_the_file(tmp_path):
    from kbgrasp.knowledge.collect import collect

    with pytest.raises(UserError, match=r"seed must be in \[0, 2\^63\)"):
        collect(tmp_path / "kb.sqlite", [], seed=-1)
    assert not (tmp_path / "kb.sqlite").exists()


def test_write_atomic_never_follows_a_planted_name(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    target = tmp_path / "out.csv"
    (tmp_path / "out.csv.tmp").symlink_to(victim)
    write_atomic(target, b"data\n")
    assert target.read_bytes() == b"data\n" and victim.read_text() == "precious\n"
    target.unlink()
    target.symlink_to(victim)  # the target itself a symlink: it is replaced, the victim is not written
    write_atomic(target, b"new\n")
    assert not target.is_symlink() and target.read_bytes() == b"new\n" and victim.read_text() == "precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "out.csv.tmp", "victim"]
    assert (target.stat().st_mode & 0o777) == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_write_atomic_writes_a_device_in_place_and_reports_a_full_one(tmp_path):
    write_atomic(Path("/dev/null"), b"x")
    assert Path("/dev/null").is_char_device()
    with pytest.raises(UserError, match=r"cannot write --json /dev/full: no space left on the device \(disk full\)"):
        write_atomic(Path("/dev/full"), b"x", "--json")


def test_check_output_names_the_problem(tmp_path):
    check_output(tmp_path / "new.json", "--json")
    assert list(tmp_path.iterdir()) == []  # the probe leaves nothing behind
    with pytest.raises(UserError, match="is a directory"):
        check_output(tmp_path, "--json")
    with pytest.raises(UserError, match="file name too long"):
        check_output(tmp_path / ("x" * 300), "--json")
    (tmp_path / "f").write_text("")
    with pytest.raises(UserError, match="exists and is not a directory"):
        check_output(tmp_path / "f", "--out", directory=True)
    with pytest.raises(UserError, match="is not a directory"):
        check_output(tmp_path / "f" / "x.json", "--json")


def test_kb_check_reports_counts_and_codebooks(tiny_kb, capsys):
    assert _run(["kb", "check", "--db", str(tiny_kb)]) == 0
    out = capsys.readouterr().out
    assert "integrity:   ok" in out and "2 slots" in out and "codebook 'som'" in out and out.endswith("ok\n")
    report = inspect(tiny_kb)
    assert report.ok and report.counts["candidates"] == 2 and report.seed == 0


def test_kb_check_finds_a_slot_filed_under_the_wrong_key(tiny_kb, tmp_path, capsys):
    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA foreign_keys = OFF")
    key = conn.execute("SELECT slot_key FROM slots LIMIT 1").fetchone()[0]
    conn.execute("UPDATE slots SET yaw_deg = 45 WHERE slot_key = ?", (key,))
    conn.commit()
    conn.close()
    before = _sha(db)
    assert _run(["kb", "check", "--db", str(db)]) == 2
    assert "should be keyed" in capsys.readouterr().out and _sha(db) == before


def test_a_commit_hook_that_fails_stores_nothing(tiny_kb, tmp_path):
    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)

    def fail():
        raise UserError("the JSON could not be written")

    with KnowledgeBase.open(db) as kb:
        before = kb.load_codebook("som")[1]
        with pytest.raises(UserError, match="could not be written"):
            kb.update_codebook("som", lambda cb: None, 1, before_commit=fail)
        assert kb.load_codebook("som")[1] == before and kb.count("codebooks") == 1


def test_busy_timeout_is_clear_and_bounded(monkeypatch, tiny_kb, tmp_path, capsys):
    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)
    monkeypatch.setenv("KBGRASP_BUSY_TIMEOUT", "-5")
    assert _run(["build", "--db", str(db)]) == 2
    assert "must be between 0 and 3600 seconds" in capsys.readouterr().err


def test_a_crash_log_that_cannot_be_written_falls_back_to_stderr(monkeypatch, tmp_path, capsys):
    import kbgrasp.cli.kb as kb

    (tmp_path / "cache").write_text("a file, so no folder can be made under it")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(kb, "run", lambda args: 1 / 0)
    assert _run(["kb", "check", "--db", str(tmp_path / "x.sqlite")]) == 1
    err = capsys.readouterr().err
    assert "could not write a log" in err and "ZeroDivisionError" in err and "Traceback" in err


def test_cache_dir_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cli.cache_dir() == tmp_path / "kbgrasp"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    assert cli.cache_dir() == Path.home() / ".cache" / "kbgrasp"


def test_concurrent_collects_on_one_new_file(tmp_path):
    """Two collections start on one file that does not exist yet: one creates it, the other
    opens it; both finish and every slot is there once."""
    db = tmp_path / "kb.sqlite"
    args = ["collect", "--db", str(db), "--knife", "train-6", "--yaws", "0,180", "--tasks", "delivery",
            "--max-attempts", "3", "--workers", "1", "--quiet"]
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-m", "kbgrasp", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for proc in procs:
        _out, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kb.sqlite"]  # no temporary file left
    report = inspect(db)
    assert report.ok, report.problems
    assert report.counts["slots"] == 2 and report.counts["candidates"] == 2
