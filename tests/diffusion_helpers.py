"""Toy systems for the diffusion tests: exact harmonic-oscillator data and its Hamiltonian."""

from __future__ import annotations

import numpy as np
import torch

from hamcheck.types import SampleRequest, Trajectories

DT = 0.01


def oscillator_data(n: int = 24, length: int = 40, dof: int = 2, seed: int = 0) -> Trajectories:
    """Unforced unit oscillators q = A sin(t + φ), p = A cos(t + φ), tiny random torques."""
    rng = np.random.default_rng(seed)
    t = np.arange(length) * DT
    amp = rng.uniform(0.5, 1.5, (n, 1, dof))
    phase = rng.uniform(0, 2 * np.pi, (n, 1, dof))
    q = amp * np.sin(t[None, :, None] + phase)
    p = amp * np.cos(t[None, :, None] + phase)
    tau = 0.1 * rng.standard_normal((n, length, dof))
    return Trajectories(q=q, p=p, tau=tau, dt=DT, meta={"arm": None})


def quadratic_h(q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """H = ½|p|² + ½|q|² (torch, differentiable)."""
    return 0.5 * (p.square().sum(-1) + q.square().sum(-1))


class NumpyQuadratic:
    """The same H with the numpy Hamiltonian protocol (energy, grad), no torch."""

    def energy(self, q, p):
        return 0.5 * (np.square(p).sum(-1) + np.square(q).sum(-1))

    def grad(self, q, p):
        return np.asarray(q, dtype=float), np.asarray(p, dtype=float)


def request_from(traj: Trajectories, n: int = 4, length: int | None = None, seed: int = 0):
    length = length or traj.length
    tau = traj.tau[:n, :length]
    if tau.shape[1] < length:  # longer than the data: repeat the torques
        tau = np.concatenate([tau] * (length // tau.shape[1] + 1), axis=1)[:, :length]
    return SampleRequest(
        arm=None, q0=traj.q[:n, 0], p0=traj.p[:n, 0], tau=tau, dt=traj.dt, seed=seed
    )


def randomise_modulation(net: torch.nn.Module) -> None:
    """adaLN-Zero starts every block as the identity; give the modulations weights."""
    gen = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for name, param in net.named_parameters():
            if "modulation" in name:
                param.copy_(0.3 * torch.randn(param.shape, generator=gen))
