"""Hamiltonian residuals: raw HamRes (paper eq. 18) and robust HamRes (Appendix C).

With the forced Hamilton equations q̇ = ∂H/∂p and ṗ = -∂H/∂q + τ, the residuals are
    r_q = ∂H/∂p - q̇,        r_p = ∂H/∂q - (τ - ṗ),
where q̇ and ṗ are finite differences of the stored q and p (never a stored qdot): a generated
trajectory is judged by its states alone.

For an arm with forces of its own (damping, friction, limits, its actuators) the p-equation is
port-Hamiltonian, ṗ = −∂H/∂q + τ + f_arm, and τ above is the total ``traj.force`` = τ + f_arm
(``Trajectories.f_arm``; τ alone when it is None, as on a conservative arm).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics._inputs import (
    as_trajectories,
    check_grad_output,
    normalised_hamres_form,
    per_dim_scale,
    require_derivable,
)

#: scipy's default Gaussian truncation: the kernel radius is int(4·sigma + 0.5) steps.
GAUSSIAN_TRUNCATE = 4.0


def time_derivative(x: np.ndarray, dt: float) -> np.ndarray:
    """d/dt along axis 1 with numpy.gradient semantics (central inside, one-sided at the ends)."""
    return np.gradient(x, dt, axis=1)


def smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 1, sigma in steps, mode "nearest"; sigma 0 is the identity."""
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InputError(f"smooth_sigma must be a finite number >= 0, got {sigma}")
    if sigma == 0:
        return x
    from scipy.ndimage import gaussian_filter1d  # deferred: keeps `import hamcheck.metrics` cheap

    return gaussian_filter1d(x, sigma, axis=1, mode="nearest", truncate=GAUSSIAN_TRUNCATE)


def pseudo_huber(x: np.ndarray, delta: float) -> np.ndarray:
    """φ_δ(x) = δ²(√(1+(x/δ)²) - 1), computed as x² / (√(1+(x/δ)²) + 1).

    The two are equal algebraically; the second does not cancel to 0 for |x| << δ, which
    matters because ground-truth residuals are tiny.
    """
    return x * x / (np.sqrt(1.0 + (x / delta) ** 2) + 1.0)


def residuals(q, p, tau, dt, hamiltonian) -> tuple[np.ndarray, np.ndarray]:
    """(r_q, r_p), each [N, T, d], of states q, p [N, T, d] under the generalized forces
    tau [N, T, d] (the applied torques plus the arm's own f_arm, if any)."""
    dh_dq, dh_dp = check_grad_output(hamiltonian.grad(q, p), q.shape)
    r_q = dh_dp - time_derivative(q, dt)
    r_p = dh_dq - (tau - time_derivative(p, dt))
    return r_q, r_p


#: Smallest scale accepted by the normalised raw HamRes: a zero scale would divide by zero.
MIN_SCALE = 1e-12
#: Robust HamRes defaults (Appendix C): Gaussian smoothing sigma in steps, the pseudo-Huber
#: delta, and the absolute floor of the scales. The torch and JAX backends, the metrics
#: catalog and ``hamcheck score`` / ``hamcheck eval`` all take them from here.
SMOOTH_SIGMA = 1.0
DELTA = 1.0
FLOOR = 1e-3
#: The same defaults as keyword arguments of :func:`hamres_robust`.
ROBUST = {"smooth_sigma": SMOOTH_SIGMA, "delta": DELTA, "floor": FLOOR}


def hamres(traj: Any, hamiltonian: Any, *, scale_q: Any = None, scale_p: Any = None) -> np.ndarray:
    """HamRes = mean_t (‖r_q(t)‖² + ‖r_p(t)‖²), eq. 18; shape [N]. Needs T >= 2.

    With ``scale_q`` and ``scale_p`` (σ per dimension, scalars or [d]; both or neither), the
    paper authors' normalised form instead: mean_{t,j} (r_q,j/σ_q,j)² + mean_{t,j} (r_p,j/σ_p,j)²,
    i.e. MSE(r_q)/Var(q̇) + MSE(r_p)/Var(ṗ) with σ² the variances of q̇ and ṗ in the HNN's
    training data (the HNN checkpoint's ``residual_scales``). No smoothing, no robust loss.
    """
    traj = as_trajectories(traj)
    require_derivable(traj)
    normalised = normalised_hamres_form(scale_q, scale_p)
    r_q, r_p = residuals(traj.q, traj.p, traj.force, traj.dt, hamiltonian)
    if not normalised:
        return np.mean(np.sum(r_q**2, axis=2) + np.sum(r_p**2, axis=2), axis=1)
    sq = per_dim_scale(scale_q, MIN_SCALE, traj.dof, "scale_q")
    sp = per_dim_scale(scale_p, MIN_SCALE, traj.dof, "scale_p")
    return np.mean((r_q / sq) ** 2, axis=(1, 2)) + np.mean((r_p / sp) ** 2, axis=(1, 2))


def hamres_robust(
    traj: Any,
    hamiltonian: Any,
    *,
    scale_q: Any = None,
    scale_p: Any = None,
    smooth_sigma: float = SMOOTH_SIGMA,
    delta: float = DELTA,
    floor: float = FLOOR,
) -> np.ndarray:
    """Robust HamRes (Appendix C, eqs. 21-25); shape [N]. Needs T >= 2.

    1. q and p are Gaussian-smoothed along time (sigma ``smooth_sigma`` steps, mode "nearest",
       truncate 4; 0 = none); τ (and f_arm) are not smoothed.
    2. r_q, r_p as in :func:`hamres`, with ∂H evaluated at the smoothed states and the time
       derivatives taken of the smoothed states.
    3. r̃_q = r_q / max(scale_q, floor) and r̃_p = r_p / max(scale_p, floor) per dimension;
       scales are scalars or [d] vectors and default to 1.
    4. e_t = mean_j φ_δ(r̃_q,j) + mean_j φ_δ(r̃_p,j) with the pseudo-Huber φ_δ.
    5. HamRes = median_t e_t (numpy's median: the mean of the two middle values for even T).
    """
    traj = as_trajectories(traj)
    require_derivable(traj)
    if not (np.isfinite(delta) and delta > 0):
        raise InputError(f"delta must be a positive finite number, got {delta}")
    sq = per_dim_scale(scale_q, floor, traj.dof, "scale_q")
    sp = per_dim_scale(scale_p, floor, traj.dof, "scale_p")
    q = smooth(traj.q, smooth_sigma)
    p = smooth(traj.p, smooth_sigma)
    r_q, r_p = residuals(q, p, traj.force, traj.dt, hamiltonian)
    e = pseudo_huber(r_q / sq, delta).mean(axis=2) + pseudo_huber(r_p / sp, delta).mean(axis=2)
    return np.median(e, axis=1)
