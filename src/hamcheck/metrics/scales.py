"""Residual scales σ_q, σ_p of robust HamRes (Appendix C, eq. 22), and their provenance.

Robust HamRes divides each residual dimension by a scale "calculated from HNN training
statistics with minimum floors". Here that statistic is the spread of the time derivative the
equation predicts:

    σ_q,j = std over all states of q̇_j,      σ_p,j = std over all states of ṗ_j,

with q̇ and ṗ finite differences of the stored states (population std, ddof 0), each floored
at ``floor_fraction`` times the largest σ of its block. A residual divided by its scale is
then an error relative to how fast that coordinate moves, and equal relative errors weigh
the same in every dimension and in both equations.

Version 1 of these statistics (HNN checkpoints written before ``version`` was recorded) took
σ_p from τ − ṗ, i.e. from ∂H/∂q. On an arm with a cyclic joint (the planar 2dof's first:
∂H/∂q₁ ≡ 0) that std is pure stencil noise, σ_p,1 was only its floor, and that one residual
dominated the metric. Version-1 scales are refused (:class:`OldScalesWarning`), never used as
if they were version 2.

numpy only, like the rest of :mod:`hamcheck.metrics`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from hamcheck.errors import InputError

#: Version of the residual-scale definition recorded with the statistics (checkpoints).
VERSION = 2
#: What σ_q and σ_p are, in words (written beside them in checkpoints and score settings).
DEFINITION = (
    "sigma_q[j] = std of qdot[j], sigma_p[j] = std of pdot[j] over the scale data's states "
    "(finite differences of the stored q and p, population std), each floored at "
    "floor_fraction x the largest sigma of its block"
)
#: The pre-version-2 definition, for messages.
OLD_DEFINITION = "sigma_p = std of tau - pdot (= dH/dq), without a version key"
#: The blocks, their statistic and their residual, for messages.
BLOCKS = {"q": ("q̇", "r_q = ∂H/∂p − q̇"), "p": ("ṗ", "r_p = ∂H/∂q − (τ − ṗ)")}


class ScaleFloorWarning(UserWarning):
    """A residual scale is only its floor: its dimension's derivative (nearly) never moves."""


class OldScalesWarning(UserWarning):
    """Residual scales of the old definition (σ_p from τ − ṗ) were found and not used."""


def floor_scales(
    std: Mapping[str, Any], floor_fraction: float, source: str = "the scale data"
) -> dict[str, list[float]]:
    """max(std_j, floor_fraction x max_j std_j) per block ("q", "p"), as lists.

    Every dimension whose std lies below its floor gets a :class:`ScaleFloorWarning` naming it
    (a zero block, whose floor is 0, too: :func:`~hamcheck.metrics.hamres_robust`'s absolute
    ``floor`` is then all that remains).
    """
    if not (np.isfinite(floor_fraction) and 0 <= floor_fraction <= 1):
        raise InputError(f"floor_fraction must be in [0, 1], got {floor_fraction}")
    out: dict[str, list[float]] = {}
    for key in ("q", "p"):
        s = np.asarray(std[key], dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(s)) or np.any(s < 0):
            raise InputError(f"std of the {key} block must be finite and >= 0, got {s.tolist()}")
        floor = floor_fraction * float(s.max()) if s.size else 0.0
        what, residual = BLOCKS[key]
        for j in np.flatnonzero((s < floor) | (s == 0)):
            if floor > 0:
                why = (
                    f"is only its floor {floor:.3g}: std of {what}[{j}] is {s[j]:.3g}, below "
                    f"{floor_fraction:g} x the block's largest {s.max():.3g}"
                )
            else:
                why = (
                    f"is 0: {what} is constant in every dimension (hamres_robust's own floor "
                    "is all that remains)"
                )
            warnings.warn(
                f"robust HamRes scale sigma_{key}[{j}] (dimension {j} of {residual}) from "
                f"{source} {why}",
                ScaleFloorWarning,
                stacklevel=3,
            )
        out[key] = np.maximum(s, floor).tolist()
    return out


def derivative_std(qdot: Any, pdot: Any) -> dict[str, np.ndarray]:
    """Per-dimension population std of q̇ and ṗ over every state (arrays [..., d])."""
    out = {}
    for key, x in (("q", qdot), ("p", pdot)):
        x = np.asarray(x, dtype=np.float64)
        out[key] = x.reshape(-1, x.shape[-1]).std(axis=0)
    return out


def trajectory_std(traj: Any) -> dict[str, np.ndarray]:
    """Per-dimension std of q̇ and ṗ over all rows of ``traj`` (q, p [N, T, d], dt), the
    derivatives by ``numpy.gradient`` along time: the unfloored scales."""
    qdot = np.gradient(np.asarray(traj.q, dtype=np.float64), traj.dt, axis=1)
    pdot = np.gradient(np.asarray(traj.p, dtype=np.float64), traj.dt, axis=1)
    return derivative_std(qdot, pdot)


def residual_scales(
    traj: Any, floor_fraction: float = 1e-3, source: str = "the scale data"
) -> dict[str, list[float]]:
    """σ_q = std of q̇, σ_p = std of ṗ per dimension over all rows of ``traj``
    (:func:`trajectory_std`), floored as in :func:`floor_scales`."""
    return floor_scales(trajectory_std(traj), floor_fraction, source)


def scales_record(scales: Mapping[str, Any], floor_fraction: float) -> dict[str, Any]:
    """The ``residual_scales`` entry of a checkpoint: σ's, version, definition, floor."""
    return {
        "sigma_q": [float(x) for x in scales["q"]],
        "sigma_p": [float(x) for x in scales["p"]],
        "version": VERSION,
        "definition": DEFINITION,
        "floor_fraction": float(floor_fraction),
    }


def is_current(record: Any) -> bool:
    """Whether a ``residual_scales`` record has the current definition (version >= 2)."""
    if not isinstance(record, Mapping):
        return False
    version = record.get("version")
    return isinstance(version, int) and not isinstance(version, bool) and version >= VERSION


def recorded_scales(
    record: Any, dof: int, where: str = "checkpoint"
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(σ_q, σ_p) of a ``residual_scales`` record, or (None, None) when it has none.

    A record of the old definition (no ``version``) is not used: an
    :class:`OldScalesWarning` says so and (None, None) is returned, so the caller falls back
    to its other scales. A malformed record is an :class:`InputError`.
    """
    if not isinstance(record, Mapping) or "sigma_q" not in record or "sigma_p" not in record:
        return None, None
    if not is_current(record):
        warnings.warn(
            f"{where}: its residual_scales have the old definition ({OLD_DEFINITION}); they "
            f"are not used for robust HamRes (recompute them with `hamcheck train hnn-scales "
            f"CHECKPOINT --data TRAINING_DATA`)",
            OldScalesWarning,
            stacklevel=3,
        )
        return None, None
    out = []
    for key in ("sigma_q", "sigma_p"):
        s = np.asarray(record[key], dtype=np.float64)
        if s.shape not in ((), (dof,)) or not np.all(np.isfinite(s)) or np.any(s < 0):
            raise InputError(f"{where}: residual_scales.{key} {s.tolist()} is not {dof} scales")
        out.append(s)
    return out[0], out[1]
