"""``--backend ray`` on a local Ray cluster of two nodes x one CPU (``ray.cluster_utils.Cluster``,
no dashboard), started once for the module: the workers import this checkout's kbgrasp, the
results equal the local backend's, a node that differs is refused, and a run survives its
driver killed (resume), a worker killed mid-trial and a node removed mid-run, with nothing
lost or doubled. (Ray missing: tests/test_ray_missing.py.)
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from importlib.util import find_spec
from pathlib import Path

import pytest

from conftest import count_candidates, require
from kbgrasp.cli import main
from kbgrasp.knowledge.store import KnowledgeBase, inspect
from kbgrasp.machine import identity

ROOT = Path(__file__).resolve().parents[1]
# Six slots: three Table III knives at yaw 0, both tasks.
SLOTS = ["--knife", "train-1", "--knife", "train-2", "--knife", "train-3", "--yaws", "0", "--max-attempts", "3",
         "--quiet"]
N_SLOTS = 6
TIME_FIELDS = ("wall_time", "step_time", "machine")
MB = 1 << 20


def _six_slots(db: Path, *extra: str) -> list[str]:
    return ["collect", *SLOTS, "--db", str(db), *extra]


@pytest.fixture(scope="module")
def cluster():
    require(find_spec("ray") is not None, "Ray (pip install kbgrasp[ray])")
    from ray.cluster_utils import Cluster

    from kbgrasp import ray_backend

    fast_failure = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 500,
                    "health_check_failure_threshold": 4}
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False,
                                                      "object_store_memory": 80 * MB, "_system_config": fast_failure})
    c.add_node(num_cpus=1, object_store_memory=80 * MB)
    c.wait_for_nodes()
    try:
        yield c
    finally:
        ray_backend.shutdown()
        c.shutdown()


def _export(db: Path, out: Path) -> bytes:
    assert main(["export", "--db", str(db), "--out", str(out)]) == 0
    return out.read_bytes()


def _attempts(db: Path) -> list[dict]:
    with KnowledgeBase.open(db, readonly=True) as kb:
        return [{k: v for k, v in r.items() if k not in TIME_FIELDS} for r in kb.attempt_rows()]


_reference: dict[str, object] = {}


def _local_reference(tmp_path_factory) -> dict[str, object]:
    """The six slots collected by the local backend (once per module)."""
    if not _reference:
        db = tmp_path_factory.mktemp("local") / "kb.sqlite"
        assert main(_six_slots(db, "--workers", "1")) == 0
        _reference.update(db=db, csv=_export(db, db.with_suffix(".csv")), attempts=_attempts(db))
    return _reference


def _ray_args(cluster, *extra: str) -> list[str]:
    return ["--backend", "ray", "--ray-address", cluster.address, "--workers", "2", *extra]


# -- the workers ------------------------------------------------------------------------------


def test_workers_run_this_checkout_shipped_in_the_runtime_environment(cluster):
    from kbgrasp.ray_backend import connect

    nodes = connect(cluster.address)
    assert len(nodes) == 2 and len({n["node"] for n in nodes}) == 2
    for info in nodes:
        assert {k: info[k] for k in identity()} == identity()  # this worktree's source digest
        assert "runtime_resources" in info["file"] and not info["file"].startswith(str(ROOT)), info["file"]


def test_a_worker_that_differs_from_the_driver_is_refused(cluster, monkeypatch):
    from kbgrasp import ray_backend

    ray = ray_backend.import_ray()
    other = {**identity(), "mujoco": "3.3.0"}
    with ray_backend.RayExecutor(1, cluster.address) as executor:
        executor._expected = other  # the driver now claims another MuJoCo: every worker differs from it
        with pytest.raises(ray_backend.WorkerMismatch, match=r"mujoco .* \(driver: 3\.3\.0\)"):
            executor.submit(len, "abc").result(timeout=120)
    monkeypatch.setattr(ray_backend, "identity", lambda: other)
    with pytest.raises(ray_backend.WorkerMismatch, match="install the same kbgrasp and MuJoCo on every node"):
        ray_backend.check_nodes(ray, cluster.address)


# -- same results ------------------------------------------------------------------------------


def test_collect_on_ray_gives_the_local_export_and_rows(cluster, tmp_path, tmp_path_factory):
    reference = _local_reference(tmp_path_factory)
    db = tmp_path / "kb.sqlite"
    assert main(_six_slots(db, *_ray_args(cluster))) == 0
    assert _export(db, tmp_path / "kb.csv") == reference["csv"]
    assert _attempts(db) == reference["attempts"]
    import ray

    with KnowledgeBase.open(db, readonly=True) as kb:
        nodes = {r["machine"]["node"] for r in kb.attempt_rows()}
    assert nodes <= {n["NodeID"] for n in ray.nodes()}, nodes


def test_replay_on_ray_gives_the_local_rows_in_order(cluster, tiny_kb, tmp_path):
    rows = {}
    for backend in ("local", "ray"):
        db = tmp_path / f"{backend}.sqlite"
        shutil.copy(tiny_kb, db)
        out = tmp_path / f"{backend}.json"
        extra = _ray_args(cluster) if backend == "ray" else ["--workers", "1"]
        assert main(["replay", "--db", str(db), "--knife", "novel-1", "--yaws", "0,90,180", "--tasks", "delivery",
                     "--json", str(out), *extra]) == 0
        rows[backend] = [{k: v for k, v in r.items() if k not in TIME_FIELDS}
                         for r in json.loads(out.read_text())["trials"]]
    assert rows["ray"] == rows["local"] and len(rows["ray"]) == 3


# -- faults ---------------------------------------------------------------------------------------


def _job_pids(parent: int | None = None) -> list[int]:
    """Ray workers running a kbgrasp job now (their process title), of one raylet if given."""
    pids = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            cmdline = Path(entry.path, "cmdline").read_bytes()
            ppid = int(Path(entry.path, "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if cmdline.startswith(b"ray::kbgrasp_job") and (parent is None or ppid == parent):
            pids.append(int(entry.name))
    return pids


def _wait(condition, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return False


def test_driver_killed_then_a_worker_killed_and_a_node_removed_lose_and_double_nothing(
        cluster, tmp_path, tmp_path_factory):
    reference = _local_reference(tmp_path_factory)
    db = tmp_path / "kb.sqlite"
    # 1. the driver killed mid-run (SIGKILL): what it stored stays, a rerun resumes
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    driver = subprocess.Popen([sys.executable, "-m", "kbgrasp", *_six_slots(db, *_ray_args(cluster))], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert _wait(lambda: count_candidates(db) >= 1 or driver.poll() is not None, 240)
        driver.send_signal(signal.SIGKILL)
    finally:
        driver.wait(30)
    kept = count_candidates(db)
    assert 1 <= kept < N_SLOTS, kept
    assert _wait(lambda: not _job_pids(), 60), "the killed driver's tasks still run"  # Ray ends them
    # ... and gives their CPUs back: a rerun scheduled while the killed job's lease on the other
    # node stood queued every task on the head, and the other node never took a job.
    from kbgrasp import ray_backend

    ray_backend.connect(cluster.address)
    ray = ray_backend.import_ray()
    assert _wait(lambda: ray.available_resources().get("CPU", 0) >= 2, 60), ray.available_resources()
    # Each node then starts a worker for this process's job, as connect() did at the module's
    # start: by now neither node keeps one (none idle, seen here), and a rerun whose workers
    # start cold, one node's before the other's, could end before the other took a job.
    assert len(ray_backend.check_nodes(ray, cluster.address)) == 2

    # 2. the rerun, with a worker killed mid-trial and then the second node removed mid-run
    head = cluster.head_node
    other = next(n for n in cluster.list_all_nodes() if n is not head)
    raylet = other.all_processes["raylet"][0].process.pid
    head_raylet = head.all_processes["raylet"][0].process.pid
    seen: dict[str, object] = {}
    busy: list[tuple[float, int, int]] = []  # (s, jobs on the head, jobs on the other) as it changed
    on_head: list[int] = []  # the head's job pids at the last look

    def both_at_work() -> bool:
        on_head[:] = _job_pids(head_raylet)
        now = (len(on_head), len(_job_pids(raylet)))
        if not busy or busy[-1][1:] != now:
            busy.append((round(time.monotonic() - start, 2), *now))
        return all(now)

    def chaos() -> None:
        # Both nodes at work; the head's worker killed, then the other node removed while its
        # job still runs (a trial takes about a second: the removal always meets a running job).
        if not _wait(both_at_work, 120):
            return
        victim = on_head[0]  # from the look that saw both at work (a second could find none)
        os.kill(victim, signal.SIGKILL)
        seen["killed"] = victim
        seen["stored_at_kill"] = count_candidates(db)
        if _wait(lambda: bool(set(_job_pids(raylet)) - {victim}), 120):
            seen["node_busy"] = _job_pids(raylet)
            seen["stored_at_removal"] = count_candidates(db)
            cluster.remove_node(other, allow_graceful=False)
            seen["removed"] = True

    start = time.monotonic()
    thread = threading.Thread(target=chaos, daemon=True)
    thread.start()
    try:
        assert main(_six_slots(db, *_ray_args(cluster), "--json", str(tmp_path / "run.json"))) == 0
    finally:
        thread.join(60)
        if "removed" in seen:
            cluster.add_node(num_cpus=1, object_store_memory=80 * MB)  # the module's cluster whole again
    assert seen.get("killed") and seen.get("removed") and seen.get("node_busy"), (seen, busy)
    assert seen["stored_at_removal"] < N_SLOTS, seen  # the node went while slots were still to run
    run = json.loads((tmp_path / "run.json").read_text())["run"]
    assert run["slots_run"] == N_SLOTS - kept and run["slots_skipped"] == kept  # each slot stored once
    report = inspect(db)
    assert report.ok and report.counts["slots"] == N_SLOTS, report.problems
    assert _export(db, tmp_path / "kb.csv") == reference["csv"]
    assert _attempts(db) == reference["attempts"]
