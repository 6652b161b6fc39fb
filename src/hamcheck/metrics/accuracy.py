"""Accuracy against a reference: RMSE and NMSE per trajectory (paper §4.1).

Both compare position and momentum blocks independently: an error per dimension over time,
then the mean over that block's dimensions. ``pred`` and ``ref`` are Trajectories (or anything
with q and p of shape [N, T, d]); results are ``{"q": [N], "p": [N]}``.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics._inputs import as_states

#: Reference dimensions whose variance over time is below this are left out of NMSE.
MIN_REFERENCE_VARIANCE = 1e-12


class DegenerateReferenceWarning(RuntimeWarning):
    """Some trajectories' NMSE is NaN because every reference dimension was (near) constant."""


def _paired_states(pred: Any, ref: Any) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    pq, pp = as_states(pred, "pred")
    rq, rp = as_states(ref, "ref")
    if pq.shape != rq.shape:
        raise InputError(f"pred has shape {pq.shape} but ref has shape {rq.shape}")
    return {"q": (pq, rq), "p": (pp, rp)}


def rmse(pred: Any, ref: Any) -> dict[str, np.ndarray]:
    """RMSE_b = mean_j sqrt(mean_t (x_tj - x̂_tj)²) for block b in {q, p}; shape [N] each."""
    out = {}
    for block, (x, xr) in _paired_states(pred, ref).items():
        per_dim = np.sqrt(np.mean((x - xr) ** 2, axis=1))  # [N, d]
        out[block] = per_dim.mean(axis=1)
    return out


#: What NMSE divides by: the reference's variance over time (the default, which noise in the
#: prediction cannot lower) or the prediction's own (the paper authors' definition).
NORMALISATIONS = ("reference", "generated")


def check_normalise(normalise: str) -> None:
    if normalise not in NORMALISATIONS:
        raise InputError(f"normalise must be one of {', '.join(NORMALISATIONS)}, got {normalise!r}")


def nmse(
    pred: Any,
    ref: Any,
    *,
    min_variance: float = MIN_REFERENCE_VARIANCE,
    with_mask: bool = False,
    normalise: str = "reference",
) -> dict[str, np.ndarray]:
    """NMSE_b = mean over used dims j of  mean_t (x_tj - x̂_tj)² / Var_t(x̂_j).

    Var_t is the population variance (ddof=0) of the reference x̂ over time. With
    ``normalise="generated"`` it is the prediction's own Var_t(x_j) instead, as the paper
    authors define NMSE: a prediction that wanders more is then forgiven more, so it can score
    lower than the default. A dimension is used only where the variance divided by is
    >= ``min_variance`` (default 1e-12): a constant coordinate has no scale to normalise by.
    If no dimension of a block is used for a trajectory, that entry is NaN and a
    :class:`DegenerateReferenceWarning` names the trajectories. With ``with_mask=True`` the
    result also holds ``"q_used"`` and ``"p_used"``: boolean [N, d] masks of the dimensions
    that entered the mean.
    """
    check_normalise(normalise)
    out: dict[str, np.ndarray] = {}
    for block, (x, xr) in _paired_states(pred, ref).items():
        mse = np.mean((x - xr) ** 2, axis=1)  # [N, d]
        var = np.var(xr if normalise == "reference" else x, axis=1)
        used = var >= min_variance
        ratio = np.where(used, mse / np.where(used, var, 1.0), 0.0)
        count = used.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            value = ratio.sum(axis=1) / count  # 0/0 -> NaN exactly where nothing is used
        empty = np.flatnonzero(count == 0)
        if empty.size:
            shown = ", ".join(map(str, empty[:10])) + (" ..." if empty.size > 10 else "")
            warnings.warn(
                f"nmse[{block!r}] is NaN for trajectories [{shown}]: every {normalise} dimension "
                f"has variance below {min_variance:g}",
                DegenerateReferenceWarning,
                stacklevel=2,
            )
        out[block] = value
        if with_mask:
            out[f"{block}_used"] = used
    return out
