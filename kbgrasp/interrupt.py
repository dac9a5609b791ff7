"""Ending a run cleanly on SIGINT (Ctrl-C) or SIGTERM.

The command line installs the handlers (:func:`handle_signals`) around every command.
Code that has boundaries of its own (between trials, slots or replay rounds) runs inside
:func:`at_boundaries`: there the first signal only sets a flag, which the loops read
(:func:`requested`, :func:`check`) at their next boundary, so what is finished is stored
and nothing is cut in half. Anywhere else, and at a second signal, the signal raises
:class:`Interrupted` at once: a ``KeyboardInterrupt``, so open transactions roll back and
``finally`` blocks run.

Worker processes never see these handlers: they ignore SIGINT and leave when the main
process is gone (:mod:`kbgrasp.workers`).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal; ``str(exc)`` says what was kept, if anything."""

    def __init__(self, message: str = "", signum: int = signal.SIGINT) -> None:
        super().__init__(message)
        self.signum = signum

    @property
    def status(self) -> int:
        """The shell's exit status for death by this signal: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + int(self.signum)

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name


_state = {"signum": None, "deferred": 0}


def requested() -> int | None:
    """The signal number that asked this process to stop, or None."""
    return _state["signum"]


def check(message: str = "") -> None:
    """Raise :class:`Interrupted` if a stop was requested (call at a boundary)."""
    signum = _state["signum"]
    if signum is not None:
        raise Interrupted(message, signum)


def status(default: int = 130) -> int:
    """128 + the requested signal, or ``default`` if none was received."""
    signum = _state["signum"]
    return default if signum is None else 128 + int(signum)


@contextlib.contextmanager
def at_boundaries() -> Iterator[None]:
    """Within this block the first signal sets the flag instead of raising."""
    _state["deferred"] += 1
    try:
        yield
    finally:
        _state["deferred"] -= 1


def _handler(signum: int, _frame: object) -> None:
    first = _state["signum"] is None
    if first:
        _state["signum"] = signum
    if not first or _state["deferred"] == 0:
        raise Interrupted("", signum)


@contextlib.contextmanager
def handle_signals() -> Iterator[None]:
    """Install the SIGINT/SIGTERM handlers for one command, and restore the old ones after.

    Outside the main thread (a command run from a thread) nothing is installed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    _state.update(signum=None, deferred=0)
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _state.update(signum=None, deferred=0)
