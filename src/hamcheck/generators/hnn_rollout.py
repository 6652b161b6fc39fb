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

Gradients (``backend``): for a :class:`~hamcheck.nn.hnn.SeparableHNN` (or an
:class:`~hamcheck.nn.hnn.HNNHamiltonian` over one) with the "mlp" or "quadratic" kinetic form
and either position features (ẑ_q or "trig"), ``"auto"`` runs the fused loops of
:mod:`hamcheck.nn.hnn_fused`: ∂H/∂q, ∂H/∂p by the networks' analytic backward, every buffer
allocated before the loop, the states written in place into the [N, T, d] output, under
``torch.inference_mode()``, compiled by TorchScript where available. They do the step
functions' arithmetic in the same order, so the trajectories are bit-for-bit those of
``backend="autograd"`` (the reference: :func:`hamiltonian_grad` and the step functions
below, for any torch H). docs/hnn.md, "hnn-rollout", has the per-step times.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from hamcheck.errors import InputError
from hamcheck.generators.base import guidance_name
from hamcheck.nn.hnn import as_torch_energy, hamiltonian_grad
from hamcheck.nn.hnn_fused import fused_model, fused_rollout_rows
from hamcheck.types import SampleRequest, Trajectories, check_answer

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
BACKENDS = ("auto", "fused", "fused-eager", "autograd")


def fused_applies(hamiltonian: Any, q0: torch.Tensor, p0: torch.Tensor, tau: torch.Tensor) -> bool:
    """Whether ``rollout(..., backend="auto")`` takes the fused path for these inputs: an HNN
    that :func:`~hamcheck.nn.hnn_fused.fused_model` accepts, q0, p0, tau of one float dtype
    (the reference's type promotion is then the fused loops'), none of them requiring grad."""
    same = q0.dtype == p0.dtype == tau.dtype and q0.dtype.is_floating_point
    no_grad = not (q0.requires_grad or p0.requires_grad or tau.requires_grad)
    return same and no_grad and fused_model(hamiltonian) is not None


def rollout(
    hamiltonian: Any,
    q0: torch.Tensor,
    p0: torch.Tensor,
    tau: torch.Tensor,
    dt: float,
    integrator: str = "symplectic-euler",
    hold: str = "zoh",
    backend: str = "auto",
) -> tuple[torch.Tensor, torch.Tensor]:
    """q, p [N, T, d] from q0, p0 [N, d] under tau [N, T, d] (sampled at the rows).

    ``hold="zoh"``: τ_i drives step i → i+1 (eq. 12's convention). ``hold="linear"``: τ is
    the linear interpolant of the samples, as ``hamcheck.data.simulate`` applies it by
    default; each integrator then evaluates it at its own stage times.

    ``backend``: "autograd" (the reference, any torch H); "fused" (an HNN's analytic
    gradient on preallocated buffers, the loops compiled by TorchScript where it is
    available; an error where the fused path does not apply); "fused-eager" (the same loops
    run by Python); "auto" (the default: "fused" where :func:`fused_applies`, else
    "autograd"). All give the same trajectories, bit for bit.
    """
    if integrator not in INTEGRATORS:
        raise InputError(
            f"unknown integrator {integrator!r}; choose one of {', '.join(INTEGRATORS)}"
        )
    if hold not in HOLDS:
        raise InputError(f"unknown torque hold {hold!r}; choose one of {', '.join(HOLDS)}")
    if backend not in BACKENDS:
        raise InputError(
            f"unknown rollout backend {backend!r}; choose one of {', '.join(BACKENDS)}"
        )
    if backend != "autograd":
        if fused_applies(hamiltonian, q0, p0, tau):
            route = "eager" if backend == "fused-eager" else "torchscript"
            model = fused_model(hamiltonian)
            return _fused_rollout(model, q0, p0, tau, dt, integrator, hold, route)
        if backend != "auto":
            raise InputError(
                f"backend={backend!r} needs a SeparableHNN (kinetic 'mlp' or 'quadratic') "
                "and q0, p0, tau of one float dtype, not requiring grad; use backend='auto' "
                "or 'autograd'"
            )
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


def _fused_rollout(model, q0, p0, tau, dt, integrator, hold, route="torchscript"):
    """The fused loops (hamcheck.nn.hnn_fused): the step functions' arithmetic, op for op."""
    n, length = tau.shape[:2]
    qs = torch.empty((n, length, q0.shape[1]), dtype=q0.dtype, device=q0.device)
    ps = torch.empty_like(qs)
    qs[:, 0], ps[:, 0] = q0, p0
    if length < 2:
        return qs, ps
    # Row views made once, outside inference mode (the outputs stay ordinary tensors).
    q_rows, p_rows, tau_rows = list(qs.unbind(1)), list(ps.unbind(1)), list(tau.unbind(1))
    tau_b = tau_rows[1:] if hold == "linear" else tau_rows[:-1]
    with torch.inference_mode():
        # the steps' tau_mid = 0.5 * (tau_a + tau_b), for all steps at once (same arithmetic)
        b = tau[:, 1:] if hold == "linear" else tau[:, :-1]
        mids = list((0.5 * (tau[:, :-1] + b)).unbind(1)) if integrator != "leapfrog" else []
        fused_rollout_rows(model, integrator, q_rows, p_rows, tau_rows[:-1], mids, tau_b, dt, route)
    return qs, ps


class HNNRollout:
    """The ``hnn-rollout`` generator: a trained HNN (or any torch H) integrated step by step."""

    name = "hnn-rollout"
    # Prefix-consistent: row i+1 comes from row i and τ_i, τ_{i+1} only (whichever the
    # integrator and torque hold), so the first L rows never depend on the torques after row
    # L and one call at the longest length serves every length.
    causal = True
    max_length = None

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
        checkpoint: str | Path | Any = None,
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
        from hamcheck.nn.hnn import load_hnn

        model, read = load_hnn(checkpoint, arm=arm)  # a path, or a Checkpoint read already
        where = read.path if checkpoint is read else checkpoint
        info = {"path": str(where), "sha256": read.sha256}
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
        return check_answer(request, traj, generator=self.name)
