"""Accuracy against a reference: RMSE and NMSE per trajectory (paper §4.1).

Both compare position and momentum blocks independently: an error per dimension over time,
then the mean over that block's dimensions. ``pred`` and ``ref`` are Trajectories (or anything
with q and p of shape [N, T, d]); results are ``{"q": [N], "p": [N]}``.

The numpy metrics; the formulas, shared with the torch and JAX backends, are in
:mod:`hamcheck.metrics._formulas`.
"""

from __future__ import annotations

from hamcheck.metrics._formulas import (
    MIN_REFERENCE_VARIANCE,
    NORMALISATIONS,
    DegenerateReferenceWarning,
    check_normalise,
)
from hamcheck.metrics._numpy_backend import NUMPY

__all__ = [
    "MIN_REFERENCE_VARIANCE",
    "NORMALISATIONS",
    "DegenerateReferenceWarning",
    "check_normalise",
    "nmse",
    "rmse",
]

rmse = NUMPY.rmse
nmse = NUMPY.nmse
