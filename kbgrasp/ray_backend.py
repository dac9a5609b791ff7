"""The ``ray`` backend: every job a Ray task on a cluster, the results back to the driver.

``--backend ray`` (the optional extra ``kbgrasp[ray]``) runs the same jobs the local pool
runs (a collection slot, a replay or evaluation trial) as Ray tasks. Each task asks for one
CPU and is retried (:data:`RETRIES` times) when its worker process or its node dies; a job
is a pure function of its arguments, so a retry gives the same result, and the driver
stores each result once, as it arrives: nothing is lost or doubled. The driver alone writes
the knowledge base, the ``.rrd`` and the JSON (docs/scaling.md).

The package travels in the job's runtime environment: ``kbgrasp/``, ``models/`` and
``scenes/`` of the driver's checkout are the workers' working directory (Ray uploads them
once per content), with ``MUJOCO_GL`` and single-threaded BLAS in its environment
variables. Before the first job every node is probed (:func:`check_nodes`), and every job
checks again on its worker (nodes may join later): a worker whose kbgrasp version, MuJoCo
version or source digest (:func:`kbgrasp.machine.identity`) differs from the driver's is
refused with one line naming the node.

One Ray connection serves the whole process (the demo's collect, replay and evaluation):
:func:`connect` connects to ``address`` (else ``$RAY_ADDRESS``), or starts a Ray runtime on
this machine with ``workers`` CPUs (those of the first connect) when neither is given.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import logging
import multiprocessing as mp
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, CancelledError, Executor, Future, wait
from pathlib import Path
from typing import Any

from kbgrasp.errors import UserError
from kbgrasp.machine import RAY_WORKER_ENV, identity
from kbgrasp.paths import REPO_ROOT
from kbgrasp.workers import SINGLE_THREAD_ENV

INSTALL = "pip install kbgrasp[ray]"
RETRIES = 4  # re-runs of a task whose worker or node died (a simulation error is not retried)
POLL_S = 0.05  # [s] how long the dispatcher waits for a result before it looks for new jobs
PROBE_TIMEOUT_S = 600.0  # [s] a node's first worker (runtime environment, imports) must answer by then
SHIPPED = ("kbgrasp", "models", "scenes")  # what of the checkout the workers get


class WorkerMismatch(UserError):
    """A Ray worker whose kbgrasp, MuJoCo or source differs from the driver's."""


class WorkerLost(UserError):
    """A job whose worker died more often than :data:`RETRIES` allows."""


def import_ray() -> Any:
    """The ``ray`` module, or one line saying how to install it.

    Raises:
        UserError: Ray is not installed.
    """
    try:
        import ray
    except ImportError:
        raise UserError(f"--backend ray needs Ray, which is not installed; {INSTALL}") from None
    return ray


# -- on the worker -------------------------------------------------------------------------------


def mismatch(node: str, worker: dict[str, str], driver: dict[str, str]) -> str:
    differs = ", ".join(f"{k} {worker.get(k)} (driver: {v})" if k != "source" else
                        f"source digest {str(worker.get(k))[:12]} (driver: {v[:12]})"
                        for k, v in driver.items() if worker.get(k) != v)
    return (f"Ray worker on node {node} differs from the driver: {differs}; install the same kbgrasp and MuJoCo "
            "on every node")


def kbgrasp_job(expected: dict[str, str], fn: Callable, args: tuple) -> Any:
    """One job on a worker: refused unless the worker's :func:`identity` is the driver's."""
    mine = identity()
    if mine != expected:
        from kbgrasp.machine import node_id

        raise WorkerMismatch(mismatch(node_id(), mine, expected))
    return fn(*args)


def kbgrasp_probe() -> dict[str, str]:
    """A node's identity, the node id and where its kbgrasp came from (imports MuJoCo, so
    the worker is half warm for the first job)."""
    import mujoco  # noqa: F401 - the simulator loads on this node

    import kbgrasp
    from kbgrasp.machine import node_id

    return {**identity(), "node": node_id(), "file": kbgrasp.__file__, "pid": str(os.getpid())}


@functools.cache
def _remote() -> tuple[Any, Any]:
    ray = import_ray()
    # SPREAD: round robin over the nodes with a free CPU, else over every node that has one.
    # Ray's default packs the node a task is sent from while its view of the others says they
    # are busy, and that view lags: a rerun just after a killed driver queued every job on
    # the head while the other node stood idle (tests/test_ray_backend.py, docs/scaling.md).
    job = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False,
                     scheduling_strategy="SPREAD")(kbgrasp_job)
    probe = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(kbgrasp_probe)
    return job, probe


# -- the connection ---------------------------------------------------------------------------------

