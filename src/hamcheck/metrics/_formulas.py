"""Every metric formula, written once over an array namespace (docs/metrics.md, "Backends").

Each function takes the backend ``b`` first: ``b.xp`` is an array API namespace
(array-api-compat's numpy or torch, or ``jax.numpy``) and ``b`` holds the few operations the
standard lacks or each library does its own way (:class:`hamcheck.metrics._backend.ArrayBackend`).
The numpy, torch and JAX backends bind these functions as their metrics, so the numpy
reference and the tensor twins cannot drift apart.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics._inputs import normalised_hamres_form
from hamcheck.metrics._kernels import check_sigma_delta

#: Smallest scale accepted by the normalised raw HamRes: a zero scale would divide by zero.
MIN_SCALE = 1e-12
#: Robust HamRes defaults (Appendix C): Gaussian smoothing sigma in steps, the pseudo-Huber
#: delta, and the absolute floor of the scales. The backends, the metrics catalog and
#: ``hamcheck score`` / ``hamcheck eval`` all take them from here.
SMOOTH_SIGMA = 1.0
DELTA = 1.0
FLOOR = 1e-3
#: The same defaults as keyword arguments of ``hamres_robust``.
ROBUST = {"smooth_sigma": SMOOTH_SIGMA, "delta": DELTA, "floor": FLOOR}
#: Reference dimensions whose variance over time is below this are left out of NMSE.
MIN_REFERENCE_VARIANCE = 1e-12
#: What NMSE divides by: the reference's variance over time (the default, which noise in the
#: prediction cannot lower) or the prediction's own (the paper authors' definition).
NORMALISATIONS = ("reference", "generated")


class DegenerateReferenceWarning(RuntimeWarning):
    """Some trajectories' NMSE is NaN because every reference dimension was (near) constant."""


class UndefinedNormalisationWarning(RuntimeWarning):
    """An energy metric is NaN because its normaliser is zero for some trajectories."""


def check_normalise(normalise: str) -> None:
    if normalise not in NORMALISATIONS:
        raise InputError(f"normalise must be one of {', '.join(NORMALISATIONS)}, got {normalise!r}")


def _shown_rows(b, mask) -> str | None:
    """The True rows of ``mask`` [N] as text for a warning; None when there are none, or when
    the values are not concrete (JAX under jit: the NaNs are returned all the same)."""
    values = b.host(mask)
    if values is None or not values.any():
        return None
    rows = np.flatnonzero(values)
    return ", ".join(map(str, rows[:10])) + (" ..." if rows.size > 10 else "")


# ---------------------------------------------------------------- numerics


def time_derivative(b, x, dt: float):
    """d/dt along axis 1 with numpy.gradient semantics (edge_order=1): central inside,
    one-sided at the two ends."""
    first = (x[:, 1:2] - x[:, 0:1]) / dt
    inner = (x[:, 2:] - x[:, :-2]) / (2.0 * dt)
    last = (x[:, -1:] - x[:, -2:-1]) / dt
    return b.xp.concat([first, inner, last], axis=1)


def pseudo_huber(b, x, delta: float):
    """φ_δ(x) = δ²(√(1+(x/δ)²) - 1), computed as x² / (√(1+(x/δ)²) + 1).

    The two are equal algebraically; the second does not cancel to 0 for |x| << δ, which
    matters because ground-truth residuals are tiny.
    """
    return x * x / (b.xp.sqrt(1.0 + (x / delta) ** 2) + 1.0)


# ---------------------------------------------------------------- accuracy


def _paired_states(b, pred: Any, ref: Any) -> dict:
    pq, pp = b.states(pred, "pred")
    rq, rp = b.states(ref, "ref")
    if pq.shape != rq.shape:
        raise InputError(f"pred has shape {tuple(pq.shape)} but ref has shape {tuple(rq.shape)}")
    return {"q": (pq, b.like(rq, pq)), "p": (pp, b.like(rp, pq))}


def rmse(b, pred: Any, ref: Any) -> dict:
    """RMSE_b = mean_j sqrt(mean_t (x_tj - x̂_tj)²) for block b in {q, p}; shape [N] each."""
    xp = b.xp
    return {
        block: xp.mean(xp.sqrt(xp.mean((x - xr) ** 2, axis=1)), axis=1)
        for block, (x, xr) in _paired_states(b, pred, ref).items()
    }


