"""Score trajectories someone else generated: accuracy against MuJoCo, physical consistency.

A layer above :mod:`hamcheck.metrics` and :mod:`hamcheck.oracles` (the eval pipeline and
``hamcheck score`` both call it)::

    from hamcheck.scoring import read_trajectories, score

    traj = read_trajectories("generated.npz", arm="2dof")  # .h5 (our schema) or .npz
    result = score(traj, "2dof")                            # MuJoCo reference rolled out here
    result.values["hamres_oracle_robust"]                   # [N]
    result.summary()                                        # {metric: {median, p25, ...}}
    result.write_csv("metrics.csv")                         # atomic

Per trajectory (see docs/scoring.md), the ``"score"`` columns of the metrics catalog
(:mod:`hamcheck.metrics.catalog`, plugin metrics included): ``rmse_q, rmse_p, nmse_q,
nmse_p`` against the reference; ``hamres, hamres_robust`` under the chosen Hamiltonian;
``hamres_oracle_robust`` (robust HamRes under the Pinocchio oracle, whatever the chosen
Hamiltonian); ``power_residual`` and
``energy_drift`` under the Pinocchio oracle (``energy_drift`` is NaN for forced trajectories).
Every problem with the input is an :class:`~hamcheck.errors.InputError` of one line.
"""

from __future__ import annotations

import csv
import io
import math
import os
import warnings
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.files import atomic_write_text, jsonable
from hamcheck.metrics.catalog import column_names
from hamcheck.metrics.residuals import ROBUST
from hamcheck.metrics.scales import DEFINITION as _SCALES_DEFINITION

# One Hamiltonian resolver for every command; its names stay importable from here.
from hamcheck.nn.hamiltonians import (  # noqa: F401
    HamiltonianChoice,
    checkpoint_residual_scales,
    checkpoint_scales_status,
    load_hnn_hamiltonian,
    resolve_hamiltonian,
)
from hamcheck.types import Trajectories, _as_float_array, _check_dt, _check_finite

#: The built-in per-trajectory columns, in report order: the metrics catalog's ``"score"``
#: columns. A result's own columns (plugin metrics included) are its ``values``' keys.
METRICS = column_names("score", plugins=False)
#: MuJoCo rollout settings when neither the caller nor the dataset's meta gives them.
DEFAULT_ROLLOUT = {"integrator": "rk4", "substeps": 1, "hold": "linear"}
INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")
HOLDS = ("linear", "zoh")
#: Robust HamRes settings of the paper's evaluation (Appendix C) are ``ROBUST``, imported
#: above: the defaults of :func:`hamcheck.metrics.hamres_robust`.
#: Trajectories scored at a time: bounds the memory of the intermediate arrays.
BATCH_SIZE = 1024
#: Relative tolerance on the reference's torques and dt agreeing with the trajectories'.
REFERENCE_RTOL = 1e-6
# Robust-HamRes scales when the Hamiltonian brings none: a property of the arm, not of a run.
SCALE_REFERENCE_SEED = 20240517
SCALE_REFERENCE_N = 32
SCALE_REFERENCE_LENGTH = 1000
ARM_SCALES_FROM = "arm reference (32 sinusoidal MuJoCo trajectories, seed 20240517)"
#: Where a user arm's scales come from without an HNN or given scales.
DATA_SCALES_FROM = "the scored trajectories (a user arm has no reference scales)"
#: The arm reference scales' floor, as a fraction of each block's largest std.
ARM_SCALE_FLOOR = 1e-3
#: What the robust-HamRes scales σ_q, σ_p are (std of q̇ and of ṗ, floored).
SCALES_DEFINITION = _SCALES_DEFINITION
_ARM_STD: dict[Any, dict[str, np.ndarray]] = {}


# --- reading --------------------------------------------------------------------------------


class IntegerArrayWarning(UserWarning):
    """A trajectory file holds integer arrays: read as float64, but most likely rounded."""


#: The arrays whose integer dtype :func:`read_with_arm` notes.
_STATE_ARRAYS = ("q", "p", "qdot", "tau")


def note_integer_arrays(path: Any, dtypes: Mapping[str, Any]) -> None:
    """One :class:`IntegerArrayWarning` naming the arrays of ``dtypes`` (name -> dtype) that
    are integers (or booleans): they are scored as float64, so rounded angles or momenta score
    their rounding."""
    ints = {k: np.dtype(v) for k, v in dtypes.items() if np.dtype(v).kind in "biu"}
    if not ints:
        return
    listed = ", ".join(f"{k} ({v})" for k, v in ints.items())
    verb = "is an integer array" if len(ints) == 1 else "are integer arrays"
    warnings.warn(
        f"{path}: {listed} {verb}, read as float64; if the values were rounded, the scores "
        "measure the rounding (save float arrays)",
        IntegerArrayWarning,
        stacklevel=3,
    )


