"""SIGKILL at seeded random points, then resume: nothing lost, nothing doubled.

Two chains run side by side (one core each), ten kills each, on tiny jobs:

* ``collect`` (train-3 x yaws 0, 90 x both tasks: 4 slots, --workers 1 or 2), killed at a
  random time or just after a slot's commit, then resumed by the next run of the chain and
  finally run to the end. After every kill the knowledge base passes ``PRAGMA
  integrity_check`` and its cross-table checks, each slot is there once or not at all, and
  the last run finds every slot with its candidate.
* ``replay`` (train-3 x yaws 0, 90 x delivery: one round, --workers 1 or 2) against a
  built knowledge base, killed at a random time or just after its last trial, when the
  round's JSON and commit are being written. After every kill the stored codebook is the
  one before the round or the one after it, never in between; the JSON never reports less
  than the knowledge base learned, and reports the same unless the kill fell between the
  JSON's rename and the COMMIT (the one window, docs/reliability.md); a final run
  completes.

Each run is forked from a "zygote" process that has imported kbgrasp, MuJoCo and trimesh once
(:class:`Zygote`), so a run costs its work, not 3 s of imports; after the fork it is the
command a user runs (``kbgrasp.cli.main``), its pool workers spawned as usual.

Plus SIGTERM in the middle of a replay round (a plain subprocess): exit status 143, one
line saying what was kept.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from conftest import count_candidates

from kbgrasp import psi as layout
from kbgrasp.knowledge.store import KnowledgeBase, inspect
from kbgrasp.tasks import Task

ROOT = Path(__file__).resolve().parents[1]
KILLS = 10
COLLECT = ["--knife", "train-3", "--yaws", "0,90", "--tasks", "delivery,tool-use", "--max-attempts", "3",
           "--quiet"]
N_SLOTS = 4
POOL_RUNS = (2,)  # the run (1-based) with --workers 2 in each chain; the others run one worker
REPLAY = ["--knife", "train-3", "--yaws", "0,90", "--tasks", "delivery"]


ZYGOTE = r"""
import json, os, sys
import kbgrasp.cli, kbgrasp.knowledge.collect, kbgrasp.planner.session  # the heavy imports, once
from kbgrasp.cli import main
for line in sys.stdin:
    cmd = json.loads(line)
    if cmd["op"] == "run":
        pid = os.fork()
        if pid == 0:
            fd = os.open(cmd["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            try:
                rc = main(cmd["argv"])
            except SystemExit as exc:
                rc = exc.code
            except BaseException:
                rc = 99
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(int(rc or 0))
        print(pid, flush=True)
    else:
        _, status = os.waitpid(cmd["pid"], 0)
        print(-os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status), flush=True)
"""


class Zygote:
    """Forks runs of ``kbgrasp`` from one process that has done the imports."""

    def __init__(self) -> None:
        env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen([sys.executable, "-c", ZYGOTE], cwd=ROOT, env=env, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)

    def _ask(self, **cmd) -> int:
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        return int(self.proc.stdout.readline())

    def start(self, argv: list[str], out: Path) -> Run:
        return Run(self, self._ask(op="run", argv=argv, out=str(out)), out)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(30)


class Run:
    """One forked run: its pid and the file holding its stdout and stderr."""

    def __init__(self, zygote: Zygote, pid: int, out: Path) -> None:
        self.zygote, self.pid, self.out = zygote, pid, out
        self.returncode: int | None = None

    def alive(self) -> bool:
        try:
            state = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False
        return state != "Z"

    def wait(self) -> int:
        if self.returncode is None:
            self.returncode = self.zygote._ask(op="wait", pid=self.pid)
        return self.returncode

    def kill(self) -> bool:
        """SIGKILL it if it still runs; whether it was killed."""
        if self.alive():
            os.kill(self.pid, signal.SIGKILL)
        return self.wait() == -signal.SIGKILL

    def output(self) -> str:
        return self.out.read_text(errors="replace") if self.out.exists() else ""


def _spawn(args: list[str]) -> subprocess.Popen:
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "kbgrasp", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _sound(db: Path) -> dict:
    report = inspect(db)
    assert report.ok, report.problems
    return report.counts


def _wait_for_commit(run: Run, db: Path, before: int, limit: float = 20.0) -> None:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline and run.alive() and count_candidates(db) <= before:
        time.sleep(0.01)


def collect_chain(zygote: Zygote, work: Path, rng: random.Random, log: list) -> None:
    """Kill collect runs until KILLS runs were cut; whenever a run finishes the job, check
    it holds every slot once and start again on a new file."""
    kills = runs = 0
    db = work / "kb0.sqlite"
    while kills < KILLS:
        runs += 1
        assert runs <= 3 * KILLS, log
        workers = 2 if runs in POOL_RUNS else 1  # a pool costs ~3 s of start-up per run
        started = time.monotonic()
        done_before = count_candidates(db)
        run = zygote.start(["collect", "--db", str(db), "--workers", str(workers), *COLLECT],
                           work / f"collect{runs}.out")
        if rng.random() < 0.5:  # at a random time
            deadline = time.monotonic() + rng.uniform(0.1, 2.5)
            while time.monotonic() < deadline and run.alive():
                time.sleep(0.02)
        else:  # just after the next slot's commit
            _wait_for_commit(run, db, done_before)
            time.sleep(rng.uniform(0.0, 0.05))
        killed = run.kill()
        kills += killed
        if not killed:
            assert run.returncode == 0, run.output()
        counts = _sound(db) if db.exists() else {"slots": 0, "candidates": 0}
        assert counts["slots"] <= N_SLOTS and counts["candidates"] <= counts["slots"]
        log.append(("collect", runs, workers, killed, counts["slots"], round(time.monotonic() - started, 1)))
        if not killed:  # a finished job: every slot once, then a new file
            _finished(db)
            db = work / f"kb{runs}.sqlite"
    final = zygote.start(["collect", "--db", str(db), "--workers", "2", *COLLECT], work / "final.out")
    assert final.wait() == 0, final.output()  # the last file resumed to the end
    _finished(db)


def _finished(db: Path) -> None:
    counts = _sound(db)
    assert counts["slots"] == counts["candidates"] == N_SLOTS
    with KnowledgeBase.open(db, readonly=True) as kb:
        keys = kb.candidates().slot_key.tolist()
    assert len(set(keys)) == N_SLOTS


def _codebook(db: Path):
    with KnowledgeBase.open(db, readonly=True) as kb:
        codebook, params = kb.load_codebook("som")
    return codebook.X.copy(), int(params.get("updates", 0))


def _tdo(row: dict) -> tuple:
    x = np.concatenate([layout.task_code(Task(row["task"])), row["knife"], layout.yaw_quat(row["yaw_deg"])])
    return tuple(np.round(x, 6))


def _json_rows(path: Path) -> list[dict] | None:
    """The trials of the JSON (None: no file yet; a file is always whole: it is renamed into place)."""
    if not path.exists():
        return None
    return json.loads(path.read_text())["trials"]


def _printed_rows(run: Run, n: int, limit: float = 60.0) -> None:
    """Wait until ``run`` has printed ``n`` trial rows (or ended)."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline and run.alive():
        if sum(line.startswith("train-3") for line in run.output().splitlines()) >= n:
            return
        time.sleep(0.005)


def replay_chain(zygote: Zygote, db: Path, work: Path, rng: random.Random, log: list) -> None:
    for number in range(KILLS + 1):
        final = number == KILLS
        workers = 2 if number + 1 in POOL_RUNS else 1
        out = work / f"r{number}.json"
        started = time.monotonic()
        x_before, updates_before = _codebook(db)
        run = zygote.start(["replay", "--db", str(db), "--workers", str(workers), "--json", str(out), *REPLAY],
                           work / f"replay{number}.out")
        if final:
            assert run.wait() == 0, run.output()
            killed = False
        elif rng.random() < 0.5:  # at a random time
            deadline = time.monotonic() + rng.uniform(0.1, 1.5)
            while time.monotonic() < deadline and run.alive():
                time.sleep(0.02)
            killed = run.kill()
        else:  # after the round's last trial is printed: the JSON write and the COMMIT follow
            _printed_rows(run, 2)
            time.sleep(rng.uniform(0.0, 0.12))  # the update, the JSON and the COMMIT take ~0.1 s
            killed = run.kill()
        if not killed:
            assert run.wait() == 0, run.output()
        _sound(db)
        x_after, updates_after = _codebook(db)
        rows = _json_rows(out)
        reported = [r for r in rows or [] if r["success"]]
        learned = updates_after - updates_before
        assert np.array_equal(x_after[:len(x_before)], x_before)  # what was learned before is kept
        assert x_after.shape[0] - x_before.shape[0] == learned
        assert learned in (0, len(reported)), "the codebook is neither before nor after the round"
        stored = sorted(tuple(np.round(x[:layout.SLICE_O.stop], 6)) for x in x_after[len(x_before):])
        assert stored == (sorted(_tdo(r) for r in reported) if learned else [])
        window = learned == 0 and bool(reported)  # the JSON is one round ahead: killed between rename and COMMIT
        if not killed:
            assert rows is not None and len(rows) == 2 and learned == len(reported) and not window
            assert "partial" not in json.loads(out.read_text())
        log.append(("replay", number, workers, killed, len(rows or []), learned, window,
                    round(time.monotonic() - started, 1)))


def test_sigkill_at_seeded_points_then_resume(tiny_kb, tmp_path):
    rng = random.Random(20261216)
    (tmp_path / "collect").mkdir()
    replay_db = tmp_path / "replay" / "kb.sqlite"
    replay_db.parent.mkdir()
    shutil.copy(tiny_kb, replay_db)
    log: list = []
    errors: list[BaseException] = []
    seeds = (rng.random(), rng.random())

    def guarded(target, *args):
        try:
            target(*args)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test's thread below
            errors.append(exc)

    zygotes = [Zygote(), Zygote()]
    threads = [threading.Thread(target=guarded, args=(collect_chain, zygotes[0], tmp_path / "collect",
                                                       random.Random(seeds[0]), log)),
               threading.Thread(target=guarded, args=(replay_chain, zygotes[1], replay_db, tmp_path,
                                                       random.Random(seeds[1]), log))]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        for zygote in zygotes:
            zygote.close()
    if errors:
        raise errors[0]
    kills = [entry for entry in log if entry[3]]
    assert sum(e[0] == "collect" for e in kills) == KILLS, log
    assert sum(e[0] == "replay" for e in kills) >= KILLS // 2 - 1, log  # most replay runs were cut, not finished
    print("\n".join(map(str, log)))


def test_sigterm_ends_a_replay_at_a_trial_boundary(tiny_kb, tmp_path):
    """SIGTERM in the middle of a round: the trial under way finishes, the round is dropped
    (not reported, not learned), exit status 143 and one line saying so."""
    db = tmp_path / "kb.sqlite"
    shutil.copy(tiny_kb, db)
    before = _codebook(db)
    out = tmp_path / "r.json"
    proc = _spawn(["replay", "--db", str(db), "--workers", "1", "--json", str(out), "--knife", "train-3",
                   "--yaws", "0,90,180,270", "--tasks", "delivery"])
    for line in proc.stdout:
        if line.startswith("knife"):  # the table's header: the round's trials start now
            break
    time.sleep(0.5)  # into the first trial (they are printed when the round ends)
    proc.send_signal(signal.SIGTERM)
    _stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert len(err.strip().splitlines()) == 1 and "interrupted (SIGTERM)" in err and "the round under way" in err
    document = json.loads(out.read_text())
    assert document["trials"] == [] and document["partial"]["trials_planned"] == 4
    after = _codebook(db)
    assert after[1] == before[1] and np.array_equal(after[0], before[0])
    _sound(db)


def test_sigterm_ends_a_collection_between_attempts(tmp_path):
    """SIGTERM after the first slot: exit status 143, one line, the finished slot kept."""
    db = tmp_path / "kb.sqlite"
    proc = _spawn(["collect", "--db", str(db), "--workers", "1", *COLLECT])
    deadline = time.monotonic() + 60
    while count_candidates(db) < 1 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err and "resume" in err
    counts = _sound(db)
    assert 1 <= counts["slots"] < N_SLOTS and counts["slots"] == counts["candidates"]
