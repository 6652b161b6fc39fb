"""What scoring reads and checks: trajectory files (HDF5 in our schema, or ``.npz``) and the
pairing of trajectories with their arm and their reference.

Every problem with the input is an :class:`~hamcheck.errors.InputError` of one line naming
the file; an integer array is read as float64, with an :class:`IntegerArrayWarning` (the rule
of every reader: :mod:`hamcheck.data.io`).
"""

from __future__ import annotations

import math
import os
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.data import memory
from hamcheck.data.io import IntegerArrayWarning, integer_message
from hamcheck.errors import InputError
from hamcheck.types import Trajectories, _as_float_array, _check_dt, _check_finite

#: Relative tolerance on the reference's torques and dt agreeing with the trajectories'.
REFERENCE_RTOL = 1e-6
#: The arrays whose integer dtype :func:`read_with_arm` notes.
STATE_ARRAYS = ("q", "p", "qdot", "tau")


def note_integer_arrays(path: Any, dtypes: Mapping[str, Any]) -> None:
    """One :class:`IntegerArrayWarning` naming the arrays of ``dtypes`` (name -> dtype) that
    are integers (or booleans): they are scored as float64, so rounded angles or momenta score
    their rounding."""
    ints = {k: np.dtype(v) for k, v in dtypes.items() if np.dtype(v).kind in "biu"}
    if ints:
        warnings.warn(integer_message(path, ints, "the scores"), IntegerArrayWarning, stacklevel=3)


