"""Shared fixtures: MUJOCO_GL for headless runs; :func:`require` for what a machine may lack."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


def count_candidates(db) -> int:
    """Candidates in a knowledge base as another process sees it now (0 while it cannot be read)."""
    import sqlite3

    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return conn.execute("SELECT COUNT(*) FROM candidates").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.Error:
        return 0


def require(available: bool, what: str) -> None:
    """Skip a test that needs ``what`` on a machine without it, but fail in CI (``CI`` set,
    as .ci/run does), where everything it needs is installed: in CI nothing skips."""
    if available:
        return
    if os.environ.get("CI"):
        pytest.fail(f"CI: {what} is missing; .ci/run installs it")
    pytest.skip(f"{what} is missing")


@pytest.fixture(scope="session")
def tiny_kb(tmp_path_factory):
    """A small real knowledge base, collected and built once per session (train-3 at yaws 0
    and 90, delivery: 2 slots), the one benchmarks/reliability.py starts every case from.
    Copy it before changing it."""
    import sys
    from pathlib import Path

    from kbgrasp.cli import main

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import reliability

    db = tmp_path_factory.mktemp("tiny_kb") / "kb.sqlite"
    assert main(["collect", "--db", str(db), *reliability.BASE_COLLECT]) == 0
    assert main(["build", "--db", str(db)]) == 0
    return db
