"""Every backend reads the arm's own force f_arm: ṗ = −∂H/∂q + τ + f_arm (port-Hamiltonian).

numpy, torch and JAX are each checked against residuals written out here by hand with τ + f_arm,
on a random trajectory and on the exact solution of a damped oscillator, where HamRes is at the
stencil's floor only when f_arm is counted. A backend that scores τ alone fails both.
"""

from __future__ import annotations

import contextlib
from typing import Any, NamedTuple

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

import hamcheck.metrics as M
from hamcheck import Trajectories

BACKENDS = ["numpy", "torch", "jax"]
M_DIAG, K_DIAG = np.array([2.0, 1.0, 0.5]), np.array([8.0, 3.0, 2.0])


class _Damped(NamedTuple):
    """A backend's own container, with the arm's force beside tau."""

    q: Any
    p: Any
    tau: Any
    dt: float
    f_arm: Any


class _Backend:
    """One backend's metrics, fed its own arrays, with numpy results."""

    def __init__(self, name: str):
        self.name = name
        if name == "numpy":
            self.module, self.convert = M, np.asarray
        elif name == "torch":
            torch = pytest.importorskip("torch")
            self.module = pytest.importorskip("hamcheck.metrics.torch_backend")
            self.convert = torch.as_tensor
        else:
            jnp = pytest.importorskip("jax.numpy")
            self.module = pytest.importorskip("hamcheck.metrics.jax_backend")
            self.convert = jnp.asarray

    def precision(self):
        if self.name != "jax":
            return contextlib.nullcontext()
        import jax

        return jax.enable_x64(True)

    def containers(self, q, p, tau, dt, f_arm):
        """The trajectory with f_arm as a hamcheck.Trajectories and as this backend's arrays."""
        with self.precision():
            own = _Damped(*(self.convert(a) for a in (q, p, tau)), dt, self.convert(f_arm))
        return [Trajectories(q, p, tau, dt, f_arm=f_arm), own]

    def __call__(self, metric: str, traj, h, **kw) -> np.ndarray:
        with self.precision():
            out = getattr(self.module, metric)(traj, h, **kw)
            return np.asarray(out.detach() if hasattr(out, "detach") else out)


@pytest.fixture(params=BACKENDS)
def backend(request) -> _Backend:
    return _Backend(request.param)


def _by_hand(q, p, force, dt, sigma=None):
    """(raw HamRes, robust HamRes with scales 1 and δ = 1, power residual) of
    H = Σ p²/2m + k q²/2 under the generalised force ``force``, from numpy and scipy alone."""
    if sigma:
        q, p = (gaussian_filter1d(x, sigma, axis=1, mode="nearest") for x in (q, p))
    qdot, pdot = np.gradient(q, dt, axis=1), np.gradient(p, dt, axis=1)
    r_q = p / M_DIAG - qdot
    r_p = K_DIAG * q - (force - pdot)
    raw = np.mean((r_q**2).sum(axis=2) + (r_p**2).sum(axis=2), axis=1)

    def phi(x):  # the pseudo-Huber loss at δ = 1
        return x**2 / (np.sqrt(1 + x**2) + 1)

    robust = np.median(phi(r_q).mean(axis=2) + phi(r_p).mean(axis=2), axis=1)
    h = (p**2 / (2 * M_DIAG)).sum(axis=2) + (K_DIAG * q**2 / 2).sum(axis=2)
    power = (qdot * force).sum(axis=2)
    mismatch = np.mean(np.abs(np.gradient(h, dt, axis=1) - power), axis=1)
    return raw, robust, mismatch / np.mean(np.abs(power), axis=1)


def _random(seed: int):
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(scale=0.05, size=(4, 23, 3)), axis=1)
    p = np.cumsum(rng.normal(scale=0.05, size=(4, 23, 3)), axis=1)
    tau = rng.normal(size=q.shape)
    f_arm = -0.8 * np.gradient(q, 0.01, axis=1) + rng.normal(scale=0.5, size=q.shape)
    return q, p, tau, 0.01, f_arm


@pytest.mark.parametrize("seed", [0, 1])
def test_residual_metrics_use_tau_plus_f_arm(backend, seed):
    q, p, tau, dt, f_arm = _random(seed)
    H = M.QuadraticHamiltonian(M_DIAG, K_DIAG)
    raw, _, power = _by_hand(q, p, tau + f_arm, dt)
    plain_raw, _, plain_power = _by_hand(q, p, tau, dt)
    assert np.all(np.abs(raw / plain_raw - 1) > 1e-2)  # f_arm moves every row
    for sigma in (0.0, 1.0):
        robust = _by_hand(q, p, tau + f_arm, dt, sigma)[1]
        assert np.all(np.abs(robust / _by_hand(q, p, tau, dt, sigma)[1] - 1) > 1e-2)
        for traj in backend.containers(q, p, tau, dt, f_arm):
            got = backend("hamres_robust", traj, H, smooth_sigma=sigma)
            np.testing.assert_allclose(got, robust, rtol=1e-10, err_msg=f"robust, σ={sigma}")
    for traj in backend.containers(q, p, tau, dt, f_arm):
        np.testing.assert_allclose(backend("hamres", traj, H), raw, rtol=1e-10)
        normalised = backend("hamres", traj, H, scale_q=1.0, scale_p=1.0)
        np.testing.assert_allclose(normalised, raw / 3, rtol=1e-10)  # mean over d = 3
        np.testing.assert_allclose(backend("power_residual", traj, H), power, rtol=1e-10)
    assert np.all(np.abs(power / plain_power - 1) > 1e-3)


def _damped_oscillators(n=4, steps=41, dt=5e-3):
    """x_j = e^{−γ_j t} cos(ω_j t + φ) solves m_j ẍ + c_j ẋ + k_j x = 0 exactly: unforced
    (τ = 0), the damping −c ẋ being the arm's own force f_arm."""
    c = np.array([0.4, 0.3, 0.2])
    t = np.arange(steps)[None, :, None] * dt
    gamma = c / (2 * M_DIAG)
    omega = np.sqrt(K_DIAG / M_DIAG - gamma**2)
    theta = omega * t + np.linspace(0, 2.5, n)[:, None, None]
    x = np.exp(-gamma * t) * np.cos(theta)
    v = -np.exp(-gamma * t) * (gamma * np.cos(theta) + omega * np.sin(theta))
    return x, M_DIAG * v, np.zeros_like(x), dt, -c * v


def test_an_exact_damped_solution_scores_at_the_floor_only_with_f_arm(backend):
    q, p, tau, dt, f_arm = _damped_oscillators()
    H = M.QuadraticHamiltonian(M_DIAG, K_DIAG)
    without = Trajectories(q, p, tau, dt)
    plain_raw = backend("hamres", without, H)
    # without f_arm, r_p is the damping force c ẋ itself (plus the stencil's error)
    np.testing.assert_allclose(plain_raw, np.mean((f_arm**2).sum(axis=2), axis=1), rtol=1e-2)
    assert np.all(backend("hamres_robust", without, H) > 1e-3)
    for traj in backend.containers(q, p, tau, dt, f_arm):
        assert np.all(backend("hamres", traj, H) < 1e-3 * plain_raw)
        assert np.all(backend("hamres_robust", traj, H) < 1e-8)
        assert np.all(backend("power_residual", traj, H) < 2e-3)  # dH/dt = q̇·f_arm
        # τ = 0 but τ + f_arm ≠ 0: forced, so there is no energy drift to report
        assert np.isnan(backend("energy_drift", traj, H)).all()
    assert np.isfinite(backend("energy_drift", without, H)).all()
