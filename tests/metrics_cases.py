"""Hand-derivable trajectories shared by the metric tests."""

from __future__ import annotations

import numpy as np

from hamcheck import Trajectories


def oscillator(m=2.0, k=8.0, amp=0.7, phase=0.3, dt=1e-2, steps=400, offset_p=0.0):
    """Exact solution of H = p²/2m + kq²/2: q = A cos(ωt+φ), p = -mAω sin(ωt+φ), τ = 0."""
    omega = np.sqrt(k / m)
    theta = omega * np.arange(steps) * dt + phase
    q = amp * np.cos(theta)
    p = -m * amp * omega * np.sin(theta) + offset_p
    z = np.zeros((1, steps, 1))
    return Trajectories(q[None, :, None], p[None, :, None], z, dt), omega, theta


def constant_force(m=1.5, force=0.8, dt=1e-2, steps=9, mass_in_q=None):
    """A free particle pushed by τ = F: q = F t²/2m, p = F t (exact; k = 0).

    ``mass_in_q`` builds q with a different mass m' (an inconsistent trajectory).
    """
    t = np.arange(steps) * dt
    mq = m if mass_in_q is None else mass_in_q
    q = force * t**2 / (2 * mq)
    p = force * t
    tau = np.full((1, steps, 1), force)
    return Trajectories(q[None, :, None], p[None, :, None], tau, dt)