def _hdf5_dtypes(path: Path) -> dict[str, Any]:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return {k: f[k].dtype for k in _STATE_ARRAYS if isinstance(f.get(k), h5py.Dataset)}
    except (OSError, KeyError):
        return {}


def _indices(mask: np.ndarray) -> str:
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

        traj = load(path)
        note_integer_arrays(path, _hdf5_dtypes(path))
        # a given arm is checked below (its dof first, then the record's hash)
        arm = resolve(traj.meta, None, str(path)) if arm is None else load_arm(arm)
    elif zipfile.is_zipfile(path):
        if arm is None:
            raise InputError(f"{path}: an .npz archive records no arm: pass --arm")
        arm = load_arm(arm)
        traj = _read_npz(path, arm)
    else:
        raise InputError(f"{path}: neither an HDF5 dataset nor an .npz archive")
    check_arm(traj, arm, str(path))
    return traj, arm


def _read_npz(path: Path, arm: Any) -> Trajectories:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{path}: not a readable .npz archive ({reason})") from None
    note_integer_arrays(path, {k: arrays[k].dtype for k in _STATE_ARRAYS if k in arrays})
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
            f"{where}: torques differ from the trajectories' in trajectories [{_indices(bad)}] "
            f"(max |Δτ| {diff.max():.3g}); a reference must be driven by the same torques"
        )


# --- Hamiltonians ---------------------------------------------------------------------------

# --- scoring --------------------------------------------------------------------------------


def rollout_settings(
    meta: Mapping[str, Any] | None = None,
    integrator: str | None = None,
    substeps: int | None = None,
    hold: str | None = None,
) -> dict[str, Any]:
    """MuJoCo settings: the caller's, else the dataset meta's, else rk4 / 1 / linear."""
    meta = meta or {}
    settings = {
        "integrator": integrator or meta.get("integrator") or DEFAULT_ROLLOUT["integrator"],
        "substeps": int(substeps or meta.get("substeps") or DEFAULT_ROLLOUT["substeps"]),
        "hold": hold or meta.get("torque_hold") or DEFAULT_ROLLOUT["hold"],
    }
    if settings["integrator"] not in INTEGRATORS:
        raise InputError(f"unknown integrator {settings['integrator']!r}: one of {INTEGRATORS}")
    if settings["hold"] not in HOLDS:
        raise InputError(f"unknown torque hold {settings['hold']!r}: one of {HOLDS}")
    if settings["substeps"] < 1:
        raise InputError(f"substeps must be >= 1, got {settings['substeps']}")
    return settings


@dataclass
class ScoreResult:
    """Per-trajectory values (``values[metric]``: [N]), the settings used, and notes."""

    values: dict[str, np.ndarray]
    settings: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(next(iter(self.values.values())).size)

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per metric: n (finite values), n_nan, median, p25, p75, mean, p99, median CI."""
        from hamcheck.metrics.aggregate import GroupedSummary

        agg = GroupedSummary(seed=0)
        agg.add("all", self.values)
        keep = ("n", "n_nan", "median", "p25", "p75", "mean", "p99")
        out = {}
        for row in agg.summary():
            stats = {k: row[k] for k in keep}
            stats["median_ci95"] = [row["median_ci_low"], row["median_ci_high"]]
            out[row["metric"]] = stats
        return out

    @property
    def columns(self) -> list[str]:
        """The metric columns, in order (the catalog's score columns)."""
        return list(self.values)

    def rows(self) -> list[dict[str, Any]]:
        arm, length = self.settings["arm"], self.settings["length"]
        return [
            {"sample": i, "arm": arm, "length": length}
            | {m: float(self.values[m][i]) for m in self.columns}
            for i in range(self.n)
        ]

    def csv_text(self) -> str:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=["sample", "arm", "length", *self.columns])
        writer.writeheader()
        for row in self.rows():
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        return buf.getvalue()

    def write_csv(self, path: str | os.PathLike) -> Path:
        """One row per trajectory, written atomically (temporary file + rename)."""
        return atomic_write_text(path, self.csv_text())

    def to_json(self) -> dict[str, Any]:
        """Settings, summary and notes; NaN and infinities become null (strict JSON)."""
        return jsonable({"settings": self.settings, "summary": self.summary(), "notes": self.notes})


