"""What importance sampling needs in order to gain: an energy that ranks one request's candidate
samples by their error, and candidates that differ (numpy and scipy only).

SNIS keeps, per request, the candidate its energy weights most. It can lower the error only
where (a) the candidates' errors differ and (b) the energy orders them as the errors do.
:func:`candidate_ranking` measures both on M candidates of R requests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import spearmanr

from hamcheck.errors import InputError


@dataclass(frozen=True)
class CandidateRanking:
    """``within``: the mean over requests of the Spearman correlation between the M
    candidates' energies and errors (1: the energy ranks them as their errors do);
    ``pooled``: the Spearman correlation over all M x R pairs; ``spread``: the median over
    requests of the errors' std over the candidates, over the median error (0: the
    candidates are alike, nothing to choose); ``requests``: those that entered ``within``
    (a request whose energies or errors are all equal has no ranking and is left out)."""

    within: float
    pooled: float
    spread: float
    requests: int


def candidate_ranking(energies: np.ndarray, errors: np.ndarray) -> CandidateRanking:
    """The ranking statistics of ``energies`` and ``errors``, both [M candidates, R requests]."""
    e = np.asarray(energies, dtype=np.float64)
    r = np.asarray(errors, dtype=np.float64)
    if e.ndim != 2 or e.shape != r.shape or e.shape[0] < 2:
        raise InputError(
            f"energies and errors must both be [M >= 2 candidates, R requests]; got "
            f"{e.shape} and {r.shape}"
        )
    if not (np.isfinite(e).all() and np.isfinite(r).all()):
        raise InputError("energies and errors must be finite")
    ranked = [i for i in range(e.shape[1]) if np.ptp(e[:, i]) > 0 and np.ptp(r[:, i]) > 0]
    within = [spearmanr(e[:, i], r[:, i])[0] for i in ranked]
    median = float(np.median(r))
    ordered = np.ptp(e) > 0 and np.ptp(r) > 0  # else no ranking at all (and no scipy warning)
    return CandidateRanking(
        within=float(np.mean(within)) if within else float("nan"),
        pooled=float(spearmanr(e.ravel(), r.ravel())[0]) if ordered else float("nan"),
        spread=float(np.median(r.std(axis=0))) / median if median > 0 else float("nan"),
        requests=len(ranked),
    )
