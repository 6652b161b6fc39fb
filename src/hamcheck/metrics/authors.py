"""The paper authors' definitions of NMSE and HamRes (docs/metrics.md, "The paper authors'
definitions"): the functional form of the catalog's ``authors`` metric."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from hamcheck.metrics.accuracy import DegenerateReferenceWarning, nmse
from hamcheck.metrics.residuals import hamres


def authors(
    pred: Any, ref: Any, hamiltonian: Any = None, *, scale_q: Any, scale_p: Any
) -> dict[str, np.ndarray]:
    """The paper authors' definitions (docs/metrics.md): NMSE over the *generated*
    trajectory's variance (a constant prediction's NaN is expected: no warning), and HamRes
    under ``hamiltonian`` as MSE(r)/σ² with the scales σ (NaN without a Hamiltonian)."""
    with warnings.catch_warnings():  # holding still has no variance of its own: NaN, expected
        warnings.simplefilter("ignore", DegenerateReferenceWarning)
        e = nmse(pred, ref, normalise="generated")
    if hamiltonian is None:
        h = np.full(e["q"].shape, np.nan)
    else:
        h = hamres(pred, hamiltonian, scale_q=scale_q, scale_p=scale_p)
    return {"nmse_q_authors": e["q"], "nmse_p_authors": e["p"], "hamres_authors": h}
