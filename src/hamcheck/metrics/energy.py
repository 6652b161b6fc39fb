"""Energy checks beyond the paper: the work-energy balance and the drift of H when unforced.

Both need only ``hamiltonian.energy``. For the forced Hamilton equations
dH/dt = ∂H/∂q·q̇ + ∂H/∂p·ṗ = q̇·τ: the power put in by the torques. With the arm's own forces
(``Trajectories.f_arm``, port-Hamiltonian form) τ is the total ``traj.force`` = τ + f_arm and
dH/dt = q̇·(τ + f_arm): damping and friction take power out. A trajectory is *unforced* when
every |τ + f_arm| <= ``unforced_atol`` (default 0: exactly zero forces).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics._inputs import as_trajectories, check_energy_output, require_derivable
from hamcheck.metrics.residuals import time_derivative


class UndefinedNormalisationWarning(RuntimeWarning):
    """An energy metric is NaN because its normaliser is zero for some trajectories."""


def _energy(traj, hamiltonian) -> np.ndarray:
    return check_energy_output(hamiltonian.energy(traj.q, traj.p), traj.q.shape[:2])


def unforced_mask(traj: Any, unforced_atol: float = 0.0) -> np.ndarray:
    """[N] booleans: True where every force of the trajectory (τ + f_arm) is within
    ``unforced_atol``."""
    traj = as_trajectories(traj)
    return np.all(np.abs(traj.force) <= unforced_atol, axis=(1, 2))


def _divide_or_nan(num: np.ndarray, den: np.ndarray, what: str) -> np.ndarray:
    zero = den == 0
    if zero.any():
        rows = ", ".join(map(str, np.flatnonzero(zero)[:10]))
        warnings.warn(
            f"{what} is NaN for trajectories [{rows}]: its normaliser is zero",
            UndefinedNormalisationWarning,
            stacklevel=3,
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(zero, np.nan, num / np.where(zero, 1.0, den))


def power_residual(traj: Any, hamiltonian: Any, *, unforced_atol: float = 0.0) -> np.ndarray:
    """Relative violation of the work-energy balance dH/dt = q̇·τ; shape [N]. Needs T >= 2.

    With H_t = H(q_t, p_t), dH/dt and q̇ by numpy.gradient along time, and P_t = q̇_t·τ_t
    (τ the total ``traj.force``, the arm's own f_arm included):
      forced:   mean_t |dH/dt - P_t| / mean_t |P_t|                 (power in / power in)
      unforced: mean_t |dH/dt| · (T-1)dt / mean_t |H_t|             (energy / energy)
    Both are dimensionless. The unforced form is the total variation of H over the window
    relative to its typical size (it depends on the zero of the potential, like any
    |H|-relative figure). A zero normaliser gives NaN and an UndefinedNormalisationWarning.
    """
    traj = as_trajectories(traj)
    require_derivable(traj)
    h = _energy(traj, hamiltonian)
    h_dot = time_derivative(h[..., None], traj.dt)[..., 0]
    power = np.sum(time_derivative(traj.q, traj.dt) * traj.force, axis=2)
    mismatch = np.mean(np.abs(h_dot - power), axis=1)
    unforced = unforced_mask(traj, unforced_atol)
    duration = (traj.length - 1) * traj.dt
    den = np.where(unforced, np.mean(np.abs(h), axis=1) / duration, np.mean(np.abs(power), axis=1))
    return _divide_or_nan(mismatch, den, "power_residual")


def energy_drift(
    traj: Any, hamiltonian: Any, *, relative: bool = True, unforced_atol: float = 0.0
) -> np.ndarray:
    """max_t |H_t - H_0| / |H_0| for unforced trajectories, NaN for forced ones; shape [N].

    Energy is conserved only without torques, so a forced trajectory has no drift to report:
    its entry is NaN by design (no warning; use :func:`unforced_mask` to see which). With
    ``relative=False`` the drift is absolute (units of H). |H_0| = 0 with ``relative=True``
    gives NaN and an UndefinedNormalisationWarning.
    """
    traj = as_trajectories(traj)
    if unforced_atol < 0:
        raise InputError(f"unforced_atol must be >= 0, got {unforced_atol}")
    h = _energy(traj, hamiltonian)
    drift = np.max(np.abs(h - h[:, :1]), axis=1)
    unforced = unforced_mask(traj, unforced_atol)
    if relative:
        h0 = np.abs(h[:, 0])
        # forced rows are NaN anyway: don't warn about their normaliser
        drift = _divide_or_nan(drift, np.where(unforced, h0, 1.0), "energy_drift")
    return np.where(unforced, drift, np.nan)
