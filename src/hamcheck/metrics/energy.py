"""Energy checks beyond the paper: the work-energy balance and the drift of H when unforced.

Both need only ``hamiltonian.energy``. For the forced Hamilton equations
dH/dt = ∂H/∂q·q̇ + ∂H/∂p·ṗ = q̇·τ: the power put in by the torques. With the arm's own forces
(``Trajectories.f_arm``, port-Hamiltonian form) τ is the total ``traj.force`` = τ + f_arm and
dH/dt = q̇·(τ + f_arm): damping and friction take power out. A trajectory is *unforced* when
every |τ + f_arm| <= ``unforced_atol`` (default 0: exactly zero forces).

The numpy metrics; the formulas, shared with the torch and JAX backends, are in
:mod:`hamcheck.metrics._formulas`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.metrics import _formulas as F
from hamcheck.metrics._formulas import UndefinedNormalisationWarning
from hamcheck.metrics._inputs import as_trajectories
from hamcheck.metrics._numpy_backend import NUMPY

__all__ = ["UndefinedNormalisationWarning", "energy_drift", "power_residual", "unforced_mask"]

power_residual = NUMPY.power_residual
energy_drift = NUMPY.energy_drift


def unforced_mask(traj: Any, unforced_atol: float = 0.0) -> np.ndarray:
    """[N] booleans: True where every force of the trajectory (τ + f_arm) is within
    ``unforced_atol``."""
    return F.unforced(NUMPY, as_trajectories(traj).force, unforced_atol)
