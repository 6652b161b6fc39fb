"""Files and provenance on the ground floor: an output checked before the work, atomic writes,
hashes (of files and of training data), versions, strict JSON.

An output (``--out``) is checked before any work (:func:`check_out_file`,
:func:`check_writable_folder`): a run must not replace a file by accident, nor fail at its end
on a folder it cannot write, with an error naming a temporary file. Every file hamcheck writes
for a user then goes through :func:`atomic_path` (or the text / bytes / JSON helpers built on
it), so every writer gives the same guarantee: the data is written to a temporary file of a
unique name in the target's folder, flushed to disk (``fsync``), and renamed over the target
in one step. An interrupted write (KeyboardInterrupt included) removes the temporary file and
leaves an existing target untouched, and two writers never share a temporary name.

This module imports nothing from hamcheck but the errors, so every layer may use it (numpy
only inside the function that hashes arrays).
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import platform
import uuid
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError

#: Distributions whose versions a run records (the ones installed).
RECORDED_DISTRIBUTIONS = ("numpy", "scipy", "mujoco", "pin", "torch")


# --- output checks --------------------------------------------------------------------------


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


# --- atomic writes --------------------------------------------------------------------------


def temporary_name(path: Path, suffix: str = "") -> Path:
    """A hidden, unique name beside ``path`` (``suffix`` for writers that insist on one, such as
    ``numpy.savez``'s ``.npz``)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp{suffix}")


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a closed file's data to disk (for files a library wrote: h5py, torch, numpy)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def check_file_target(path: str | os.PathLike, *, make_parents: bool = False) -> Path:
    """``path`` as a Path once it can take a file: not a directory, and its folder exists (or
    is created with ``make_parents``); an :class:`InputError` of one line otherwise."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a directory; give a file name such as {path / 'out'}")
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    elif not path.parent.exists():
        raise InputError(f"{path}: directory {path.parent} does not exist")
    return path


@contextmanager
def atomic_path(
    path: str | os.PathLike, *, suffix: str = "", make_parents: bool = False
) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s content to; on a clean exit it is fsynced
    and renamed over ``path``, on any exception it is removed."""
    target = check_file_target(path, make_parents=make_parents)
    tmp = temporary_name(target, suffix)
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, make_parents: bool = False) -> Path:
    with atomic_path(path, make_parents=make_parents) as tmp:
        with open(tmp, "xb") as f:
            f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, *, make_parents: bool = False) -> Path:
    """``text`` as UTF-8, newlines as given (CSV writers pass their own)."""
    with atomic_path(path, make_parents=make_parents) as tmp:
        with open(tmp, "x", encoding="utf-8", newline="") as f:
            f.write(text)
    return Path(path)


def json_text(data: Any) -> str:
    """Strict JSON (NaN and infinities as null, see :func:`jsonable`), indented, one newline."""
    return json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n"


def atomic_write_json(path: str | os.PathLike, data: Any, *, make_parents: bool = False) -> Path:
    return atomic_write_text(path, json_text(data), make_parents=make_parents)


# --- hashes ---------------------------------------------------------------------------------


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def data_sha256(traj: Any) -> str:
    """Hex sha256 of the arrays a model is trained on (q, p, τ as float64, then dt): the
    data's identity, whatever file held it."""
    import numpy as np

    h = hashlib.sha256()
    for x in (traj.q, traj.p, traj.tau):
        h.update(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    h.update(repr(float(traj.dt)).encode())
    return h.hexdigest()


#: Trajectories whose hash a training record keeps beside the whole set's: where a model's
#: data came from is then checked by re-simulating only the rounds they need
#: (``hamcheck.data.simulate(..., head=)``).
HEAD_TRAJECTORIES = 50


def data_head_sha256(traj: Any, k: int = HEAD_TRAJECTORIES) -> dict[str, Any]:
    """``{"n": k, "sha256": ...}``: :func:`data_sha256` of the first ``k`` trajectories."""
    k = min(int(k), traj.n)
    return {"n": k, "sha256": data_sha256(traj.select(slice(0, k)))}


# --- JSON -----------------------------------------------------------------------------------


def jsonable(obj: Any) -> Any:
    """``obj`` with what JSON cannot hold made plain: mapping keys as strings, tuples as
    lists, paths as strings, numpy scalars as Python numbers, and NaN / infinities as None."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    item = getattr(obj, "item", None)
    if callable(item) and type(obj).__module__ == "numpy" and getattr(obj, "ndim", 1) == 0:
        obj = item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# --- provenance -----------------------------------------------------------------------------


def hamcheck_version() -> str:
    import hamcheck

    return hamcheck.__version__


def versions(distributions: Iterable[str] = RECORDED_DISTRIBUTIONS) -> dict[str, str]:
    """hamcheck's and Python's versions, and those of the ``distributions`` installed."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"hamcheck": hamcheck_version(), "python": platform.python_version()}
    for dist in distributions:
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            pass
    return out


def machine() -> dict[str, Any]:
    """The machine a number was measured on: CPU count, processor, Python, platform."""
    return {
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