_session: dict[str, Any] = {"key": None, "nodes": []}


def stage_package(into: Path) -> Path:
    """A copy of what the workers need (:data:`SHIPPED`, without caches) under ``into``."""
    for name in SHIPPED:
        source = REPO_ROOT / name
        if source.is_dir():
            shutil.copytree(source, into / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return into


def runtime_environment(working_dir: Path) -> dict[str, Any]:
    env = {name: "1" for name in SINGLE_THREAD_ENV}
    env["MUJOCO_GL"] = os.environ.get("MUJOCO_GL", "egl")
    env[RAY_WORKER_ENV] = "1"
    return {"working_dir": str(working_dir), "env_vars": env}


def resolve_address(address: str | None) -> str | None:
    return address or os.environ.get("RAY_ADDRESS") or None


def connect(address: str | None = None, workers: int = 1) -> list[dict[str, str]]:
    """Connect this process to Ray once (again only for another address); returns the probed nodes.

    Raises:
        UserError: Ray is missing, the cluster cannot be reached, has no CPU, or a node differs.
    """
    ray = import_ray()
    address = resolve_address(address)
    key = address or "local"  # a runtime started here keeps the CPUs of its first connect
    if ray.is_initialized() and _session["key"] == key:
        return _session["nodes"]
    if ray.is_initialized():
        ray.shutdown()
    _session.update(key=None, nodes=[])
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with tempfile.TemporaryDirectory(prefix="kbgrasp-ray-") as tmp:
        env = runtime_environment(stage_package(Path(tmp)))
        options: dict[str, Any] = {"runtime_env": env, "logging_level": logging.WARNING}
        if address is None:
            options.update(num_cpus=workers, include_dashboard=False)
        try:
            ray.init(address=address, **options)  # uploads the working directory
        except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
            where = f"at {address}" if address else "on this machine"
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise UserError(f"cannot start or reach a Ray cluster {where}: {first}") from None
        finally:
            if threading.current_thread() is threading.main_thread():  # ray.init sets its own SIGTERM handler
                for s, h in handlers.items():
                    signal.signal(s, h)
    try:
        nodes = check_nodes(ray, address)
    except BaseException:
        ray.shutdown()
        raise
    _session.update(key=key, nodes=nodes)
    return nodes


def check_nodes(ray: Any, address: str | None) -> list[dict[str, str]]:
    """Probe every live node with a CPU once; refuse the cluster if one differs from the driver."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0]
    if not nodes:
        raise UserError(f"the Ray cluster {address or 'on this machine'} has no node with a CPU")
    _, probe = _remote()
    refs = [probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n, soft=False)).remote() for n in nodes]
    mine, found = identity(), []
    for node, ref in zip(nodes, refs):
        try:
            info = ray.get(ref, timeout=PROBE_TIMEOUT_S)
        except ray.exceptions.GetTimeoutError:
            raise UserError(f"Ray node {node} did not start a kbgrasp worker within {PROBE_TIMEOUT_S:g} s") from None
        except ray.exceptions.RayTaskError as exc:
            raise UserError(f"Ray node {node} cannot run kbgrasp: {_first_line(exc.cause or exc)}") from None
        except ray.exceptions.RayError:
            continue  # the node left while probed: it runs nothing
        if {k: info.get(k) for k in mine} != mine:
            raise WorkerMismatch(mismatch(node, info, mine))
        found.append(info)
    return found


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[-1] if text else ''}"


# -- the executor -------------------------------------------------------------------------------


def in_flight(workers: int, cluster_cpus: float) -> int:
    """Tasks handed to Ray at once: ``workers``, doubled when the cluster's CPUs (which bound
    how many run) are no more than ``workers``: the next job then waits at its worker's node,
    not behind a round trip to this driver, and still at most ``workers`` run."""
    return 2 * workers if cluster_cpus <= workers else workers


class RayExecutor(Executor):
    """An :class:`~concurrent.futures.Executor` whose calls are Ray tasks, at most ``workers``
    running (:func:`in_flight`; the rest wait here, so cancelling them costs nothing). Results
    and errors come back as the futures' values: a simulation error as itself, a job whose
    worker died more than :data:`RETRIES` times as :class:`WorkerLost`."""

    def __init__(self, workers: int, address: str | None = None) -> None:
        self._ray = import_ray()
        self.nodes = connect(address, workers)
        self._max_workers = workers
        self._cap = in_flight(workers, float(self._ray.cluster_resources().get("CPU", 0)))
        self._expected = identity()
        self._job, _ = _remote()
        self._pending: collections.deque = collections.deque()
        self._running: dict[Any, Future] = {}
        self._lock = threading.Condition()
        self._closing = False
        self._thread = threading.Thread(target=self._dispatch, name="kbgrasp-ray", daemon=True)
        self._thread.start()

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        if kwargs:
            fn = functools.partial(fn, **kwargs)
        future: Future = Future()
        with self._lock:
            if self._closing:
                raise RuntimeError("cannot submit to a RayExecutor after shutdown")
            self._pending.append((future, fn, args))
            self._lock.notify_all()
        return future

    def _launch(self) -> list[Any]:
        """Start pending jobs up to the cap; the refs in flight (under the lock)."""
        while self._pending and len(self._running) < self._cap:
            future, fn, args = self._pending.popleft()
            if future.set_running_or_notify_cancel():
                self._running[self._job.remote(self._expected, fn, args)] = future
        return list(self._running)

    def _dispatch(self) -> None:
        """The dispatcher thread; should Ray itself fail (the cluster gone), every waiting
        future gets that error instead of waiting for ever."""
        try:
            self._dispatch_loop()
        except BaseException as exc:  # noqa: BLE001 - handed to every caller still waiting
            with self._lock:
                self._closing = True
                futures = [f for f, _, _ in self._pending] + list(self._running.values())
                self._pending.clear()
                self._running.clear()
            for future in futures:
                if not future.done():
                    if future.running() or future.set_running_or_notify_cancel():
                        future.set_exception(UserError(f"the Ray cluster failed: {_first_line(exc)}"))

    def _dispatch_loop(self) -> None:
        ray = self._ray
        while True:
            with self._lock:
                while not (self._pending or self._running or self._closing):
                    self._lock.wait()
                refs = self._launch()
                if not refs:
                    if self._closing:
                        return
                    continue
            done, _ = ray.wait(refs, num_returns=1, timeout=POLL_S, fetch_local=True)
            for ref in done:
                with self._lock:
                    future = self._running.pop(ref, None)
                if future is not None:
                    self._settle(ref, future)

    def _settle(self, ref: Any, future: Future) -> None:
        ray = self._ray
        try:
            value = ray.get(ref)
        except ray.exceptions.TaskCancelledError:
            future.set_exception(CancelledError())
        except ray.exceptions.RayTaskError as exc:
            future.set_exception(exc.cause if isinstance(exc.cause, BaseException) else exc)
        except ray.exceptions.RayError as exc:
            future.set_exception(WorkerLost(f"a job's Ray worker died {RETRIES + 1} times ({_first_line(exc)}); "
                                            "what finished before is stored; run the same command again"))
        except BaseException as exc:  # noqa: BLE001 - hand any failure to the waiting caller
            future.set_exception(exc)
        else:
            future.set_result(value)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop taking jobs; with ``cancel_futures`` drop the waiting ones and cancel those in
        flight; with ``wait`` return once the dispatcher is done."""
        with self._lock:
            self._closing = True
            if cancel_futures:
                while self._pending:
                    self._pending.popleft()[0].cancel()
                running, self._running = self._running, {}
                for ref, future in running.items():
                    with contextlib.suppress(Exception):
                        self._ray.cancel(ref)
                    future.set_exception(CancelledError())
            self._lock.notify_all()
        if wait:
            self._thread.join()

    def join(self) -> None:
        self._thread.join()


