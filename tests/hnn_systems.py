"""Closed-form Hamiltonian systems for the HNN tests: a harmonic oscillator and a planar
two-link arm whose mass matrix is written out by hand (no MuJoCo, no Pinocchio).

Each system has a numpy side (the Hamiltonian protocol: ``energy``, ``grad``) and a torch
``torch_energy`` (for the guidance energy and rollout tests), plus a vectorised RK4
simulator that produces "exact" trajectories with piecewise-constant torques.
"""

from __future__ import annotations

import numpy as np
import torch

from hamcheck.types import Trajectories


class Oscillator:
    """H = p²/(2m) + k q²/2 per coordinate (separable, V matters)."""

    def __init__(self, dof: int = 1, m: float = 1.5, k: float = 4.0) -> None:
        self.dof, self.m, self.k = dof, m, k

    def energy(self, q, p):
        q, p = np.asarray(q), np.asarray(p)
        return (p**2 / (2 * self.m) + 0.5 * self.k * q**2).sum(-1)

    def grad(self, q, p):
        return self.k * np.asarray(q, dtype=float), np.asarray(p, dtype=float) / self.m

    def torch_energy(self, q, p):
        return (p**2 / (2 * self.m) + 0.5 * self.k * q**2).sum(-1)


class TwoLinkArm:
    """H = ½ pᵀ M(q)⁻¹ p for a planar 2-link chain without gravity (V constant)."""

    dof = 2

    def __init__(self, m1=1.0, m2=0.8, l1=0.5, c1=0.25, c2=0.25, i1=0.02, i2=0.015) -> None:
        self.m1, self.m2, self.l1, self.c1, self.c2, self.i1, self.i2 = m1, m2, l1, c1, c2, i1, i2

    def _entries(self, cos2, lib):
        a = self.i1 + self.i2 + self.m1 * self.c1**2 + self.m2 * (self.l1**2 + self.c2**2)
        m11 = a + 2 * self.m2 * self.l1 * self.c2 * cos2
        m12 = self.i2 + self.m2 * (self.c2**2 + self.l1 * self.c2 * cos2)
        m22 = self.i2 + self.m2 * self.c2**2 + 0 * cos2
        return m11, m12, m22

    def mass_matrix(self, q):
        q = np.asarray(q, dtype=float)
        m11, m12, m22 = self._entries(np.cos(q[..., 1]), np)
        return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)

    def _qdot(self, q, p, lib):
        m11, m12, m22 = self._entries(lib.cos(q[..., 1]), lib)
        det = m11 * m22 - m12**2
        v1 = (m22 * p[..., 0] - m12 * p[..., 1]) / det
        v2 = (-m12 * p[..., 0] + m11 * p[..., 1]) / det
        return v1, v2

    def energy(self, q, p):
        q, p = np.asarray(q, dtype=float), np.asarray(p, dtype=float)
        v1, v2 = self._qdot(q, p, np)
        return 0.5 * (p[..., 0] * v1 + p[..., 1] * v2)

    def grad(self, q, p):
        q, p = np.asarray(q, dtype=float), np.asarray(p, dtype=float)
        v1, v2 = self._qdot(q, p, np)
        s = self.m2 * self.l1 * self.c2 * np.sin(q[..., 1])
        # ∂H/∂q2 = −½ q̇ᵀ (∂M/∂q2) q̇ with ∂M11 = −2s, ∂M12 = −s, ∂M22 = 0.
        dq2 = s * v1**2 + s * v1 * v2
        dh_dq = np.stack([np.zeros_like(dq2), dq2], -1)
        return dh_dq, np.stack([v1, v2], -1)

    def torch_energy(self, q, p):
        v1, v2 = self._qdot(q, p, torch)
        return 0.5 * (p[..., 0] * v1 + p[..., 1] * v2)


def sinusoidal_torques(rng, n, length, dof, dt, amp=0.5):
    t = np.arange(length) * dt
    a = rng.uniform(0, amp, size=(n, 1, dof, 5))
    w = rng.uniform(0, 6 * np.pi, size=(n, 1, dof, 5))
    ph = rng.uniform(0, 2 * np.pi, size=(n, 1, dof, 5))
    return (a * np.sin(w * t[None, :, None, None] + ph)).sum(-1)


def simulate(system, n=16, length=200, dt=1e-3, seed=0, torque=True, substeps=4, hold="zoh"):
    """RK4 with ``substeps`` sub-steps per recorded step. Torques: ``hold="zoh"`` holds τ_i
    over step i -> i+1; ``"linear"`` interpolates linearly between the samples."""
    rng = np.random.default_rng(seed)
    d = system.dof
    q = rng.uniform(-np.pi / 3, np.pi / 3, size=(n, d))
    qdot0 = rng.uniform(-np.pi / 3, np.pi / 3, size=(n, d))
    if hasattr(system, "mass_matrix"):
        p = np.einsum("nij,nj->ni", system.mass_matrix(q), qdot0)
    else:
        p = system.m * qdot0
    tau = sinusoidal_torques(rng, n, length, d, dt) if torque else np.zeros((n, length, d))
    qs, ps = [q], [p]

    def f(q, p, u):
        dq, dp = system.grad(q, p)
        return dp, u - dq

    h = dt / substeps
    for i in range(length - 1):
        ua, ub = tau[:, i], tau[:, i + 1] if hold == "linear" else tau[:, i]
        for k in range(substeps):

            def u(frac, k=k, ua=ua, ub=ub):  # torque at (k + frac) * h into the step
                s = (k + frac) / substeps
                return (1 - s) * ua + s * ub

            k1 = f(q, p, u(0.0))
            k2 = f(q + h / 2 * k1[0], p + h / 2 * k1[1], u(0.5))
            k3 = f(q + h / 2 * k2[0], p + h / 2 * k2[1], u(0.5))
            k4 = f(q + h * k3[0], p + h * k3[1], u(1.0))
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            p = p + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        qs.append(q)
        ps.append(p)
    return Trajectories(q=np.stack(qs, 1), p=np.stack(ps, 1), tau=tau, dt=dt)
