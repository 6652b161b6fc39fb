"""The JAX backend and JaxHamiltonian agree with the numpy reference and are differentiable."""

import inspect
from typing import Any, NamedTuple

import numpy as np
import pytest

jax = pytest.importorskip("jax")

import jax.numpy as jnp  # noqa: E402
from scipy.ndimage import gaussian_filter1d  # noqa: E402

import hamcheck.metrics as M  # noqa: E402
import hamcheck.metrics.jax_backend as MJ  # noqa: E402
from conftest import run_python  # noqa: E402
from hamcheck import Trajectories  # noqa: E402
from hamcheck.metrics.residuals import ROBUST  # noqa: E402
from metrics_hamiltonians import (  # noqa: E402
    NumpyPendulums,
    jax_pendulums,
    random_quadratic,
    random_trajectories,
)

RTOL = 1e-6


@pytest.fixture(autouse=True)
def float64():
    # float64 for these tests only; the module itself never changes JAX's global config
    with jax.enable_x64(True):
        yield


def _jt(traj):
    return MJ.JaxTrajectories(
        jnp.asarray(traj.q), jnp.asarray(traj.p), jnp.asarray(traj.tau), traj.dt
    )


@pytest.mark.parametrize("length", [2, 3, 40, 41])
def test_numerics_match_numpy_and_scipy(length):
    x = np.random.default_rng(length).normal(size=(3, length, 2))
    xj = jnp.asarray(x)
    np.testing.assert_allclose(MJ.gradient(xj, 0.1), np.gradient(x, 0.1, axis=1), rtol=1e-14)
    for sigma in (0.3, 1.0, 2.5, 7.0):
        np.testing.assert_allclose(
            MJ.gaussian_filter1d(xj, sigma),
            gaussian_filter1d(x, sigma, axis=1, mode="nearest"),
            rtol=1e-12,
            atol=1e-15,
        )
    np.testing.assert_allclose(MJ.median(xj, axis=1), np.median(x, axis=1), rtol=1e-15)


def test_jax_hamiltonian_plugs_into_the_numpy_core():
    rng = np.random.default_rng(0)
    q, p = rng.normal(size=(2, 4, 7, 3))
    H = MJ.JaxHamiltonian(jax_pendulums)
    ref = NumpyPendulums()
    dq, dp = H.grad(q, p)
    assert isinstance(dq, np.ndarray) and dq.dtype == np.float64 and dq.shape == q.shape
    np.testing.assert_allclose(dq, ref.grad(q, p)[0], rtol=1e-12)
    np.testing.assert_allclose(dp, ref.grad(q, p)[1], rtol=1e-12)
    np.testing.assert_allclose(H.energy(q, p), ref.energy(q, p), rtol=1e-12)
    assert H.energy(q[0, 0], p[0, 0]).shape == ()  # any leading axes, including none
    traj = random_trajectories(rng)
    np.testing.assert_allclose(M.hamres_robust(traj, H), M.hamres_robust(traj, ref), rtol=1e-10)


def test_jax_hamiltonian_is_float64_on_numpy_input_even_with_x64_off():
    code = """
import numpy as np, jax
import hamcheck.metrics.jax_backend as MJ
assert not jax.config.jax_enable_x64
H = MJ.JaxHamiltonian(lambda q, p: 0.5 * (p @ p) + 0.5 * (q @ q))
q = np.full((2, 3), 1 + 1e-12)
dq, dp = H.grad(q, q)
print(dq.dtype, abs(dq[0, 0] - (1 + 1e-12)) < 1e-15, jax.config.jax_enable_x64)
"""
    res = run_python(code, env={"JAX_ENABLE_X64": "0"})
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["float64", "True", "False"]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("length", [40, 41])
def test_agrees_with_numpy_on_random_trajectories(seed, length):
    rng = np.random.default_rng(seed)
    traj = random_trajectories(rng, length=length)
    unforced = random_trajectories(rng, length=length, forced=False)
    other = random_trajectories(rng, length=length)
    quad = random_quadratic(rng, 3)
    for h_np, h_jax in ((quad, quad), (NumpyPendulums(), jax_pendulums)):
        for name in ("hamres", "power_residual"):
            np.testing.assert_allclose(
                getattr(MJ, name)(_jt(traj), h_jax), getattr(M, name)(traj, h_np), rtol=RTOL
            )
        scales = dict(scale_q=[0.5, 2.0, 1e-3], scale_p=0.3)  # the authors' normalised form
        np.testing.assert_allclose(
            MJ.hamres(_jt(traj), h_jax, **scales), M.hamres(traj, h_np, **scales), rtol=RTOL
        )
        for kw in (
            dict(smooth_sigma=0.0),
            dict(smooth_sigma=1.0),
            dict(smooth_sigma=2.5, delta=0.5, scale_q=[0.5, 2.0, 1e-5], scale_p=0.3, floor=1e-2),
        ):
            np.testing.assert_allclose(
                MJ.hamres_robust(_jt(traj), h_jax, **kw),
                M.hamres_robust(traj, h_np, **kw),
                rtol=RTOL,
                err_msg=str(kw),
            )
        np.testing.assert_allclose(
            MJ.energy_drift(_jt(unforced), h_jax), M.energy_drift(unforced, h_np), rtol=RTOL
        )
        assert np.isnan(np.asarray(MJ.energy_drift(_jt(traj), h_jax))).all()
    for name, kw in (("rmse", {}), ("nmse", {}), ("nmse", {"normalise": "generated"})):
        ref = getattr(M, name)(traj, other, **kw)
        got = getattr(MJ, name)(_jt(traj), _jt(other), **kw)
        for b in ("q", "p"):
            np.testing.assert_allclose(got[b], ref[b], rtol=RTOL)