def nmse(
    b,
    pred: Any,
    ref: Any,
    *,
    min_variance: float = MIN_REFERENCE_VARIANCE,
    with_mask: bool = False,
    normalise: str = "reference",
) -> dict:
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
    xp = b.xp
    out: dict = {}
    for block, (x, xr) in _paired_states(b, pred, ref).items():
        v = xr if normalise == "reference" else x
        mse = xp.mean((x - xr) ** 2, axis=1)  # [N, d]
        var = xp.mean((v - xp.mean(v, axis=1, keepdims=True)) ** 2, axis=1)
        used = var >= min_variance
        ratio = xp.where(used, mse / xp.where(used, var, 1.0), 0.0)
        count = xp.astype(xp.count_nonzero(used, axis=1), ratio.dtype)
        # NaN exactly where nothing is used; the other branch never divides by zero
        value = xp.where(count > 0, xp.sum(ratio, axis=1) / xp.maximum(count, 1.0), xp.nan)
        shown = _shown_rows(b, count == 0)
        if shown is not None:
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


# ---------------------------------------------------------------- residuals


def residuals(b, q, p, tau, dt: float, hamiltonian: Any) -> tuple:
    """(r_q, r_p), each [N, T, d], of states q, p [N, T, d] under the generalized forces
    tau [N, T, d] (the applied torques plus the arm's own f_arm, if any)."""
    dh_dq, dh_dp = b.grad(b.as_hamiltonian(hamiltonian), q, p)
    r_q = dh_dp - time_derivative(b, q, dt)
    r_p = dh_dq - (tau - time_derivative(b, p, dt))
    return r_q, r_p


def hamres(b, traj: Any, hamiltonian: Any, *, scale_q: Any = None, scale_p: Any = None):
    """HamRes = mean_t (‖r_q(t)‖² + ‖r_p(t)‖²), eq. 18; shape [N]. Needs T >= 2.

    With ``scale_q`` and ``scale_p`` (σ per dimension, scalars or [d]; both or neither), the
    paper authors' normalised form instead: mean_{t,j} (r_q,j/σ_q,j)² + mean_{t,j} (r_p,j/σ_p,j)²,
    i.e. MSE(r_q)/Var(q̇) + MSE(r_p)/Var(ṗ) with σ² the variances of q̇ and ṗ in the HNN's
    training data (the HNN checkpoint's ``residual_scales``). No smoothing, no robust loss.
    """
    xp = b.xp
    q, p, force, dt = b.trajectory(traj)
    normalised = normalised_hamres_form(scale_q, scale_p)
    r_q, r_p = residuals(b, q, p, force, dt, hamiltonian)
    if not normalised:
        return xp.mean(xp.sum(r_q**2, axis=2) + xp.sum(r_p**2, axis=2), axis=1)
    sq = b.scale(scale_q, MIN_SCALE, q, "scale_q")
    sp = b.scale(scale_p, MIN_SCALE, q, "scale_p")
    return xp.mean((r_q / sq) ** 2, axis=(1, 2)) + xp.mean((r_p / sp) ** 2, axis=(1, 2))


def hamres_robust(
    b,
    traj: Any,
    hamiltonian: Any,
    *,
    scale_q: Any = None,
    scale_p: Any = None,
    smooth_sigma: float = SMOOTH_SIGMA,
    delta: float = DELTA,
    floor: float = FLOOR,
):
    """Robust HamRes (Appendix C, eqs. 21-25); shape [N]. Needs T >= 2.

    1. q and p are Gaussian-smoothed along time (sigma ``smooth_sigma`` steps, mode "nearest",
       truncate 4; 0 = none); τ (and f_arm) are not smoothed.
    2. r_q, r_p as in ``hamres``, with ∂H evaluated at the smoothed states and the time
       derivatives taken of the smoothed states.
    3. r̃_q = r_q / max(scale_q, floor) and r̃_p = r_p / max(scale_p, floor) per dimension;
       scales are scalars or [d] vectors and default to 1 (a tensor backend's own array, a
       learned scale say, stays in the graph).
    4. e_t = mean_j φ_δ(r̃_q,j) + mean_j φ_δ(r̃_p,j) with the pseudo-Huber φ_δ.
    5. HamRes = median_t e_t (numpy's median: the mean of the two middle values for even T).
    """
    xp = b.xp
    q, p, force, dt = b.trajectory(traj)
    check_sigma_delta(smooth_sigma, delta)
    sq = b.scale(scale_q, floor, q, "scale_q")
    sp = b.scale(scale_p, floor, q, "scale_p")
    q, p = b.smooth(q, smooth_sigma), b.smooth(p, smooth_sigma)
    r_q, r_p = residuals(b, q, p, force, dt, hamiltonian)
    e = xp.mean(pseudo_huber(b, r_q / sq, delta), axis=2)
    e = e + xp.mean(pseudo_huber(b, r_p / sp, delta), axis=2)
    return b.median(e, 1)


