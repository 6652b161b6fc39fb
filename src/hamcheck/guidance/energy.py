"""The one-step Hamiltonian prediction energy of eq. 11-12, for guidance.

For each trajectory, every step i is compared with the explicit-Euler prediction of the
learned dynamics from step i-1 under the same torque:

    q̃_{i+1} = q_i + Δt ∂H/∂p(q_i, p_i),    p̃_{i+1} = p_i + Δt (τ_i − ∂H/∂q(q_i, p_i)),
    E = Σ_i ‖q_{i+1} − q̃_{i+1}‖² + ‖p_{i+1} − p̃_{i+1}‖².

All T−1 predictions are computed in one batched call (no loop over time), and E is
differentiable w.r.t. the states: the gradient of H is built with ``create_graph=True``
whenever the states require grad, so ∇_S E includes the second-derivative terms.
"""

from __future__ import annotations

from typing import Any

import torch

from hamcheck.nn.hnn import as_torch_energy, hamiltonian_grad


def one_step_predictions(
    q: torch.Tensor, p: torch.Tensor, tau: torch.Tensor, dt: float, hamiltonian: Any
) -> tuple[torch.Tensor, torch.Tensor]:
    """(q̃, p̃) [B, T-1, d]: eq. 12's predictions of steps 1..T-1 from steps 0..T-2."""
    _check_shapes(q, p, tau)
    energy = as_torch_energy(hamiltonian)
    q0, p0 = q[:, :-1], p[:, :-1]
    create_graph = torch.is_grad_enabled() and (q.requires_grad or p.requires_grad)
    dh_dq, dh_dp = hamiltonian_grad(energy, q0, p0, create_graph=create_graph)
    tau0 = tau[:, :-1].to(dh_dq.dtype)
    return q0 + dt * dh_dp.to(q0.dtype), p0 + dt * (tau0 - dh_dq).to(p0.dtype)


def hamiltonian_prediction_energy(
    q: torch.Tensor,
    p: torch.Tensor,
    tau: torch.Tensor,
    dt: float,
    hamiltonian: Any,
    reduction: str = "none",
) -> torch.Tensor:
    """E of eq. 11 per trajectory ([B]; ``reduction="sum"`` or ``"mean"`` for a scalar).

    q, p: [B, T, d]; tau: [B, T, d] generalized forces; ``hamiltonian``: a SeparableHNN,
    an object with ``torch_energy``, or any differentiable callable H(q, p) -> [...].
    """
    q_pred, p_pred = one_step_predictions(q, p, tau, dt, hamiltonian)
    per_traj = (q[:, 1:] - q_pred).square().sum((-1, -2)) + (p[:, 1:] - p_pred).square().sum(
        (-1, -2)
    )
    if reduction == "none":
        return per_traj
    if reduction == "sum":
        return per_traj.sum()
    if reduction == "mean":
        return per_traj.mean()
    raise ValueError(f"reduction must be 'none', 'sum' or 'mean', got {reduction!r}")


def _check_shapes(q: torch.Tensor, p: torch.Tensor, tau: torch.Tensor) -> None:
    if q.ndim != 3 or q.shape != p.shape:
        raise ValueError(f"q and p must both be [B, T, d], got {tuple(q.shape)}, {tuple(p.shape)}")
    if tau.shape != q.shape:
        raise ValueError(f"tau must be [B, T, d] = {tuple(q.shape)}, got {tuple(tau.shape)}")
    if q.shape[1] < 2:
        raise ValueError("the prediction energy needs trajectories of at least 2 steps")