# ``hamcheck.scoring.atomic_write_text`` stays importable (other modules use it): it is
# :func:`hamcheck.files.atomic_write_text`, imported above.


def residual_scales(traj: Any, floor_fraction: float = ARM_SCALE_FLOOR) -> dict[str, list[float]]:
    """Per-dimension σ_q = std of q̇ and σ_p = std of ṗ (finite differences, numpy.gradient)
    over all rows, each floored at ``floor_fraction`` x the largest of its block; a scale that
    is only its floor raises a :class:`~hamcheck.metrics.ScaleFloorWarning` naming it
    (:func:`hamcheck.metrics.scales.residual_scales`)."""
    from hamcheck.metrics.scales import residual_scales as scales_of

    return scales_of(traj, floor_fraction)


def arm_oracle_scales(arm: Any) -> dict[str, list[float]]:
    """Residual scales of the arm: σ_q = std of q̇, σ_p = std of ṗ over 32 sinusoidal MuJoCo
    trajectories of 1000 rows, fixed seed, floored at ``ARM_SCALE_FLOOR`` x the largest of
    each block (the simulation runs once per arm model and process; a floored dimension is
    warned about at every call)."""
    from hamcheck.data import simulate
    from hamcheck.metrics.scales import floor_scales, trajectory_std

    key = getattr(arm, "sha256", None) or id(arm)
    if key not in _ARM_STD:
        ref = simulate(
            arm, "sinusoidal", SCALE_REFERENCE_N, SCALE_REFERENCE_LENGTH, SCALE_REFERENCE_SEED
        )
        _ARM_STD[key] = trajectory_std(ref)
    name = getattr(arm, "name", None) or "arm"
    return floor_scales(_ARM_STD[key], ARM_SCALE_FLOOR, f"the {name} {ARM_SCALES_FROM}")


