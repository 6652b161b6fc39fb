"""``score``: accuracy against MuJoCo and physical consistency of someone's trajectories.

The values are the metrics catalog's ``"score"`` columns (:mod:`hamcheck.metrics.catalog`,
plugin metrics included), computed by the one batched path (:mod:`hamcheck.scoring.batches`)
against a reference: a given one, or MuJoCo's rollout from each trajectory's first state.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics.catalog import MetricInputs, column_names
from hamcheck.metrics.residuals import ROBUST
from hamcheck.nn.hamiltonian_choice import resolve_hamiltonian
from hamcheck.scoring.batches import BATCH_SIZE, metrics_in_batches
from hamcheck.scoring.inputs import (
    check_arm,
    check_reference,
    listed_indices,
    read_trajectories,
    read_with_arm,
)
from hamcheck.scoring.result import ScoreResult
from hamcheck.scoring.scales import robust_scales
from hamcheck.types import Trajectories

#: The built-in per-trajectory columns, in report order: the metrics catalog's ``"score"``
#: columns. A result's own columns (plugin metrics included) are its ``values``' keys.
METRICS = column_names("score", plugins=False)
#: MuJoCo rollout settings when neither the caller nor the dataset's meta gives them.
DEFAULT_ROLLOUT = {"integrator": "rk4", "substeps": 1, "hold": "linear"}
INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")
HOLDS = ("linear", "zoh")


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
    oracle_parser: str | None = None,
) -> ScoreResult:
    """Score ``traj`` (of ``arm``) against ``reference`` or a MuJoCo rollout from its start.

    ``hamiltonian``: ``"pinocchio"``, an HNN checkpoint path or an object with
    ``energy``/``grad`` (numpy protocol). ``scale_q``/``scale_p`` override the residual scales
    (default: the checkpoint's, else the arm's reference scales, as in ``hamcheck eval``;
    :func:`robust_scales`); they apply to ``hamres_robust`` and ``hamres_oracle_robust``
    alike, so the two are comparable. ``settings`` records them (``scale_q``, ``scale_p``),
    their source (``scales_from``) and definition (``scales_definition``). Without
    ``reference`` the MuJoCo rollout uses ``integrator``/``substeps``/``hold``, defaulting to
    ``traj.meta``, else rk4/1/linear. The values are the metrics catalog's ``"score"`` columns,
    plugin metrics included, ``batch_size`` trajectories at a time
    (:func:`hamcheck.scoring.batches.metrics_in_batches`: a warning is a note, NaN columns
    are notes too). On an arm that is not
    conservative, the arm's own force f_arm is computed by MuJoCo at every judged state
    (:func:`hamcheck.data.arm_forces.with_arm_forces`; any f_arm the file carries is not
    used) and enters the residuals and the power balance (``settings["f_arm"]`` says how).
    ``oracle_parser``: what builds the Pinocchio oracle (``PinocchioHamiltonian(parser=)``;
    default: Pinocchio's own parser for a URDF arm, MuJoCo's compile otherwise).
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
    oracle_h = PinocchioHamiltonian(arm, parser=oracle_parser)
    if choice.is_oracle:  # one object, so its robust HamRes is computed once
        choice.hamiltonian = oracle_h
    scales = robust_scales(arm, choice, scale_q, scale_p, data=traj)
    choice.scale_q, choice.scale_p = scales["q"], scales["p"]
    settings = _settings(arm, traj, choice, scales)
    # Which parser built each judge: MuJoCo compiles every arm; the analytic oracle of a URDF
    # arm is Pinocchio's own parse of it, of an MJCF arm a model built from MuJoCo's compile.
    settings["oracle_parsers"] = {"mujoco": "mujoco", "pinocchio": oracle_h.parser}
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

    def inputs_of(idx: np.ndarray) -> MetricInputs:
        part = traj.select(idx)
        judged = with_arm_forces(
            part, arm, integrator=rs["integrator"], substeps=rs["substeps"], actuators=actuators
        )
        return MetricInputs(
            judged, reference_of(part, idx), oracle_h, choice.hamiltonian, choice.scale_q,
            choice.scale_p, dict(ROBUST),
        )  # fmt: skip

    # NaN flags are derived once more with global indices (_nan_notes)
    out, notes = metrics_in_batches(
        traj.n, inputs_of, "score", batch_size=batch_size, progress=progress
    )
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
            notes.append(f"{m} is NaN for trajectories [{listed_indices(bad)}]")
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