def hdf5_dtypes(path: Path) -> dict[str, Any]:
    """The stored dtypes of an HDF5 dataset's state arrays (those it has); {} if unreadable."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return {k: f[k].dtype for k in STATE_ARRAYS if isinstance(f.get(k), h5py.Dataset)}
    except (OSError, KeyError):
        return {}


def listed_indices(mask: np.ndarray) -> str:
    """The indices where ``mask`` is true, the first ten of them, for a one-line message."""
    rows = np.flatnonzero(mask)
    return ", ".join(map(str, rows[:10])) + (" ..." if rows.size > 10 else "")


def read_trajectories(path: str | os.PathLike, arm: Any = None) -> Trajectories:
    """Read trajectories from an HDF5 dataset (our schema) or an ``.npz`` archive.

    The format is told by content, not by suffix. An ``.npz`` holds ``q`` [N, T, d], ``tau``
    [N, T, d], ``dt`` (a scalar, seconds) and ``p`` [N, T, d] or, instead, ``qdot``, which is
    converted to p = M(q) q̇ with the Pinocchio oracle of ``arm`` (the one the trajectories
    belong to; their dof is checked against it first). ``arm`` None: the arm an HDF5 dataset
    records (:func:`read_with_arm`). Errors name the file.
    """
    return read_with_arm(path, arm)[0]


def read_with_arm(path: str | os.PathLike, arm: Any = None) -> tuple[Trajectories, Any]:
    """(trajectories, their arm): ``arm`` checked against the arm the file records by hash,
    or, when None, that recorded arm itself (an ``.npz`` records none: then pass one)."""
    import h5py

    from hamcheck.arms import load as load_arm
    from hamcheck.arms.record import resolve

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, not a trajectory file")
    if h5py.is_hdf5(path):
        from hamcheck.data import load

        with warnings.catch_warnings():  # noted below, in score's words
            warnings.simplefilter("ignore", IntegerArrayWarning)
            traj = load(path)
        note_integer_arrays(path, hdf5_dtypes(path))
        # a given arm is checked below (its dof first, then the record's hash)
        arm = resolve(traj.meta, None, str(path)) if arm is None else load_arm(arm)
    elif zipfile.is_zipfile(path):
        if arm is None:
            raise InputError(f"{path}: an .npz archive records no arm: pass --arm")
        arm = load_arm(arm)
        traj = read_npz(path, arm)
    else:
        raise InputError(f"{path}: neither an HDF5 dataset nor an .npz archive")
    check_arm(traj, arm, str(path))
    return traj, arm


def read_npz(path: Path, arm: Any) -> Trajectories:
    """The trajectories of an ``.npz`` archive of ``arm`` (:func:`read_trajectories`)."""
    try:
        with zipfile.ZipFile(path) as z:  # what the members unpack to, before any is read
            members = [(i.filename, i.file_size) for i in z.infolist()]
    except (OSError, zipfile.BadZipFile) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{path}: not a readable .npz archive ({reason})") from None
    listed = ", ".join(f"{name} {memory.size(n)}" for name, n in members)
    memory.check_read(sum(n for _, n in members), str(path), f"unpacked: {listed}")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{path}: not a readable .npz archive ({reason})") from None
    note_integer_arrays(path, {k: arrays[k].dtype for k in STATE_ARRAYS if k in arrays})
    missing = [k for k in ("q", "tau", "dt") if k not in arrays]
    if "p" not in arrays and "qdot" not in arrays:
        missing.append("p (or qdot)")
    if missing:
        found = ", ".join(sorted(arrays)) or "nothing"
        raise InputError(f"{path}: missing {', '.join(missing)} (found {found})")
    try:
        dt_arr = np.asarray(arrays["dt"])
        if dt_arr.size != 1:
            raise InputError(f"dt must be a scalar, got shape {dt_arr.shape}")
        dt = _check_dt(dt_arr.reshape(()).item())
        q = _as_float_array("q", arrays["q"], 3)
        tau = _as_float_array("tau", arrays["tau"], 3)
        _check_finite("q", q)
        if q.shape[2] != arm.dof:
            raise InputError(
                f"trajectories have {q.shape[2]} dof but arm {arm.name!r} has {arm.dof}"
            )
        qdot = None
        if "qdot" in arrays:
            qdot = _as_float_array("qdot", arrays["qdot"], 3)
            if qdot.shape != q.shape:
                raise InputError(f"qdot has shape {qdot.shape} but q has shape {q.shape}")
            _check_finite("qdot", qdot)
        if "p" in arrays:
            p = arrays["p"]
        else:
            from hamcheck.oracles import PinocchioHamiltonian

            p = PinocchioHamiltonian(arm).momentum(q, qdot)
        return Trajectories(q=q, p=p, tau=tau, dt=dt, qdot=qdot, meta={"source": str(path)})
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def check_arm(traj: Trajectories, arm: Any, where: str = "trajectories") -> None:
    """The trajectories must belong to ``arm``: dof, torque count, and the arm their meta
    records, if any, by hash (:func:`hamcheck.arms.record.check`)."""
    if traj.dof != arm.dof:
        raise InputError(
            f"{where}: trajectories have {traj.dof} dof but arm {arm.name!r} has {arm.dof}"
        )
    if traj.tau.shape[2] != arm.dof:
        raise InputError(
            f"{where}: tau has {traj.tau.shape[2]} components per step; arm {arm.name!r} "
            f"needs one generalised force per joint ({arm.dof})"
        )
    if traj.length < 2:
        raise InputError(f"{where}: trajectories need at least 2 steps to be scored")
    from hamcheck.arms.record import check

    check(traj.meta, arm, where)  # the arm the file records, by hash


def check_reference(traj: Trajectories, ref: Trajectories, where: str = "reference") -> None:
    """A reference must pair with the trajectories: same N, T, d, dt and torques."""
    if ref.q.shape != traj.q.shape:
        (n, t, d), (rn, rt, rd) = traj.q.shape, ref.q.shape
        raise InputError(
            f"{where}: has N={rn}, T={rt}, d={rd} but the trajectories have N={n}, T={t}, d={d}"
        )
    if not math.isclose(ref.dt, traj.dt, rel_tol=REFERENCE_RTOL):
        raise InputError(f"{where}: dt is {ref.dt:g} s but the trajectories' is {traj.dt:g} s")
    if ref.tau.shape != traj.tau.shape:
        raise InputError(f"{where}: tau has shape {ref.tau.shape}, trajectories {traj.tau.shape}")
    scale = max(float(np.abs(traj.tau).max(initial=0.0)), 1.0)
    diff = np.abs(ref.tau - traj.tau).max(axis=(1, 2))
    bad = diff > REFERENCE_RTOL * scale
    if bad.any():
        raise InputError(
            f"{where}: torques differ from the trajectories' in trajectories "
            f"[{listed_indices(bad)}] (max |Δτ| {diff.max():.3g}); a reference must be driven "
            "by the same torques"
        )