def _scales(values: Any, dof: int, name: str) -> np.ndarray:
    s = np.asarray(values, dtype=np.float64)
    if s.ndim > 1 or (s.ndim == 1 and s.shape[0] != dof):
        raise InputError(f"{name} must be one number or {dof} numbers, got shape {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError(f"{name} must be finite and non-negative, got {s.tolist()}")
    return np.broadcast_to(s, (dof,)).copy()


def robust_scales(
    arm: Any,
    choice: HamiltonianChoice | None = None,
    scale_q: Any = None,
    scale_p: Any = None,
    data: Trajectories | None = None,
) -> dict[str, Any]:
    """The robust-HamRes scales of a scoring run and where they come from.

    Per block, in order: the caller's (``scale_q``/``scale_p``: one number or one per
    dimension, >= 0; the metric's ``floor`` applies on top), else the HNN checkpoint's
    training statistics (``choice.scale_q``, ``choice.scale_p``), else, for a shipped arm,
    the arm's reference scales (:func:`arm_oracle_scales`), and for a user arm the scored
    ``data``'s own (:func:`residual_scales`: no simulation that the arm's filters could
    refuse). Returns ``{"q": [d], "p": [d], "from": str, "definition": str, "notes":
    [str]}``; ``from`` names each block's source when they differ.
    """
    from hamcheck.arms import is_shipped

    dof = arm.dof
    given = {"q": scale_q, "p": scale_p}
    own = {"q": None, "p": None} if choice is None else {"q": choice.scale_q, "p": choice.scale_p}
    out: dict[str, Any] = {}
    sources: dict[str, str] = {}
    arm_scales = None
    for key in ("q", "p"):
        if given[key] is not None:
            out[key], sources[key] = _scales(given[key], dof, f"scale_{key}"), "given"
        elif own[key] is not None:
            out[key], sources[key] = _scales(own[key], dof, f"sigma_{key}"), "checkpoint"
        elif data is not None and not is_shipped(arm):
            if arm_scales is None:
                arm_scales = residual_scales(data)
            out[key], sources[key] = np.asarray(arm_scales[key], dtype=np.float64), DATA_SCALES_FROM
        else:
            if arm_scales is None:
                arm_scales = arm_oracle_scales(arm)  # the same as hamcheck eval's without an HNN
            out[key], sources[key] = np.asarray(arm_scales[key], dtype=np.float64), ARM_SCALES_FROM
    if sources["q"] == sources["p"]:
        out["from"] = sources["q"]
    else:
        out["from"] = f"sigma_q: {sources['q']}; sigma_p: {sources['p']}"
    floor = None if choice is None else choice.info.get("checkpoint_scale_floor_fraction")
    defined = {
        "given": "given by the caller",
        "checkpoint": f"{SCALES_DEFINITION} (HNN training states, floor_fraction {floor})",
        ARM_SCALES_FROM: f"{SCALES_DEFINITION} (arm reference, floor_fraction {ARM_SCALE_FLOOR:g})",
        DATA_SCALES_FROM: f"{SCALES_DEFINITION} (the scored trajectories, floor_fraction "
        f"{ARM_SCALE_FLOOR:g})",
    }
    out["definition"] = "; ".join(dict.fromkeys(defined[sources[k]] for k in ("q", "p")))
    out["notes"] = []
    status = (choice.info.get("checkpoint_scales") if choice is not None else None) or ""
    if status.startswith("old") and "checkpoint" not in sources.values():
        out["notes"].append(
            f"{choice.name}: its residual_scales have the old definition (sigma_p = std of "
            f"tau - pdot) and were not used; robust HamRes scales: {out['from']}"
        )
    return out


def score(
    traj: Trajectories,
    arm: Any,
    *,
    reference: Trajectories | None = None,
    hamiltonian: Any = "pinocchio",
    scale_q: Any = None,
    scale_p: Any = None,
    integrator: str | None = None,
    substeps: int | None = None,
    hold: str | None = None,
    batch_size: int = BATCH_SIZE,
    progress: bool = False,
) -> ScoreResult:
    """Score ``traj`` (of ``arm``) against ``reference`` or a MuJoCo rollout from its start.

    ``hamiltonian``: ``"pinocchio"``, an HNN checkpoint path or an object with
    ``energy``/``grad`` (numpy protocol). ``scale_q``/``scale_p`` override the residual scales
    (default: the checkpoint's, else the arm's reference scales, as in ``hamcheck eval``;
    :func:`robust_scales`); they apply to ``hamres_robust`` and ``hamres_oracle_robust``
    alike, so the two are comparable. ``settings`` records them (``scale_q``, ``scale_p``),
    their source (``scales_from``) and definition (``scales_definition``). Without
    ``reference`` the MuJoCo rollout uses ``integrator``/``substeps``/``hold``, defaulting to
    ``traj.meta``, else rk4/1/linear. The values are the metrics catalog's ``"score"`` columns
    (:func:`hamcheck.metrics.catalog.compute`), plugin metrics included. On an arm that is not
    conservative, the arm's own force f_arm is computed by MuJoCo at every judged state
    (:func:`hamcheck.data.arm_forces.with_arm_forces`; any f_arm the file carries is not
    used) and enters the residuals and the power balance (``settings["f_arm"]`` says how).
    """
    from hamcheck.arms import load as load_arm
    from hamcheck.data.arm_forces import with_arm_forces
    from hamcheck.data.rollout import recorded_actuators
    from hamcheck.oracles import PinocchioHamiltonian

    arm = load_arm(arm)
    if not isinstance(traj, Trajectories):
        raise InputError(f"score() needs Trajectories, got {type(traj).__name__}")
    check_arm(traj, arm)
    choice = resolve_hamiltonian(hamiltonian, arm)
    scales = robust_scales(arm, choice, scale_q, scale_p, data=traj)
    choice.scale_q, choice.scale_p = scales["q"], scales["p"]
    # Judged by the oracle itself: one object, so its robust HamRes is computed once.
    oracle_h = choice.hamiltonian if choice.is_oracle else PinocchioHamiltonian(arm)
    settings = _settings(arm, traj, choice, scales)
    rs = rollout_settings(traj.meta, integrator, substeps, hold)
    actuators = recorded_actuators(traj.meta)
    settings["f_arm"] = _f_arm_setting(arm)
    settings["actuators"] = actuators
    if reference is None:
        from hamcheck.oracles import MujocoOracle

        rollout = MujocoOracle(
            arm, integrator=rs["integrator"], substeps=rs["substeps"], hold=rs["hold"],
            actuators=actuators,
        )  # fmt: skip
        settings["reference"] = {"source": "mujoco-rollout", **rs}

        def reference_of(part: Trajectories, idx: np.ndarray) -> Trajectories:
            return rollout.reference(part)
    else:
        check_arm(reference, arm, "reference")
        check_reference(traj, reference)
        settings["reference"] = {"source": str(reference.meta.get("source", "given"))}

        def reference_of(part: Trajectories, idx: np.ndarray) -> Trajectories:
            return reference.select(idx)

    def inputs_of(part: Trajectories, idx: np.ndarray) -> Any:
        from hamcheck.metrics.catalog import MetricInputs

        judged = with_arm_forces(
            part, arm, integrator=rs["integrator"], substeps=rs["substeps"], actuators=actuators
        )
        return MetricInputs(
            judged, reference_of(part, idx), oracle_h, choice.hamiltonian, choice.scale_q,
            choice.scale_p, dict(ROBUST),
        )  # fmt: skip

    out, notes = _score_in_batches(traj, inputs_of, batch_size, progress)
    notes = [*scales["notes"], *notes, *_nan_notes(traj, out)]
    return ScoreResult(out, settings, list(dict.fromkeys(notes)))


def _f_arm_setting(arm: Any) -> str:
    """How the arm's own force f_arm enters the residuals, for the settings record."""
    from hamcheck.arms.forces import DEFINITION

    if arm.conservative:
        return "0: a conservative arm (no damping, friction, limits, springs, contacts, servos)"
    return f"computed at every judged state (q, qdot = M(q)^-1 p): {DEFINITION}"


def _settings(arm: Any, traj: Trajectories, choice: Any, scales: dict[str, Any]) -> dict:
    """What a score result records about how it was made (the reference is added after)."""
    return {
        "arm": arm.name,
        "arm_sha256": arm.sha256,
        "n": traj.n,
        "length": traj.length,
        "dof": traj.dof,
        "dt": traj.dt,
        "hamiltonian": choice.name,
        **choice.info,
        "scale_q": scales["q"].tolist(),
        "scale_p": scales["p"].tolist(),
        "scales_from": scales["from"],
        "scales_definition": scales["definition"],
        "robust": dict(ROBUST),
        "energy_checks_hamiltonian": "pinocchio",
    }


def _score_in_batches(
    traj: Trajectories, inputs_of: Any, batch_size: int, progress: bool
) -> tuple[dict[str, np.ndarray], list[str]]:
    """The catalog's score columns, ``batch_size`` trajectories at a time (bounded memory),
    and a note for each unexpected warning a batch raised."""
    from hamcheck.metrics.accuracy import DegenerateReferenceWarning
    from hamcheck.metrics.catalog import compute as compute_metrics
    from hamcheck.metrics.energy import UndefinedNormalisationWarning

    parts: dict[str, list[np.ndarray]] = {}
    notes: list[str] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=traj.n, desc="score", unit="traj", dynamic_ncols=True)
    try:
        for lo in range(0, traj.n, max(1, int(batch_size))):
            idx = np.arange(lo, min(traj.n, lo + batch_size))
            part = traj.select(idx)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                values = compute_metrics(inputs_of(part, idx), "score")
            expected = (DegenerateReferenceWarning, UndefinedNormalisationWarning)
            for w in caught:  # NaN flags are re-derived with global indices (_nan_notes)
                if not issubclass(w.category, expected):
                    where = f"trajectories {idx[0]}..{idx[-1]}"
                    notes.append(f"{where}: {w.category.__name__}: {w.message}")
            for m, v in values.items():
                parts.setdefault(m, []).append(v)
            if bar is not None:
                bar.update(idx.size)
    finally:
        if bar is not None:
            bar.close()
    return {m: np.concatenate(v) for m, v in parts.items()}, notes


