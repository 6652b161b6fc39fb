"""Checks of an output file (``--out``) made before any work: a run must not replace a file
by accident, nor fail at its end on a folder it cannot write (with the errno text of a
temporary file's name)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

from hamcheck.errors import InputError


def check_out_file(
    out: str | os.PathLike,
    *,
    overwrite: bool = False,
    resume: bool | None = None,
    option: str = "--out",
) -> Path:
    """Refuse an ``out`` that is a directory, that exists (unless ``overwrite``, or ``resume``
    for commands that can continue it: pass ``resume`` as a bool there) or whose folder cannot
    be written."""
    path = Path(out)
    if resume and overwrite:
        raise InputError("--resume continues the file at --out, --overwrite replaces it: pass one")
    if path.is_dir():
        raise InputError(f"{option} {out} is a directory; give a file name")
    if resume and not path.exists():
        raise InputError(f"--resume: there is no checkpoint at {out} to continue")
    if path.exists() and not (overwrite or resume):
        flags = "--overwrite to replace it"
        if resume is not None:
            flags = f"--resume to continue it or {flags}"
        raise InputError(f"{option} {out} already exists; pass {flags}")
    check_writable_folder(path, option)
    return path


def check_writable_folder(path: str | os.PathLike, option: str = "--out") -> None:
    """The folder ``path`` goes into (or, as writers create missing folders, the nearest one
    that exists) must be a writable directory."""
    path = Path(path)
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        reason = os.strerror(errno.ENOTDIR)
    elif not os.access(folder, os.W_OK | os.X_OK):
        reason = os.strerror(errno.EACCES)
    else:
        return
    raise InputError(f"{option} {path}: {folder} is not writable: {reason}")
