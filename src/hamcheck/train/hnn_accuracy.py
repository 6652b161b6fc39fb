"""Accuracy of a learned Hamiltonian on held-out states (the report beside a checkpoint).

Two kinds of figure:

- against the data: R² of the learned vector field f̂ = (∂H/∂p, τ − ∂H/∂q) versus the
  central-difference (q̇, ṗ), per component and averaged;
- against a reference Hamiltonian (the Pinocchio oracle, or any object with the numpy
  protocol ``grad(q, p) -> (dH_dq, dH_dp)``): the relative error of each gradient,
  ‖ĝ − g‖ / ‖g‖ with the norms taken over all held-out states and dimensions together (a
  per-state ratio would blow up where the true gradient vanishes, e.g. ∂H/∂q at q̇ = 0),
  and per dimension the share ‖ĝ_j − g_j‖ / ‖g‖ of that error (∂H/∂q1 ≡ 0 on the planar
  arm, so a per-dimension ratio would divide by zero). R² is left out (None) for a dimension
  whose truth is numerically constant.

Works on numpy arrays only, so it serves any protocol-satisfying pair (learned, reference).
"""

from __future__ import annotations

from typing import Any

import numpy as np

DEGENERATE = 1e-6  # a dim whose variance is below this x the largest dim's has no R²


def relative_error(pred: np.ndarray, true: np.ndarray) -> float:
    denom = float(np.sqrt(np.square(true).sum()))
    return float(np.sqrt(np.square(pred - true).sum())) / max(denom, 1e-300)


def error_share_per_dim(pred: np.ndarray, true: np.ndarray) -> list[float]:
    """‖ĝ_j − g_j‖ / ‖g‖ (whole-vector norm): defined even where g_j ≡ 0 (∂H/∂q1 on 2dof)."""
    denom = max(float(np.sqrt(np.square(true).sum())), 1e-300)
    return (np.sqrt(np.square(pred - true).sum(0)) / denom).tolist()


def r2_per_dim(pred: np.ndarray, true: np.ndarray) -> list[float | None]:
    """R² per dimension; None where the truth is (numerically) constant, e.g. ∂H/∂q1 = 0."""
    ss_res = np.square(pred - true).sum(0)
    ss_tot = np.square(true - true.mean(0)).sum(0)
    keep = ss_tot > DEGENERATE * ss_tot.max()
    return [float(1.0 - r / t) if k else None for r, t, k in zip(ss_res, ss_tot, keep, strict=True)]


def _mean(values: list[float | None]) -> float:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else float("nan")


def gradient_accuracy(
    learned: Any,
    q: np.ndarray,
    p: np.ndarray,
    qdot: np.ndarray,
    force: np.ndarray,
    tau: np.ndarray,
    reference: Any | None = None,
) -> dict[str, Any]:
    """Figures for states q, p [n, d] with targets q̇, F = τ − ṗ and torques τ [n, d].

    ``learned`` and ``reference`` satisfy the numpy Hamiltonian protocol. Besides the R² of
    ṗ (which τ's own variance flatters) the R² of ∂H/∂q against F is reported: same
    residual, but measured against the variance the HNN itself has to explain.
    """
    dq, dp = learned.grad(q, p)
    pdot = tau - force
    r2_qdot = r2_per_dim(dp, qdot)
    r2_pdot = r2_per_dim(tau - dq, pdot)
    out: dict[str, Any] = {
        "n_states": int(q.shape[0]),
        "vector_field_r2": {
            "qdot": r2_qdot,
            "pdot": r2_pdot,
            "mean": _mean(r2_qdot + r2_pdot),
            "dH_dq_vs_tau_minus_pdot": r2_per_dim(dq, force),
        },
        "rel_err_vs_data": {
            "dH_dp_vs_qdot": relative_error(dp, qdot),
            "dH_dq_vs_tau_minus_pdot": relative_error(dq, force),
        },
    }
    if reference is not None:
        gq, gp = reference.grad(q, p)
        gq, gp = np.asarray(gq), np.asarray(gp)
        out["vs_reference"] = {
            "reference": type(reference).__name__,
            "rel_err_dH_dq": relative_error(dq, gq),
            "rel_err_dH_dp": relative_error(dp, gp),
            "error_share_dH_dq_per_dim": error_share_per_dim(dq, gq),
            "error_share_dH_dp_per_dim": error_share_per_dim(dp, gp),
            "vector_field_r2_vs_reference": _mean(r2_per_dim(dp, gp) + r2_per_dim(dq, gq)),
        }
    return out
