"""The ``kbgrasp`` command line: one entry point, one module per subcommand.

Each module in :data:`SUBCOMMANDS` defines ``register(subparsers)``, which adds its
parser and sets ``func`` (called with the parsed namespace, returns an exit status).

:func:`main` is the one error boundary of every command:

* an expected failure (bad input, a file that is not ours, damaged, locked or read-only,
  a full disk, a name too long, ...: :func:`kbgrasp.errors.describe`) is one line naming
  the file and the cause, exit status 2;
* anything else is a bug: one line with the path of a log file holding the full
  traceback (:func:`crash_log`, under the user's cache folder), exit status 1;
* SIGINT and SIGTERM end the run at its next trial boundary (:mod:`kbgrasp.interrupt`),
  exit status 130 or 143, after what was finished is stored.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path

from kbgrasp import __version__, interrupt
from kbgrasp.errors import describe

# Subcommand modules under kbgrasp.cli, in the order ``--help`` lists them.
SUBCOMMANDS: tuple[str, ...] = ("smoke", "collect", "export", "build", "replay", "evaluate", "demo", "knife",
                                 "reproduce", "kb")


class OneLineErrorParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (and exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="kbgrasp",
        description=(
            "Task-oriented knife grasping in MuJoCo with a dynamic self-organizing network: "
            "collect grasps, build a codebook, grasp novel knives."
        ),
    )
    parser.add_argument("--version", action="version", version=f"kbgrasp {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineErrorParser)
    for name in SUBCOMMANDS:
        importlib.import_module(f"kbgrasp.cli.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    _printable_streams()
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    with interrupt.handle_signals():
        return run_command(args, list(sys.argv[1:] if argv is None else argv))


def run_command(args: argparse.Namespace, argv: list[str]) -> int:
    """Run ``args.func`` inside the error boundary; returns the exit status."""
    from kbgrasp.cli.options import check_workers

    prog = " ".join(["kbgrasp", args.command] + ([args.kb_command] if getattr(args, "kb_command", None) else []))
    try:
        check_workers(args)
        status = int(args.func(args) or 0)
        return interrupt.status(status) if status == 130 else status
    except SystemExit:
        raise
    except interrupt.Interrupted as exc:
        detail = f": {exc}" if str(exc) else ""
        _say(f"{prog}: interrupted ({exc.signal_name}){detail}")
        return exc.status
    except KeyboardInterrupt:  # a SIGINT before the handlers were in place
        _say(f"{prog}: interrupted (SIGINT)")
        return 130
    except BrokenPipeError:
        _silence_stdout()  # the reader went away (`| head`): no message, no traceback
        return 1
    except BaseException as exc:  # noqa: BLE001 - the boundary: every failure ends here as one line
        message = describe(exc)
        if message is not None:
            _say(f"{prog}: error: {message}")
            return 2
        if interrupt.requested() is not None:  # e.g. a pool whose workers the same signal ended
            _say(f"{prog}: interrupted ({interrupt.Interrupted('', interrupt.requested()).signal_name})")
            return interrupt.status()
        return _report_bug(prog, argv, exc)


def _report_bug(prog: str, argv: list[str], exc: BaseException) -> int:
    text = "".join(traceback.format_exception(exc))
    summary = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"[:200]
    try:
        log = crash_log(prog, argv, text)
    except OSError as log_error:
        _say(f"{prog}: internal error ({summary}); could not write a log ({log_error}), so the traceback "
             f"follows; please report it")
        sys.stderr.write(text)
        return 1
    _say(f"{prog}: internal error ({summary}); this is a bug in kbgrasp, please report it with the "
         f"traceback in {log}")
    return 1


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/kbgrasp``, or ``~/.cache/kbgrasp`` (the XDG default)."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    root = Path(base) if base and os.path.isabs(base) else Path.home() / ".cache"
    return root / "kbgrasp"


def crash_log(prog: str, argv: list[str], text: str) -> Path:
    """Write the traceback of a crash into a new file under :func:`cache_dir`; its path."""
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = directory / f"crash-{stamp}-{os.getpid()}.log"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with os.fdopen(fd, "w", encoding="utf-8", errors="backslashreplace") as f:
        f.write(f"{prog} (kbgrasp {__version__}, Python {sys.version.split()[0]}) at {stamp}\n")
        f.write(f"arguments: {argv!r}\ncwd: {os.getcwd()!r}\n\n{text}")
    return path


def _say(line: str) -> None:
    with contextlib.suppress(OSError):
        print(line, file=sys.stderr, flush=True)


def _printable_streams() -> None:
    """Never fail on printing a path that is not valid UTF-8 (shown as ``\\udcNN``)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, ValueError, OSError):
            stream.reconfigure(errors="backslashreplace")


def _silence_stdout() -> None:
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":
    sys.exit(main())
