"""Output files: one check made before any work starts, and one way to write a file.

:func:`check_output` refuses an output that cannot be written before a command spends
minutes of simulation on results it could not keep. It does not trust the mode bits
(``os.access`` says yes to root on a full disk): it creates, writes and syncs a probe
file in the target directory, and removes it.

:func:`write_atomic` writes a whole file or nothing: a temporary file made by
:mod:`tempfile` in the target directory (``O_EXCL``: a planted file or symlink of the
same name is never opened, and the name cannot be guessed), synced, then renamed over the
target with :func:`os.replace` (which replaces a symlink at the target, never the file it
points to). A device or FIFO (``/dev/stdout``, ``/dev/null``) is written in place, since
renaming over it would replace the device node.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from kbgrasp.errors import UserError, describe_os_error, os_cause, shown

PROBE_BYTES = 4096  # one page: a full disk refuses it, an empty file would still be created


def _parent(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _stat(path: Path, option: str) -> os.stat_result | None:
    """``os.stat`` of ``path``, None if it does not exist; other failures as UserError."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise UserError(f"{option} {describe_os_error(exc, path)}") from None


def check_output(path: Path | None, option: str, directory: bool = False) -> None:
    """Refuse an output path that cannot be written, before any work is done.

    A file's directory must exist and take a new file (probed for real); an existing
    device or FIFO must open for writing; a directory (``directory=True``) must be a
    writable directory, or not exist yet inside one. ``None`` (option not given) passes.

    Raises:
        UserError: naming the option, the path and what is wrong with it.
    """
    if path is None:
        return
    path = Path(path)
    st = _stat(path, option)
    if directory:
        if st is not None and not stat.S_ISDIR(st.st_mode):
            raise UserError(f"{option} {shown(path)} exists and is not a directory")
        target_dir = path if st is not None else _parent(path)
    else:
        if st is not None and stat.S_ISDIR(st.st_mode):
            raise UserError(f"{option} {shown(path)} is a directory")
        if st is not None and not stat.S_ISREG(st.st_mode):
            _probe_device(path, option)
            return
        target_dir = _parent(path)
    dst = _stat(target_dir, option)
    if dst is None:
        raise UserError(f"{option} {shown(path)}: directory {shown(target_dir)} does not exist")
    if not stat.S_ISDIR(dst.st_mode):
        raise UserError(f"{option} {shown(path)}: {shown(target_dir)} is not a directory")
    _probe_directory(target_dir, path, option)


def _probe_directory(directory: Path, path: Path, option: str) -> None:
    """Create, fill, sync and remove a temporary file in ``directory``."""
    try:
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".kbgrasp-probe-")
    except OSError as exc:
        raise UserError(f"{option} {shown(path)}: cannot create a file in {shown(directory)}: "
                        f"{os_cause(exc)}") from None
    try:
        try:
            os.write(fd, b"\0" * PROBE_BYTES)
            os.fsync(fd)
        except OSError as exc:
            raise UserError(f"{option} {shown(path)}: cannot write in {shown(directory)}: "
                            f"{os_cause(exc)}") from None
    finally:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(probe)
    if len(os.fsencode(path.name)) > _name_max(directory):
        raise UserError(f"{option} {shown(path)}: file name too long (at most {_name_max(directory)} bytes here)")


def _name_max(directory: Path) -> int:
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def _probe_device(path: Path, option: str) -> None:
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise UserError(f"{option} {describe_os_error(exc, path)}") from None
    os.close(fd)


_UMASK: list[int] = []


def umask() -> int:
    """The process umask (read once; setting and restoring it is the only portable way)."""
    if not _UMASK:
        mask = os.umask(0o022)
        os.umask(mask)
        _UMASK.append(mask)
    return _UMASK[0]


def _is_special(path: Path) -> bool:
    try:
        st = os.stat(path)
    except OSError:
        return False
    return not stat.S_ISREG(st.st_mode) and not stat.S_ISDIR(st.st_mode)


@contextlib.contextmanager
def temporary_beside(path: Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A new, empty, uniquely named file in ``path``'s directory (created with ``O_EXCL``),
    removed on exit unless it was renamed away. For writers that open a path themselves."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=_parent(path), prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_atomic(path: Path, data: bytes, what: str | None = None) -> None:
    """Write ``data`` to ``path`` whole or not at all (see the module docstring).

    Raises:
        UserError: naming ``what`` (e.g. ``--json``) and the path, with the cause
            (disk full, read-only, ...); the old file, if any, is left as it was.
    """
    path = Path(path)
    label = f"{what} " if what else ""
    try:
        if _is_special(path):
            with open(path, "wb") as f:
                f.write(data)
            return
        fd, name = tempfile.mkstemp(dir=_parent(path), prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fchmod(f.fileno(), 0o666 & ~umask())
                os.fsync(f.fileno())
            os.replace(name, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(name)
            raise
    except OSError as exc:
        raise UserError(f"cannot write {label}{describe_os_error(exc, path)}") from None


def write_json(path: Path, value: Any, what: str | None = None, indent: int | None = 2) -> None:
    """``value`` as JSON (plus a newline) into ``path``, atomically (:func:`write_atomic`)."""
    write_atomic(path, (json.dumps(value, indent=indent) + "\n").encode(), what)
