"""Exceptions kbgrasp raises for problems a user can fix, and their one-line wording.

Every expected failure reaches the user as one line that names the file and the cause
(:func:`describe`); the command line prints it and exits with status 2. Paths are shown
with :func:`shown`, which never fails on a name that is not valid UTF-8.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path


class UserError(Exception):
    """Bad input from the user (a path, a file, an option); the CLI prints it in one line."""


# errno -> what the user reads; the disk-full and read-only wordings are the ones the
# knowledge base uses too, so one cause reads the same whichever file met it.
CAUSES = {
    errno.ENOSPC: "no space left on the device (disk full)",
    errno.EDQUOT: "disk quota exceeded (disk full for this user)",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENAMETOOLONG: "file name too long",
    errno.ENOENT: "no such file or directory",
    errno.ENOTDIR: "a part of the path is not a directory",
    errno.EISDIR: "is a directory",
    errno.ELOOP: "too many levels of symbolic links",
    errno.EEXIST: "already exists",
    errno.EFBIG: "file too large",
    errno.EIO: "input/output error (the device failed)",
    errno.EMFILE: "too many open files",
    errno.ENXIO: "no reader on the other end (a FIFO or device)",
}
MAX_SHOWN = 160  # characters of a path shown in a message; longer names are cut in the middle


def shown(path: str | os.PathLike | bytes | None) -> str:
    """``path`` as printable text: undecodable bytes as ``\\xNN``, very long names shortened."""
    if path is None:
        return "?"
    raw = os.fsencode(path) if not isinstance(path, bytes) else path
    text = raw.decode("utf-8", "backslashreplace")
    if len(text) > MAX_SHOWN:
        keep = MAX_SHOWN // 2 - 2
        text = f"{text[:keep]}...{text[-keep:]} ({len(raw)} bytes)"
    return text


def os_cause(exc: OSError) -> str:
    """The cause of an OS error in words (its errno's wording, else its own message)."""
    return CAUSES.get(exc.errno or 0, exc.strerror or type(exc).__name__)


def describe_os_error(exc: OSError, what: str | Path | None = None) -> str:
    """``"<file>: <cause>"`` for an OS error; ``what`` names the file if the error does not."""
    name = exc.filename if exc.filename is not None else what
    cause = os_cause(exc)
    return f"{shown(name)}: {cause}" if name is not None else cause


def describe(exc: BaseException) -> str | None:
    """The one line for an expected failure, or None if ``exc`` is not one (a bug)."""
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(exc, UserError | ValueError) and not isinstance(exc, UnicodeError):
        return str(exc)
    if isinstance(exc, BrokenProcessPool):  # the OOM killer or a kill from outside, not our bug
        return ("a worker process died (killed from outside, or out of memory); what was stored before is "
                "kept; run the command again, with fewer --workers if memory is short")
    if isinstance(exc, OSError) and (exc.filename is not None or exc.errno in CAUSES):
        return describe_os_error(exc)
    return None
