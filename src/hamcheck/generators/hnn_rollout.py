"""``hnn-rollout``: integrate Hamilton's equations with a learned H from (q0, p0).

    q̇ = ∂H/∂p,   ṗ = −∂H/∂q + τ     (τ_i held constant over step i → i+1)

Integrators (one Python loop over time, every trajectory of the batch at once):

- ``symplectic-euler`` (default): p' = p + Δt(τ − ∂H/∂q(q, p)), then q' = q + Δt ∂H/∂p(q, p').
  Explicit: ∂H/∂q is taken at (q, p). For a separable H this is the symplectic Euler
  method; for the HNN's non-separable K([p, q]) it is a first-order, near-symplectic variant.
- ``leapfrog``: half kick, drift at the half-step momentum, half kick at the new position
  (Störmer-Verlet; second order, symplectic when H is separable).
- ``rk4``: classical Runge-Kutta on (q, p), fourth order, not symplectic. With a CELU HNN
  the vector field is only Lipschitz (CELU'' jumps at 0), so RK4's order drops in practice.

Torques: ``hold="linear"`` (the generator's default, matching ``hamcheck.data.simulate``)
treats τ as the linear interpolant of its samples; ``hold="zoh"`` holds τ_i over the step.

States are accumulated in float64 whatever the model's dtype (the model sees its own dtype),
so the first state is exactly (q0, p0) and round-off does not build up in the sum.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from hamcheck.errors import InputError
from hamcheck.generators.base import check_sample, guidance_name
from hamcheck.nn.hnn import as_torch_energy, hamiltonian_grad
from hamcheck.types import SampleRequest, Trajectories

Step = Callable[..., tuple[torch.Tensor, torch.Tensor]]


def _dq(energy, q, p):  # ∂H/∂q only
    return hamiltonian_grad(energy, q, p, wrt="q")[0].to(q.dtype)


def _dp(energy, q, p):  # ∂H/∂p only
    return hamiltonian_grad(energy, q, p, wrt="p")[1].to(p.dtype)


def symplectic_euler_step(energy, q, p, tau_a, tau_b, dt):
    tau = 0.5 * (tau_a + tau_b)  # the torque at mid-step (= tau_a under zero-order hold)
    p_new = p + dt * (tau - _dq(energy, q, p))
    return q + dt * _dp(energy, q, p_new), p_new


def leapfrog_step(energy, q, p, tau_a, tau_b, dt):
    p_half = p + 0.5 * dt * (tau_a - _dq(energy, q, p))
    q_new = q + dt * _dp(energy, q, p_half)
    return q_new, p_half + 0.5 * dt * (tau_b - _dq(energy, q_new, p_half))


def rk4_step(energy, q, p, tau_a, tau_b, dt):
    def f(q, p, tau):
        dh_dq, dh_dp = hamiltonian_grad(energy, q, p)
        return dh_dp.to(q.dtype), tau - dh_dq.to(p.dtype)

    tau_mid = 0.5 * (tau_a + tau_b)
    k1 = f(q, p, tau_a)
    k2 = f(q + 0.5 * dt * k1[0], p + 0.5 * dt * k1[1], tau_mid)
    k3 = f(q + 0.5 * dt * k2[0], p + 0.5 * dt * k2[1], tau_mid)
    k4 = f(q + dt * k3[0], p + dt * k3[1], tau_b)
    q_new = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    return q_new, p + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])


INTEGRATORS: dict[str, Step] = {
    "symplectic-euler": symplectic_euler_step,
    "leapfrog": leapfrog_step,
    "rk4": rk4_step,
}


HOLDS = ("zoh", "linear")


def rollout(
    hamiltonian: Any,
    q0: torch.Tensor,
    p0: torch.Tensor,
    tau: torch.Tensor,
    dt: float,
    integrator: str = "symplectic-euler",
    hold: str = "zoh",
) -> tuple[torch.Tensor, torch.Tensor]:
    """q, p [N, T, d] from q0, p0 [N, d] under tau [N, T, d] (sampled at the rows).

    ``hold="zoh"``: τ_i drives step i → i+1 (eq. 12's convention). ``hold="linear"``: τ is
    the linear interpolant of the samples, as ``hamcheck.data.simulate`` applies it by
    default; each integrator then evaluates it at its own stage times.
    """
    if integrator not in INTEGRATORS:
        raise InputError(
            f"unknown integrator {integrator!r}; choose one of {', '.join(INTEGRATORS)}"
        )
    if hold not in HOLDS:
        raise InputError(f"unknown torque hold {hold!r}; choose one of {', '.join(HOLDS)}")
    step = INTEGRATORS[integrator]
    energy = as_torch_energy(hamiltonian)
    n, length = tau.shape[:2]
    qs = torch.empty((n, length, q0.shape[1]), dtype=q0.dtype, device=q0.device)
    ps = torch.empty_like(qs)
    q, p = q0, p0
    qs[:, 0], ps[:, 0] = q, p
    for i in range(length - 1):
        tau_b = tau[:, i + 1] if hold == "linear" else tau[:, i]
        q, p = step(energy, q, p, tau[:, i], tau_b, dt)
        q, p = q.detach(), p.detach()  # no graph across steps: memory stays O(N d)
        qs[:, i + 1], ps[:, i + 1] = q, p
    return qs, ps


class HNNRollout:
    """The ``hnn-rollout`` generator: a trained HNN (or any torch H) integrated step by step."""

    name = "hnn-rollout"

    def __init__(
        self,
        arm: Any,
        hamiltonian: Any,
        integrator: str = "symplectic-euler",
        checkpoint: dict[str, Any] | None = None,
        hold: str = "linear",
    ) -> None:
        if integrator not in INTEGRATORS:
            raise InputError(
                f"unknown integrator {integrator!r}; choose one of {', '.join(INTEGRATORS)}"
            )
        if hold not in HOLDS:
            raise InputError(f"unknown torque hold {hold!r}; choose one of {', '.join(HOLDS)}")
        self.hold = hold
        self.arm = arm
        self.hamiltonian = hamiltonian
        self.integrator = integrator
        self.checkpoint = checkpoint or {}

    @classmethod
    def load(
        cls,
        arm: Any,
        checkpoint: str | Path | None = None,
        integrator: str = "symplectic-euler",
        hamiltonian: Any = None,
        hold: str = "linear",
        **options: Any,
    ) -> HNNRollout:
        """From an HNN checkpoint (checked against ``arm``), or an explicit torch ``hamiltonian``.

        ``hold`` says how the torque samples act between rows: "linear" (default) as
        ``hamcheck.data.simulate`` applies them by default, so rollouts are compared with the
        simulator like for like; "zoh" holds τ_i over step i → i+1 (eq. 12's convention).
        """
        if options:
            raise InputError(f"hnn-rollout has no option(s) {', '.join(sorted(options))}")
        if isinstance(arm, str):
            from hamcheck.arms import load as load_arm

            arm = load_arm(arm)
        if hamiltonian is not None:
            return cls(arm, hamiltonian, integrator, hold=hold)
        if checkpoint is None:
            raise InputError(
                "hnn-rollout needs a checkpoint of a trained HNN (from `hamcheck train hnn`)"
            )
        from hamcheck.nn.checkpoint import file_sha256
        from hamcheck.nn.hnn import load_hnn

        model, _ = load_hnn(checkpoint, arm=arm)
        info = {"path": str(checkpoint), "sha256": file_sha256(checkpoint)}
        return cls(arm, model, integrator, checkpoint=info, hold=hold)

    def sample(self, request: SampleRequest, guidance: Any = None) -> Trajectories:
        if guidance_name(guidance) != "none":
            raise InputError(
                "hnn-rollout integrates the learned H directly; it takes no guidance "
                f"(got {guidance_name(guidance)!r}, use 'none')"
            )
        if request.tau.shape[2] != request.q0.shape[1]:
            raise InputError(
                f"tau has {request.tau.shape[2]} components per step but the state has "
                f"{request.q0.shape[1]}: hnn-rollout needs generalized joint forces"
            )
        q0 = torch.from_numpy(request.q0)
        p0 = torch.from_numpy(request.p0)
        tau = torch.from_numpy(request.tau)
        q, p = rollout(self.hamiltonian, q0, p0, tau, request.dt, self.integrator, self.hold)
        traj = Trajectories(
            q=q.numpy(),
            p=p.numpy(),
            tau=request.tau,
            dt=request.dt,
            meta={
                "generator": self.name,
                "integrator": self.integrator,
                "torque_hold": self.hold,
                "checkpoint": self.checkpoint,
                "seed": request.seed,
            },
        )
        return check_sample(request, traj)