# ---------------------------------------------------------------- energy


def unforced(b, force, unforced_atol: float):
    """[N] booleans: True where every force of the trajectory is within ``unforced_atol``."""
    return b.xp.all(b.xp.abs(force) <= unforced_atol, axis=(1, 2))


def _divide_or_nan(b, num, den, what: str):
    zero = den == 0
    shown = _shown_rows(b, zero)
    if shown is not None:
        warnings.warn(
            f"{what} is NaN for trajectories [{shown}]: its normaliser is zero",
            UndefinedNormalisationWarning,
            stacklevel=3,
        )
    safe = b.xp.where(zero, 1.0, den)  # no inf in the unused branch (nor in its gradient)
    return b.xp.where(zero, b.xp.nan, num / safe)


def _energy(b, hamiltonian: Any, q, p):
    e = b.from_hamiltonian(b.as_hamiltonian(hamiltonian).energy(q, p), "energy")
    if tuple(e.shape) != tuple(q.shape[:2]):
        raise InputError(
            f"hamiltonian.energy returned shape {tuple(e.shape)}; expected {tuple(q.shape[:2])}"
        )
    return e


def power_residual(b, traj: Any, hamiltonian: Any, *, unforced_atol: float = 0.0):
    """Relative violation of the work-energy balance dH/dt = q̇·τ; shape [N]. Needs T >= 2.

    With H_t = H(q_t, p_t), dH/dt and q̇ by numpy.gradient along time, and P_t = q̇_t·τ_t
    (τ the total ``traj.force``, the arm's own f_arm included):
      forced:   mean_t |dH/dt - P_t| / mean_t |P_t|                 (power in / power in)
      unforced: mean_t |dH/dt| · (T-1)dt / mean_t |H_t|             (energy / energy)
    Both are dimensionless. The unforced form is the total variation of H over the window
    relative to its typical size (it depends on the zero of the potential, like any
    |H|-relative figure). A zero normaliser gives NaN and an UndefinedNormalisationWarning.
    """
    xp = b.xp
    q, p, force, dt = b.trajectory(traj)
    h = _energy(b, hamiltonian, q, p)
    h_dot = time_derivative(b, h[..., None], dt)[..., 0]
    power = xp.sum(time_derivative(b, q, dt) * force, axis=2)
    mismatch = xp.mean(xp.abs(h_dot - power), axis=1)
    duration = (q.shape[1] - 1) * dt
    den = xp.where(
        unforced(b, force, unforced_atol),
        xp.mean(xp.abs(h), axis=1) / duration,
        xp.mean(xp.abs(power), axis=1),
    )
    return _divide_or_nan(b, mismatch, den, "power_residual")


def energy_drift(
    b, traj: Any, hamiltonian: Any, *, relative: bool = True, unforced_atol: float = 0.0
):
    """max_t |H_t - H_0| / |H_0| for unforced trajectories, NaN for forced ones; shape [N].

    Energy is conserved only without torques, so a forced trajectory has no drift to report:
    its entry is NaN by design (no warning; ``unforced_mask`` of the numpy core tells which).
    With ``relative=False`` the drift is absolute (units of H). |H_0| = 0 with
    ``relative=True`` gives NaN and an UndefinedNormalisationWarning.
    """
    xp = b.xp
    q, p, force, _ = b.trajectory(traj, derivable=False)
    if unforced_atol < 0:
        raise InputError(f"unforced_atol must be >= 0, got {unforced_atol}")
    h = _energy(b, hamiltonian, q, p)
    drift = xp.max(xp.abs(h - h[:, :1]), axis=1)
    still = unforced(b, force, unforced_atol)
    if relative:
        # forced rows are NaN anyway: don't warn about their normaliser
        drift = _divide_or_nan(b, drift, xp.where(still, xp.abs(h[:, 0]), 1.0), "energy_drift")
    return xp.where(still, drift, xp.nan)
