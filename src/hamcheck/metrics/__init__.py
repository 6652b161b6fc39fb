"""Physical-consistency and accuracy metrics for batches of trajectories (numpy reference).

Every metric is per trajectory and returns arrays of shape [N]. This package imports only
numpy and array-api-compat (scipy on first use of smoothing): no torch, jax, mujoco or
pinocchio. The formulas are written once (:mod:`hamcheck.metrics._formulas`) and shared with
the tensor backends, :mod:`hamcheck.metrics.torch_backend` and
:mod:`hamcheck.metrics.jax_backend`, which must be imported explicitly (their names leave
``torch`` and ``jax`` to the packages); streaming summaries are in
:mod:`hamcheck.metrics.aggregate`. See docs/metrics.md for the definitions.
"""

from hamcheck.metrics.accuracy import DegenerateReferenceWarning, nmse, rmse
from hamcheck.metrics.energy import (
    UndefinedNormalisationWarning,
    energy_drift,
    power_residual,
    unforced_mask,
)
from hamcheck.metrics.hamiltonian_protocol import Hamiltonian, QuadraticHamiltonian
from hamcheck.metrics.residuals import hamres, hamres_robust, pseudo_huber, residuals
from hamcheck.metrics.scales import OldScalesWarning, ScaleFloorWarning, residual_scales

__all__ = [
    "DegenerateReferenceWarning",
    "Hamiltonian",
    "OldScalesWarning",
    "QuadraticHamiltonian",
    "ScaleFloorWarning",
    "UndefinedNormalisationWarning",
    "energy_drift",
    "hamres",
    "hamres_robust",
    "nmse",
    "power_residual",
    "pseudo_huber",
    "residual_scales",
    "residuals",
    "rmse",
    "unforced_mask",
]
