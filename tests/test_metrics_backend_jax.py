"""The JAX backend and JaxHamiltonian agree with the numpy reference and are differentiable."""

import inspect

import numpy as np
import pytest

jax = pytest.importorskip("jax")

import jax.numpy as jnp  # noqa: E402
from scipy.ndimage import gaussian_filter1d  # noqa: E402

import hamcheck.metrics as M  # noqa: E402
import hamcheck.metrics.jax_backend as MJ  # noqa: E402
from conftest import run_python  # noqa: E402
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
