"""A non-quadratic test Hamiltonian written three ways: numpy (analytic ∂H), torch, JAX.

H(q, p) = Σ_j p_j² / (2 m_j(q)) + Σ_j (1 - cos q_j) + c S⁴/4,  S = Σ_j q_j,
m_j(q) = 1 + a sin²(q_j) + b S²   (configuration-dependent, coupled mass).
∂H/∂p_j = p_j / m_j
∂H/∂q_i = -a sin(2q_i) p_i² / (2 m_i²) - 2bS Σ_j p_j² / (2 m_j²) + sin q_i + c S³
"""

from __future__ import annotations

import numpy as np

A, B, C = 0.5, 0.2, 0.1


class NumpyPendulums:
    def _mass(self, q):
        s = q.sum(axis=-1, keepdims=True)
        return 1 + A * np.sin(q) ** 2 + B * s**2, s

    def energy(self, q, p):
        q, p = np.asarray(q), np.asarray(p)
        m, s = self._mass(q)
        return (
            np.sum(p**2 / (2 * m), axis=-1)
            + np.sum(1 - np.cos(q), axis=-1)
            + C * s[..., 0] ** 4 / 4
        )

    def grad(self, q, p):
        q, p = np.asarray(q), np.asarray(p)
        m, s = self._mass(q)
        kin = p**2 / (2 * m**2)
        dq = -A * np.sin(2 * q) * kin - 2 * B * s * kin.sum(axis=-1, keepdims=True)
        dq = dq + np.sin(q) + C * s**3
        return dq, p / m


def torch_pendulums(q, p):
    """The same H as a batched torch function (autograd gives ∂H)."""
    import torch

    s = q.sum(dim=-1, keepdim=True)
    m = 1 + A * torch.sin(q) ** 2 + B * s**2
    return (p**2 / (2 * m)).sum(-1) + (1 - torch.cos(q)).sum(-1) + C * s[..., 0] ** 4 / 4


def jax_pendulums(q, p):
    """The same H for ONE state as a JAX function (JaxHamiltonian vmaps it)."""
    import jax.numpy as jnp

    s = q.sum()
    m = 1 + A * jnp.sin(q) ** 2 + B * s**2
    return (p**2 / (2 * m)).sum() + (1 - jnp.cos(q)).sum() + C * s**4 / 4


def random_quadratic(rng, dof):
    from hamcheck.metrics import QuadraticHamiltonian

    a = rng.normal(size=(dof, dof))
    b = rng.normal(size=(dof, dof))
    return QuadraticHamiltonian(a @ a.T + dof * np.eye(dof), b @ b.T)


def random_trajectories(rng, n=5, length=41, dof=3, dt=0.01, forced=True):
    """Smooth-ish random states (a random walk) so residuals are O(1) but not wild."""
    from hamcheck import Trajectories

    q = np.cumsum(rng.normal(scale=0.05, size=(n, length, dof)), axis=1) + rng.normal(
        size=(n, 1, dof)
    )
    p = np.cumsum(rng.normal(scale=0.05, size=(n, length, dof)), axis=1) + rng.normal(
        size=(n, 1, dof)
    )
    tau = rng.normal(size=(n, length, dof)) if forced else np.zeros((n, length, dof))
    return Trajectories(q, p, tau, dt)