@pytest.mark.parametrize(
    "name,kw",
    [
        ("hamres", {}),
        ("hamres_robust", {}),
        ("hamres_robust", dict(smooth_sigma=0.0, delta=0.3)),
        ("power_residual", {}),
    ],
)
def test_jax_grad_matches_finite_differences_of_the_numpy_metric(name, kw):
    # d/dε of Σ_n metric(q + εv, p + εw) at 0, by jax.grad (through jit + vmap + grad of H)
    # versus a central difference of the numpy reference.
    rng = np.random.default_rng(7)
    traj = random_trajectories(rng, n=3, length=12, dof=2)
    v, w = rng.normal(size=(2, *traj.q.shape))
    H_np, H_jax = NumpyPendulums(), MJ.JaxHamiltonian(jax_pendulums)
    tau, dt = jnp.asarray(traj.tau), traj.dt

    def total(q, p):
        return getattr(MJ, name)(MJ.JaxTrajectories(q, p, tau, dt), H_jax, **kw).sum()

    gq, gp = jax.jit(jax.grad(total, argnums=(0, 1)))(jnp.asarray(traj.q), jnp.asarray(traj.p))
    directional = float(jnp.sum(gq * v) + jnp.sum(gp * w))

    def numpy_total(eps):
        shifted = MJ.JaxTrajectories(traj.q + eps * v, traj.p + eps * w, traj.tau, dt)
        return getattr(M, name)(shifted, H_np, **kw).sum()

    h = 1e-6
    fd = (numpy_total(h) - numpy_total(-h)) / (2 * h)
    assert directional == pytest.approx(fd, rel=1e-5)


def test_metrics_are_jittable():
    rng = np.random.default_rng(2)
    traj = random_trajectories(rng)
    f = jax.jit(
        lambda q, p: MJ.hamres_robust(MJ.JaxTrajectories(q, p, traj.tau, traj.dt), jax_pendulums)
    )
    np.testing.assert_allclose(
        f(jnp.asarray(traj.q), jnp.asarray(traj.p)),
        M.hamres_robust(traj, NumpyPendulums()),
        rtol=RTOL,
    )


def test_robust_defaults_are_the_numpy_cores():
    params = inspect.signature(MJ.hamres_robust).parameters
    assert {k: params[k].default for k in ROBUST} == ROBUST


class _DampedJaxTrajectories(NamedTuple):
    """JaxTrajectories plus the arm's own force f_arm (a damped arm)."""

    q: Any
    p: Any
    tau: Any
    dt: float
    f_arm: Any


def _numpy_raw_hamres_and_power(q, p, force, dt, H):
    """Raw HamRes and the power-balance residual written out with numpy.gradient, τ + f_arm
    as the generalised force (docs/metrics.md, the port-Hamiltonian form)."""
    dh_dq, dh_dp = H.grad(q, p)
    qdot, pdot = np.gradient(q, dt, axis=1), np.gradient(p, dt, axis=1)
    r_q, r_p = dh_dp - qdot, dh_dq - (force - pdot)
    raw = np.mean((r_q**2).sum(axis=2) + (r_p**2).sum(axis=2), axis=1)
    h = H.energy(q, p)
    power = (qdot * force).sum(axis=2)
    mismatch = np.mean(np.abs(np.gradient(h, dt, axis=1) - power), axis=1)
    unforced = np.all(force == 0, axis=(1, 2))
    duration = (q.shape[1] - 1) * dt
    den = np.where(unforced, np.mean(np.abs(h), axis=1) / duration, np.mean(np.abs(power), axis=1))
    return raw, mismatch / den