def _nan_notes(traj: Trajectories, out: dict[str, np.ndarray]) -> list[str]:
    """Which trajectories each column is NaN for (forced ones' energy drift: by design)."""
    from hamcheck.metrics import unforced_mask
    from hamcheck.metrics.catalog import columns_for

    notes = []
    forced = ~unforced_mask(traj)
    if forced.any():
        notes.append(f"energy_drift is NaN for the {int(forced.sum())} forced trajectories")
    for m in (c.name for c in columns_for("score")):
        bad = ~np.isfinite(out[m]) & ~(forced if m == "energy_drift" else False)
        if bad.any():
            notes.append(f"{m} is NaN for trajectories [{_indices(bad)}]")
    return notes


def score_files(
    path: str | os.PathLike,
    arm: Any = None,
    *,
    reference: str | os.PathLike | None = None,
    **options: Any,
) -> ScoreResult:
    """:func:`score` on files: trajectories (and a reference) read by :func:`read_trajectories`;
    ``arm`` None: the arm the trajectory file records."""
    traj, arm = read_with_arm(path, arm)
    ref = None
    if reference is not None:
        ref = read_trajectories(reference, arm)
        ref.meta["source"] = str(reference)
        check_reference(traj, ref, str(reference))
    result = score(traj, arm, reference=ref, **options)
    result.settings["input"] = str(path)
    return result
