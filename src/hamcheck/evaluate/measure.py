"""The metrics of one generator call's trajectories: every column of ``METRIC_COLUMNS``."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from hamcheck.evaluate.results import METRIC_COLUMNS


def batch_metrics(
    pred: Any,
    ref: Any,
    *,
    arm: Any,
    oracle: Any,
    scales: dict[str, Any],
    hnn: Any = None,
) -> dict[str, np.ndarray]:
    """Every column of ``METRIC_COLUMNS`` for a batch: {name: [N]}.

    The per-trajectory metrics are :func:`hamcheck.scoring.score`'s (the same numbers as
    ``hamcheck score --reference``), with the MuJoCo reference ``ref`` and ``scales`` for both
    robust HamRes columns. ``hamres``/``hamres_robust``/``hamres_authors`` are NaN without an
    HNN; ``hamres_oracle_raw`` is eq. 18 under the Pinocchio oracle ``oracle``. The
    ``*_authors`` columns are the paper authors' NMSE (over the generated trajectory's
    variance) and HamRes (eq. 18's residuals over the squared ``scales``, as a mean).
    """
    from hamcheck import metrics
    from hamcheck.scoring import score as score_trajectories

    result = score_trajectories(
        pred, arm, reference=ref, hamiltonian=hnn if hnn is not None else "pinocchio",
        scale_q=scales["q"], scale_p=scales["p"],
    )  # fmt: skip
    v = result.values
    out = {k: v[k] for k in ("rmse_q", "rmse_p", "nmse_q", "nmse_p", "hamres_oracle",
                             "power_residual", "energy_drift")}  # fmt: skip
    with warnings.catch_warnings():  # holding still has no variance of its own: NaN, expected
        warnings.simplefilter("ignore", metrics.DegenerateReferenceWarning)
        authors = metrics.nmse(pred, ref, normalise="generated")
    out["nmse_q_authors"], out["nmse_p_authors"] = authors["q"], authors["p"]
    if hnn is not None:
        out["hamres"], out["hamres_robust"] = v["hamres"], v["hamres_robust"]
        out["hamres_oracle_raw"] = metrics.hamres(pred, oracle)
        out["hamres_authors"] = metrics.hamres(pred, hnn, scale_q=scales["q"], scale_p=scales["p"])
    else:
        out["hamres"] = out["hamres_robust"] = np.full(pred.n, np.nan)
        out["hamres_authors"] = np.full(pred.n, np.nan)
        out["hamres_oracle_raw"] = v["hamres"]  # scored under Pinocchio
    return {k: np.asarray(out[k], dtype=np.float64) for k in METRIC_COLUMNS}
