"""Output paths: one check, made before any work starts, for every command's outputs."""

from __future__ import annotations

import os
from pathlib import Path

from kbgrasp.errors import UserError


def check_output(path: Path | None, option: str, directory: bool = False) -> None:
    """Refuse an output path that cannot be written, before any work is done.

    A file's directory must exist and be writable; a directory (``directory=True``) must be
    a writable directory, or not exist yet inside one. ``None`` (option not given) passes.

    Raises:
        UserError: naming the option, the path and what is wrong with it.
    """
    if path is None:
        return
    path = Path(path)
    if directory:
        if path.exists() and not path.is_dir():
            raise UserError(f"{option} {path} is not a directory")
        parent = path if path.exists() else (path.parent if str(path.parent) else Path("."))
    else:
        if path.is_dir():
            raise UserError(f"{option} {path} is a directory")
        parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"{option} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{option} {path}: directory {parent} is not writable")
