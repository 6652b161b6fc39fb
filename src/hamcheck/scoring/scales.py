"""The robust-HamRes scales σ_q, σ_p of a scoring run, and where they come from.

``hamcheck score`` and ``hamcheck eval`` share the rule (:func:`robust_scales`): the caller's,
else the HNN checkpoint's, else the arm's reference scales (a shipped arm) or the scored
trajectories' own (a user arm).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics.scales import DEFINITION as SCALES_DEFINITION
from hamcheck.metrics.scales import residual_scales
from hamcheck.nn.hamiltonian_choice import HamiltonianChoice
from hamcheck.types import Trajectories

# Robust-HamRes scales when the Hamiltonian brings none: a property of the arm, not of a run.
SCALE_REFERENCE_SEED = 20240517
SCALE_REFERENCE_N = 32
SCALE_REFERENCE_LENGTH = 1000
ARM_SCALES_FROM = "arm reference (32 sinusoidal MuJoCo trajectories, seed 20240517)"
#: Where a user arm's scales come from without an HNN or given scales.
DATA_SCALES_FROM = "the scored trajectories (a user arm has no reference scales)"
#: The floor of the scales computed here (the arm reference's, a user arm's scored data's), as a
#: fraction of each block's largest std.
ARM_SCALE_FLOOR = 1e-3
_ARM_STD: dict[Any, dict[str, np.ndarray]] = {}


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


def checked_scales(values: Any, dof: int, name: str) -> np.ndarray:
    """``values`` (one number or ``dof`` numbers, finite and >= 0) as ``dof`` float64 scales."""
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
    ``data``'s own (:func:`~hamcheck.metrics.scales.residual_scales` at ``ARM_SCALE_FLOOR``:
    no simulation that the arm's filters could refuse). Returns ``{"q": [d], "p": [d], "from":
    str, "definition": str, "notes": [str]}``; ``from`` names each block's source when they
    differ.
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
            out[key], sources[key] = checked_scales(given[key], dof, f"scale_{key}"), "given"
        elif own[key] is not None:
            out[key], sources[key] = checked_scales(own[key], dof, f"sigma_{key}"), "checkpoint"
        elif data is not None and not is_shipped(arm):
            if arm_scales is None:
                arm_scales = residual_scales(data, ARM_SCALE_FLOOR)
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
