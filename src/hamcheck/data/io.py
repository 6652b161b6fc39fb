"""HDF5 dataset files: :func:`save` and :func:`load` of :class:`~hamcheck.Trajectories`.

The schema is documented in ``docs/data-format.md``. In short: root attributes ``format``,
``format_version``, ``hamcheck_version``, ``dt`` and ``meta_json``; float64 datasets ``q``,
``p``, ``tau`` (and optional ``qdot`` and ``f_arm``, the arm's own force; a file without
``f_arm`` reads as f_arm = 0) shaped [N, T, d]; numpy arrays from ``meta`` under the
group ``meta/`` (nested dicts as sub-groups), everything else of ``meta`` in ``meta_json``.

Writing is atomic (:func:`hamcheck.files.atomic_path`: temporary file, fsync, rename); every
problem found while reading is an :class:`~hamcheck.errors.InputError` of one line that names
the file. Before anything is read, every dataset's declared shape is checked against what the
file stores (a chunk never written reads as the fill value, not data) and what is to be read
against the free memory (:mod:`hamcheck.data.memory`). Integer state arrays are read as
float64 with one :class:`IntegerArrayWarning`.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.data import memory
from hamcheck.errors import InputError
from hamcheck.files import atomic_path, hamcheck_version
from hamcheck.types import Trajectories

FORMAT = "hamcheck-trajectories"
FORMAT_VERSION = 1
STATE_ARRAYS = ("q", "p", "tau")
OPTIONAL_ARRAYS = ("qdot", "f_arm")
META_GROUP = "meta"
META_JSON_ATTR = "meta_json"

# gzip 4 + shuffle: 0.75x the raw size of simulated float64 data (see docs/data-format.md for
# the measurement); gzip is in every HDF5 build, so any reader works.
_COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
_MAX_CHUNK_BYTES = 1 << 20
_ARRAY_KINDS = "biufc"  # bool, ints, floats, complex: what HDF5 stores exactly
#: Bytes read at a time into the float64 arrays: bounds the type conversion's buffers.
_READ_BLOCK_BYTES = 64 << 20
#: Where HDF5 cannot count a dataset's chunks: deflate compresses at most about 1032:1.
_MAX_RATIO = 1100


class IntegerArrayWarning(UserWarning):
    """A trajectory file holds integer arrays: read as float64, but most likely rounded."""


def save(traj: Trajectories, path: str | os.PathLike, *, compress: bool = True) -> Path:
    """Write ``traj`` to the HDF5 file ``path`` atomically; returns the path.

    Parent directories are created. The file appears complete or not at all: it is written to
    a temporary file beside the target, flushed and fsynced, then renamed over it; on any
    exception (KeyboardInterrupt included) the temporary file is removed and an existing
    target is left untouched. ``compress=False`` skips gzip (larger files, faster writes).
    """
    import h5py

    if not isinstance(traj, Trajectories):
        raise InputError(f"save() needs a Trajectories, got {type(traj).__name__}")
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a directory; give a file name such as {path / 'data.h5'}")
    meta_json, meta_arrays = encode_meta(traj.meta)  # bad meta fails before any file exists
    with atomic_path(path, make_parents=True) as tmp, h5py.File(tmp, "w-") as f:
        _write(f, traj, meta_json, meta_arrays, compress)
        f.flush()
    return path


def load(
    path: str | os.PathLike, *, length: int | None = None, n: int | None = None
) -> Trajectories:
    """Read a file written by :func:`save`; ``length`` reads only the first steps, ``n`` only
    the first trajectories (all of them where the file has fewer).

    Raises :class:`InputError` naming the file for: a missing file, a file that is not
    (or no longer, e.g. truncated) readable HDF5, a file of another format or a newer
    ``format_version``, missing datasets, wrong shapes and non-finite values.
    """
    import h5py

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, not an HDF5 file")
    if not h5py.is_hdf5(path):
        raise InputError(f"{path}: not an HDF5 file")
    try:
        with h5py.File(path, "r") as f:
            check_stored(f, path)
            return _read(f, path, length, n)
    except InputError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError, TypeError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(
            f"{path}: unreadable HDF5 data, the file may be truncated or corrupt ({reason})"
        ) from None


def declared(path: str | os.PathLike) -> tuple[int, int, int] | None:
    """(N, T, d) that the file's ``q`` declares, its datasets checked against what the file
    stores (:func:`check_stored`), all before any array is read; None where the file is not
    one :func:`load` would read that far (it says why)."""
    import h5py

    path = Path(path)
    if not path.is_file() or not h5py.is_hdf5(path):
        return None
    try:
        with h5py.File(path, "r") as f:
            check_stored(f, path)
            q = f.get("q")
            if not isinstance(q, h5py.Dataset) or q.ndim != 3:
                return None
            n, t, d = (int(x) for x in q.shape)
            return n, t, d
    except InputError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError, TypeError):
        return None


def check_stored(f: Any, path: Any) -> None:
    """Refuse a dataset of ``f`` that declares more than the file stores, in one line naming
    it: a chunked one with chunks never written (they read as the fill value: a file of a
    few kB can declare terabytes of zeros), a contiguous one with fewer bytes than its shape."""
    import h5py

    found: list[tuple[str, Any]] = []
    f.visititems(
        lambda name, item: found.append((name, item)) if isinstance(item, h5py.Dataset) else None
    )
    for name, ds in found:
        declared_bytes = int(ds.size) * ds.dtype.itemsize
        if declared_bytes == 0:
            continue
        stored = int(ds.id.get_storage_size())
        if ds.chunks is not None:
            expected = math.prod(-(-n // c) for n, c in zip(ds.shape, ds.chunks, strict=True))
            try:
                written = int(ds.id.get_num_chunks())
            except (AttributeError, RuntimeError, ValueError):  # an HDF5 without the count
                written = expected if stored * _MAX_RATIO >= declared_bytes else 0
            if written >= expected:
                continue
            what = f"{written} of {expected} chunks written"
        elif stored >= declared_bytes:
            continue
        else:
            what = "not written"
        raise InputError(
            f"{path}: dataset {name!r} declares shape {tuple(ds.shape)} "
            f"({memory.size(declared_bytes)} of {ds.dtype}) but stores {stored:,} bytes "
            f"({what}): the rest would read as fill values, not data; write the arrays whole"
        )


def _check_memory(f: Any, path: Any, first: slice, rows: slice) -> None:
    """Refuse to read more than the free memory: the state arrays as float64, their ``first``
    trajectories and ``rows`` of them, and the ``meta/`` arrays."""
    import h5py

    need, shapes = 0, []
    for name in STATE_ARRAYS + OPTIONAL_ARRAYS:
        ds = f.get(name)
        if isinstance(ds, h5py.Dataset) and ds.ndim == 3:
            n, t, d = ds.shape
            n = n if first.stop is None else min(n, first.stop)
            t = t if rows.stop is None else min(t, rows.stop)
            need += n * t * d * 8
            shapes.append(f"{name} [{n}, {t}, {d}]")
    group = f.get(META_GROUP)
    if isinstance(group, h5py.Group):
        sizes: list[int] = []
        group.visititems(
            lambda _, item: (
                sizes.append(int(item.size) * item.dtype.itemsize)
                if isinstance(item, h5py.Dataset)
                else None
            )
        )
        need += sum(sizes)
    memory.check_read(need, str(path), ", ".join(shapes) + " as float64" if shapes else "meta")


# --- writing --------------------------------------------------------------------------------


def _write(f, traj, meta_json, meta_arrays, compress):
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["hamcheck_version"] = hamcheck_version()
    f.attrs["dt"] = float(traj.dt)
    f.attrs[META_JSON_ATTR] = meta_json
    for name in STATE_ARRAYS + OPTIONAL_ARRAYS:
        data = getattr(traj, name)
        if data is None:
            continue
        if data.size and compress:
            _write_compressed(f, name, np.ascontiguousarray(data, dtype=np.float64))
        elif data.size:  # HDF5 cannot chunk (nor so compress) an empty dataset
            f.create_dataset(name, data=data, dtype=np.float64, chunks=_chunks(data.shape))
        else:
            f.create_dataset(name, data=data, dtype=np.float64)
    group = f.create_group(META_GROUP)
    for key_path, array in meta_arrays.items():
        group.create_dataset(key_path, data=array)  # intermediate groups are created


def _write_compressed(f, name: str, data: np.ndarray) -> None:
    """A gzip + shuffle dataset whose chunks are compressed on every core at once.

    HDF5 runs its filters on one chunk at a time, on one core. Here each chunk goes through
    the same two filters in a thread pool (zlib releases the GIL): the shuffle filter's byte
    transposition in numpy, then zlib at the same level; the results are written as they are
    (``write_direct_chunk``). The file is the same HDF5 dataset, with the same filters, that
    any reader decodes; tests/test_io.py checks it reads back bit for bit."""
    import itertools
    import zlib
    from concurrent.futures import ThreadPoolExecutor

    chunks = _chunks(data.shape)
    dset = f.create_dataset(name, shape=data.shape, dtype=np.float64, chunks=chunks, **_COMPRESSION)
    level = int(_COMPRESSION["compression_opts"])
    offsets = list(
        itertools.product(*(range(0, n, c) for n, c in zip(data.shape, chunks, strict=True)))
    )

    def compress(offset: tuple[int, ...]) -> bytes:
        part = data[tuple(slice(o, o + c) for o, c in zip(offset, chunks, strict=True))]
        if part.shape != chunks:  # an edge chunk is stored whole: pad it as HDF5 would
            block = np.zeros(chunks)
            block[tuple(slice(0, k) for k in part.shape)] = part
            part = block
        shuffled = np.ascontiguousarray(part).view(np.uint8).reshape(-1, 8).T.tobytes()
        return zlib.compress(shuffled, level)

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        for start in range(0, len(offsets), 256):  # bounded: a few MB in flight at a time
            batch = offsets[start : start + 256]
            for offset, chunk in zip(batch, pool.map(compress, batch), strict=True):
                dset.id.write_direct_chunk(offset, chunk)


def _chunks(shape):
    # one trajectory per chunk: reading or windowing one trajectory touches one chunk
    _, t, d = shape
    return (1, max(1, min(t, _MAX_CHUNK_BYTES // (8 * d))), d)


def encode_meta(meta: Mapping[str, Any]) -> tuple[str, dict[str, np.ndarray]]:
    """Split ``meta`` into a JSON string and ``{"a/b/c": array}`` for the ``meta/`` group.

    Dicts nest (keys must be non-empty strings without "/"); numpy arrays of bool, int, float
    or complex dtype go to datasets; JSON values (str, int, float, bool, None, lists) go to the
    JSON string, tuples as lists and numpy scalars as Python scalars. Anything else is an
    :class:`InputError` naming the key.
    """
    arrays: dict[str, np.ndarray] = {}
    tree = _encode_dict(meta, "", arrays)
    return json.dumps(tree, ensure_ascii=False, allow_nan=True), arrays


def _encode_dict(d, prefix, arrays):
    out = {}
    for key, value in d.items():
        where = f"meta[{prefix + str(key)!r}]"
        if not isinstance(key, str) or not key or "/" in key or key == ".":
            raise InputError(f"{where}: keys must be non-empty strings without '/'")
        if isinstance(value, np.ndarray):
            if value.dtype.kind not in _ARRAY_KINDS:
                raise InputError(f"{where}: cannot store arrays of dtype {value.dtype}")
            arrays[prefix + key] = value
        elif isinstance(value, Mapping):
            out[key] = _encode_dict(value, f"{prefix}{key}/", arrays)
        else:
            out[key] = _plain(value, where)
    return out


def _plain(value, where):
    if value is None or isinstance(value, str | bool | int | float):
        return value
    if isinstance(value, np.generic) and value.dtype.kind in "biuf":
        return value.item()
    if isinstance(value, list | tuple):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    what = "a numpy array inside a list (use a dict)" if isinstance(value, np.ndarray) else None
    raise InputError(f"{where}: cannot store {what or type(value).__name__} in a dataset file")


# --- reading --------------------------------------------------------------------------------


def _read(f, path, length, n):
    fmt = f.attrs.get("format")
    if fmt != FORMAT:
        found = "no format attribute" if fmt is None else f"format attribute {fmt!r}"
        raise InputError(f"{path}: not a hamcheck trajectories file ({found})")
    version = f.attrs.get("format_version")
    if not isinstance(version, int | np.integer) or version < 1:
        raise InputError(f"{path}: invalid format_version {version!r}")
    if version > FORMAT_VERSION:
        raise InputError(
            f"{path}: written in format_version {int(version)} by a newer hamcheck; this "
            f"version reads up to {FORMAT_VERSION}: upgrade hamcheck"
        )
    if "dt" not in f.attrs:
        raise InputError(f"{path}: missing the dt attribute")
    rows = slice(None) if length is None else slice(0, _check_length(length, path))
    first = slice(None) if n is None else slice(0, _check_length(n, path, "n"))
    _check_memory(f, path, first, rows)
    arrays, integers = {}, {}
    for name in STATE_ARRAYS + OPTIONAL_ARRAYS:
        if name not in f:
            if name in OPTIONAL_ARRAYS:
                continue
            raise InputError(f"{path}: missing dataset {name!r}")
        arrays[name] = _read_state(f[name], name, path, first, rows)
        if f[name].dtype.kind in "iu":
            integers[name] = f[name].dtype
    if integers:
        warnings.warn(integer_message(path, integers), IntegerArrayWarning, stacklevel=3)
    meta = _decode_meta(f, path)
    try:
        return Trajectories(dt=f.attrs["dt"], meta=meta, **arrays)
    except InputError as exc:  # wrong shapes, NaNs, bad dt: say which file
        raise InputError(f"{path}: {exc}") from None


def _check_length(length, path, what="length"):
    if not isinstance(length, int | np.integer) or length < 1:
        raise InputError(f"{path}: {what} must be a positive integer, got {length!r}")
    return int(length)


def _read_state(ds, name, path, first, rows):
    import h5py

    if not isinstance(ds, h5py.Dataset):
        raise InputError(f"{path}: {name!r} is a group, expected a dataset")
    if ds.dtype.kind not in "iuf":
        raise InputError(f"{path}: dataset {name!r} has non-numeric dtype {ds.dtype}")
    if ds.ndim != 3:
        raise InputError(f"{path}: dataset {name!r} has shape {ds.shape}, expected [N, T, d]")
    if rows.stop is not None and rows.stop > ds.shape[1]:
        raise InputError(f"{path}: asked for {rows.stop} steps but {name!r} has {ds.shape[1]}")
    n, t, d = ds.shape
    n = n if first.stop is None else min(n, first.stop)
    t = t if rows.stop is None else rows.stop
    out = np.empty((n, t, d), dtype=np.float64)
    if out.size == 0:
        return out
    # Straight into the float64 array, some trajectories at a time: an integer dataset is
    # converted block by block, never held twice.
    step = max(1, _READ_BLOCK_BYTES // max(1, t * d * 8))
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        ds.read_direct(out, np.s_[lo:hi, 0:t], np.s_[lo:hi])
    return out


def integer_message(path: Any, dtypes: Mapping[str, Any], results: str = "the results") -> str:
    """The one line that notes integer arrays (name -> dtype) read as float64."""
    listed = ", ".join(f"{k} ({np.dtype(v)})" for k, v in dtypes.items())
    verb = "is an integer array" if len(dtypes) == 1 else "are integer arrays"
    return (
        f"{path}: {listed} {verb}, read as float64; if the values were rounded, {results} "
        "measure the rounding (save float arrays)"
    )


def _decode_meta(f, path):
    import h5py

    try:
        meta = json.loads(f.attrs.get(META_JSON_ATTR, "{}"))
    except (TypeError, ValueError):
        raise InputError(f"{path}: the {META_JSON_ATTR} attribute is not valid JSON") from None
    if not isinstance(meta, dict):
        raise InputError(f"{path}: the {META_JSON_ATTR} attribute is not a JSON object")
    group = f.get(META_GROUP)
    if isinstance(group, h5py.Group):
        _merge_arrays(group, meta)
    return meta


def _merge_arrays(group, into):
    import h5py

    for key, item in group.items():
        if isinstance(item, h5py.Group):
            _merge_arrays(item, into.setdefault(key, {}))
        else:
            into[key] = np.asarray(item[()])  # [()] gives a numpy scalar for 0-d: keep arrays