class _Unordered:
    """``imap_unordered``'s iterator over futures: :meth:`next` with a timeout, as a Pool's."""

    def __init__(self, futures: Iterable[Future]) -> None:
        self._pending = set(futures)

    def __iter__(self) -> _Unordered:
        return self

    def __next__(self) -> Any:
        return self.next()

    def next(self, timeout: float | None = None) -> Any:
        if not self._pending:
            raise StopIteration
        done, _ = wait(self._pending, timeout=timeout, return_when=FIRST_COMPLETED)
        if not done:
            raise mp.TimeoutError
        future = min(done, key=id)
        self._pending.discard(future)
        return future.result()


class RayPool:
    """The part of :class:`multiprocessing.pool.Pool` that collect uses, on :class:`RayExecutor`."""

    def __init__(self, workers: int, address: str | None = None) -> None:
        self._executor = RayExecutor(workers, address)
        self._max_workers = workers

    def imap_unordered(self, fn: Callable, jobs: Iterable, chunksize: int = 1) -> _Unordered:
        return _Unordered([self._executor.submit(fn, job) for job in jobs])

    def close(self) -> None:
        self._executor.shutdown(wait=False)

    def terminate(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)

    def join(self) -> None:
        self._executor.join()


def shutdown() -> None:
    """Disconnect this process from Ray (tests; the process's exit does it too)."""
    ray = import_ray()
    if ray.is_initialized():
        ray.shutdown()
    _session.update(key=None, nodes=[])
