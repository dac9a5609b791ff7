"""Worker processes for the simulation commands (collect, replay, evaluate).

Workers are *spawned* (no forked MuJoCo or thread state), ignore Ctrl-C (the main
process handles it and terminates the pool), run BLAS single-threaded (one trial per
core), and leave as soon as the main process is gone (kill -9).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor

SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
PARENT_POLL_S = 0.5  # [s] how often a worker checks that the main process is alive


def init_worker(parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(parent_pid,), daemon=True).start()


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def single_threaded_env() -> None:
    """Make spawned workers inherit single-threaded BLAS/OpenMP settings."""
    for name in SINGLE_THREAD_ENV:
        os.environ.setdefault(name, "1")


def spawn_pool(workers: int) -> mp.pool.Pool:
    single_threaded_env()
    return mp.get_context("spawn").Pool(workers, initializer=init_worker, initargs=(os.getpid(),))


def spawn_executor(workers: int) -> ProcessPoolExecutor:
    single_threaded_env()
    return ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=init_worker,
                               initargs=(os.getpid(),))
