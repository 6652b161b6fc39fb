"""Hamiltonian residuals: raw HamRes (paper eq. 18) and robust HamRes (Appendix C).

With the forced Hamilton equations q̇ = ∂H/∂p and ṗ = -∂H/∂q + τ, the residuals are
    r_q = ∂H/∂p - q̇,        r_p = ∂H/∂q - (τ - ṗ),
where q̇ and ṗ are finite differences of the stored q and p (never a stored qdot): a generated
trajectory is judged by its states alone.

For an arm with forces of its own (damping, friction, limits, its actuators) the p-equation is
port-Hamiltonian, ṗ = −∂H/∂q + τ + f_arm, and τ above is the total ``traj.force`` = τ + f_arm
(``Trajectories.f_arm``; τ alone when it is None, as on a conservative arm).

The numpy metrics; the formulas, shared with the torch and JAX backends, are in
:mod:`hamcheck.metrics._formulas`.
"""

from __future__ import annotations

from hamcheck.metrics._formulas import DELTA, FLOOR, MIN_SCALE, ROBUST, SMOOTH_SIGMA
from hamcheck.metrics._kernels import GAUSSIAN_TRUNCATE
from hamcheck.metrics._numpy_backend import NUMPY

__all__ = [
    "DELTA",
    "FLOOR",
    "GAUSSIAN_TRUNCATE",
    "MIN_SCALE",
    "ROBUST",
    "SMOOTH_SIGMA",
    "hamres",
    "hamres_robust",
    "pseudo_huber",
    "residuals",
    "smooth",
    "time_derivative",
]

hamres = NUMPY.hamres
hamres_robust = NUMPY.hamres_robust
residuals = NUMPY.residuals
pseudo_huber = NUMPY.pseudo_huber
#: d/dt along axis 1, numpy.gradient's stencil; Gaussian smoothing along axis 1 (scipy's).
time_derivative = NUMPY.time_derivative
smooth = NUMPY.smooth