@pytest.mark.parametrize("seed", [0, 1])
def test_damped_arm_residuals_and_power_follow_tau_plus_f_arm(seed):
    """With the arm's own force f_arm, ṗ = −∂H/∂q + τ + f_arm: the JAX metrics equal numpy
    written out with τ + f_arm, and differ from the same states scored without f_arm."""
    rng = np.random.default_rng(seed)
    traj = random_trajectories(rng, length=41)
    f_arm = -0.8 * np.gradient(traj.q, traj.dt, axis=1) + rng.normal(scale=0.5, size=traj.q.shape)
    damped = _DampedJaxTrajectories(
        jnp.asarray(traj.q), jnp.asarray(traj.p), jnp.asarray(traj.tau), traj.dt,
        jnp.asarray(f_arm),
    )  # fmt: skip
    quad = random_quadratic(rng, 3)
    for h_np, h_jax in ((quad, quad), (NumpyPendulums(), jax_pendulums)):
        raw, power = _numpy_raw_hamres_and_power(traj.q, traj.p, traj.tau + f_arm, traj.dt, h_np)
        got_raw, got_power = MJ.hamres(damped, h_jax), MJ.power_residual(damped, h_jax)
        np.testing.assert_allclose(got_raw, raw, rtol=1e-10, err_msg="hamres with f_arm")
        np.testing.assert_allclose(got_power, power, rtol=1e-10, err_msg="power with f_arm")
        plain_raw, plain_power = _numpy_raw_hamres_and_power(
            traj.q, traj.p, traj.tau, traj.dt, h_np
        )
        assert np.all(np.abs(np.asarray(got_raw) / plain_raw - 1) > 1e-3)  # f_arm counts
        assert np.all(np.abs(np.asarray(got_power) / plain_power - 1) > 1e-3)
        numpy_damped = Trajectories(traj.q, traj.p, traj.tau, traj.dt, f_arm=f_arm)
        for kw in ({}, dict(smooth_sigma=0.0, scale_q=[0.5, 2.0, 1.0], scale_p=0.3)):
            np.testing.assert_allclose(
                MJ.hamres_robust(damped, h_jax, **kw),
                M.hamres_robust(numpy_damped, h_np, **kw),
                rtol=RTOL,
                err_msg=f"hamres_robust with f_arm {kw}",
            )
        # a hamcheck.Trajectories carrying f_arm goes through the JAX backend the same way
        np.testing.assert_allclose(MJ.hamres(numpy_damped, h_jax), raw, rtol=1e-10)


def _damped_oscillators(n=5, steps=41, dt=5e-3):
    """Exact solutions x_j = e^{−γ_j t} cos(ω_j t + φ) of m_j ẍ + c_j ẋ + k_j x = 0 (three
    uncoupled coordinates, n phases φ), unforced (τ = 0), with the damping as the arm's own
    force f_arm = −c ẋ. [5, 41, 3] like the other tests here, so JAX compiles nothing new."""
    m, k, c = np.array([2.0, 1.0, 0.5]), np.array([8.0, 3.0, 2.0]), np.array([0.4, 0.3, 0.2])
    t = np.arange(steps)[None, :, None] * dt
    gamma = c / (2 * m)
    omega = np.sqrt(k / m - gamma**2)
    theta = omega * t + np.linspace(0, 2.5, n)[:, None, None]
    x = np.exp(-gamma * t) * np.cos(theta)
    v = -np.exp(-gamma * t) * (gamma * np.cos(theta) + omega * np.sin(theta))
    return x, m * v, -c * v, dt, M.QuadraticHamiltonian(m, k)


def test_damped_oscillator_scores_at_the_floor_only_with_f_arm():
    """The exact damped solution: HamRes at the stencil's floor and dH/dt = q̇·f_arm only
    with f_arm; without it r_p is the damping force c ẋ itself. τ = 0 but f_arm ≠ 0, so the
    trajectory is forced (power normaliser mean|P|, energy drift NaN)."""
    q, p, f_arm, dt, H = _damped_oscillators()
    zero = jnp.zeros(q.shape)
    damped = _DampedJaxTrajectories(jnp.asarray(q), jnp.asarray(p), zero, dt, jnp.asarray(f_arm))
    plain = _DampedJaxTrajectories(damped.q, damped.p, zero, dt, None)
    raw, without = np.asarray(MJ.hamres(damped, H)), np.asarray(MJ.hamres(plain, H))
    assert np.all(raw < 1e-3 * without), (raw, without)
    # without f_arm, r_p = c ẋ + (stencil error): HamRes ≈ mean_t Σ_j (c_j ẋ_j)² = mean Σ f_arm²
    np.testing.assert_allclose(without, np.mean((f_arm**2).sum(axis=2), axis=1), rtol=1e-2)
    robust = np.asarray(MJ.hamres_robust(damped, H))
    assert np.all(robust < 1e-8) and np.all(np.asarray(MJ.hamres_robust(plain, H)) > 1e-2)
    power = np.asarray(MJ.power_residual(damped, H))
    assert np.all(power < 2e-3), power
    _, expected_power = _numpy_raw_hamres_and_power(q, p, f_arm, dt, H)
    np.testing.assert_allclose(power, expected_power, rtol=1e-8)
    assert np.isnan(np.asarray(MJ.energy_drift(damped, H))).all()  # τ + f_arm ≠ 0: forced
