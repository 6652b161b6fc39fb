"""The one-step Hamiltonian prediction energy of eq. 11-12, for guidance.

For each trajectory, every step i is compared with the explicit-Euler prediction of the
learned dynamics from step i-1 under the same torque:

    q̃_{i+1} = q_i + Δt ∂H/∂p(q_i, p_i),    p̃_{i+1} = p_i + Δt (τ_i − ∂H/∂q(q_i, p_i)),
    E = Σ_i ‖q_{i+1} − q̃_{i+1}‖² + ‖p_{i+1} − p̃_{i+1}‖².

All T−1 predictions are computed in one batched call (no loop over time), and E is
differentiable w.r.t. the states: the gradient of H is built with ``create_graph=True``
whenever the states require grad, so ∇_S E includes the second-derivative terms.

``lag`` = k > 1 (not in the paper) compares every step i + k with one Euler step of size
k·Δt from step i, under τ_i: E_k = Σ_i ‖s_{i+k} − s̃_{i+k}‖². At the simulator's Δt = 0.2 ms a
one-step prediction barely moves a state, so for a rough sample E_1 measures its row-to-row
noise whatever H is (docs/diffusion.md, "The energy lag"); over k·Δt the dynamics' own
motion starts to count. Every row still enters (the windows overlap), so a gradient on E_k
moves all rows. A lag longer than the trajectory is cut to T−1 (one prediction, first row to
last).

``form`` (not in the paper) says in which units the position half is compared:

- ``"state"`` (eq. 11): ‖q_{i+k} − q̃_{i+k}‖², in radians;
- ``"momentum"``: that residual times M(q_i)/(k·Δt), i.e. the momentum the sample's own
  displacement implies, M(q_i)(q_{i+k} − q_i)/(k·Δt), against its p_i. Both halves are then
  momenta. M is (∂²H/∂p²)⁻¹ at (q_i, p_i), exact for H = ½ pᵀM⁻¹p + V. Why: on an arm whose M
  is ill-conditioned (3dof: a light spin about the link's axis), the state form multiplies
  the sample's momentum error in the light direction by M⁻¹ and drowns out the displacement
  error that RMSE_q measures (docs/diffusion.md, "The energy's form").
"""

from __future__ import annotations

from typing import Any

import torch

from hamcheck.guidance.forms import check_form
from hamcheck.nn.hnn import as_torch_energy, hamiltonian_grad


def effective_lag(lag: int, length: int) -> int:
    """The lag actually used on ``length`` rows: at least 1, at most length − 1."""
    if int(lag) < 1:
        raise ValueError(f"lag must be >= 1, got {lag}")
    return max(1, min(int(lag), length - 1))


def one_step_predictions(
    q: torch.Tensor,
    p: torch.Tensor,
    tau: torch.Tensor,
    dt: float,
    hamiltonian: Any,
    lag: int = 1,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(q̃, p̃) [B, T-k, d]: eq. 12's predictions of steps k..T-1 from steps 0..T-1-k
    (k = ``lag``, one Euler step of size k·Δt)."""
    _check_shapes(q, p, tau)
    k = effective_lag(lag, q.shape[1])
    energy = as_torch_energy(hamiltonian)
    q0, p0 = q[:, :-k], p[:, :-k]
    create_graph = torch.is_grad_enabled() and (q.requires_grad or p.requires_grad)
    dh_dq, dh_dp = hamiltonian_grad(energy, q0, p0, create_graph=create_graph)
    tau0 = tau[:, :-k].to(dh_dq.dtype)
    h = dt * k
    return q0 + h * dh_dp.to(q0.dtype), p0 + h * (tau0 - dh_dq).to(p0.dtype)


def momentum_hessian(hamiltonian: Any, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """∂²H/∂p² [..., d, d] at states q, p [..., d] (M(q)⁻¹ for H = ½ pᵀM⁻¹p + V).

    Differentiable w.r.t. q and p when they require grad (gradient guidance)."""
    energy = as_torch_energy(hamiltonian)
    keep = torch.is_grad_enabled() and (q.requires_grad or p.requires_grad)
    with torch.enable_grad():
        p_in = p if p.requires_grad else p.detach().requires_grad_(True)
        (dh_dp,) = torch.autograd.grad(energy(q, p_in).sum(), p_in, create_graph=True)
        cols = [
            torch.autograd.grad(dh_dp[..., j].sum(), p_in, retain_graph=True, create_graph=keep)[0]
            for j in range(p.shape[-1])
        ]
    return torch.stack(cols, -1)


def position_residual_as_momentum(
    r_q: torch.Tensor, inverse_mass: torch.Tensor, h: float
) -> torch.Tensor:
    """M r_q / h [..., d] from r_q [..., d] and M⁻¹ [..., d, d] (a solve, not an inverse)."""
    return torch.linalg.solve(inverse_mass, r_q.unsqueeze(-1)).squeeze(-1) / h


def hamiltonian_prediction_energy(
    q: torch.Tensor,
    p: torch.Tensor,
    tau: torch.Tensor,
    dt: float,
    hamiltonian: Any,
    reduction: str = "none",
    lag: int = 1,
    form: str = "state",
) -> torch.Tensor:
    """E of eq. 11 per trajectory ([B]; ``reduction="sum"`` or ``"mean"`` for a scalar).

    q, p: [B, T, d]; tau: [B, T, d] generalized forces; ``hamiltonian``: a SeparableHNN,
    an object with ``torch_energy``, or any differentiable callable H(q, p) -> [...].
    ``lag``: predict k rows ahead with one step of k·Δt (module docstring); 1 is eq. 11.
    ``form``: ``"state"`` (eq. 11) or ``"momentum"`` (module docstring).
    """
    check_form(form)
    q_pred, p_pred = one_step_predictions(q, p, tau, dt, hamiltonian, lag)
    k = q.shape[1] - q_pred.shape[1]
    r_q = q[:, k:] - q_pred
    if form == "momentum":
        inverse_mass = momentum_hessian(hamiltonian, q[:, :-k], p[:, :-k])
        r_q = position_residual_as_momentum(r_q, inverse_mass.to(r_q.dtype), dt * k)
    per_traj = r_q.square().sum((-1, -2)) + (p[:, k:] - p_pred).square().sum((-1, -2))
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
