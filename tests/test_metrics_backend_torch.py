"""The torch backend agrees with the numpy reference and is differentiable end to end."""

import inspect

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from scipy.ndimage import gaussian_filter1d  # noqa: E402

import hamcheck.metrics as M  # noqa: E402
import hamcheck.metrics.torch_backend as MT  # noqa: E402
from hamcheck.errors import InputError  # noqa: E402
from hamcheck.metrics.residuals import ROBUST  # noqa: E402
from metrics_hamiltonians import (  # noqa: E402
    NumpyPendulums,
    random_quadratic,
    random_trajectories,
    torch_pendulums,
)

RTOL = 1e-6
ROBUST_CASES = [
    dict(smooth_sigma=0.0),
    dict(smooth_sigma=0.6, delta=0.5),
    dict(smooth_sigma=1.0),
    dict(smooth_sigma=2.5, scale_q=[0.5, 2.0, 1e-5], scale_p=0.3, floor=1e-2),
]


def _tt(traj):
    return MT.TensorTrajectories(
        torch.tensor(traj.q), torch.tensor(traj.p), torch.tensor(traj.tau), traj.dt
    )


@pytest.mark.parametrize("length", [2, 3, 40, 41])
def test_numerics_match_numpy_and_scipy(length):
    x = np.random.default_rng(length).normal(size=(3, length, 2))
    xt = torch.tensor(x)
    np.testing.assert_allclose(
        MT.gradient(xt, 0.1).detach().numpy(), np.gradient(x, 0.1, axis=1), rtol=1e-14
    )
    for sigma in (0.3, 1.0, 2.5, 7.0):  # 7: kernel radius 28 wider than the series
        np.testing.assert_allclose(
            MT.gaussian_filter1d(xt, sigma).detach().numpy(),
            gaussian_filter1d(x, sigma, axis=1, mode="nearest"),
            rtol=1e-12,
            atol=1e-15,
        )
    np.testing.assert_allclose(
        MT.median(xt, dim=1).detach().numpy(), np.median(x, axis=1), rtol=1e-15
    )


def test_median_even_count_is_numpys_not_torchs():
    x = torch.tensor([[4.0, 1.0, 3.0, 2.0]], dtype=torch.float64)
    assert MT.median(x).item() == 2.5
    assert torch.median(x, dim=1).values.item() == 2.0  # why we do not use torch.median


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("length", [40, 41])
def test_agrees_with_numpy_on_random_trajectories(seed, length):
    rng = np.random.default_rng(seed)
    traj = random_trajectories(rng, length=length)
    unforced = random_trajectories(rng, length=length, forced=False)
    other = random_trajectories(rng, length=length)
    quad = random_quadratic(rng, 3)
    pairs = [
        (quad, quad),  # the numpy QuadraticHamiltonian, converted to its torch twin
        (NumpyPendulums(), torch_pendulums),  # autograd of a batched torch function
    ]
    for h_np, h_torch in pairs:
        for name in ("hamres", "power_residual"):
            ref = getattr(M, name)(traj, h_np)
            got = getattr(MT, name)(_tt(traj), h_torch).detach().numpy()
            np.testing.assert_allclose(got, ref, rtol=RTOL, err_msg=name)
        scales = dict(scale_q=[0.5, 2.0, 1e-3], scale_p=0.3)  # the authors' normalised form
        np.testing.assert_allclose(
            MT.hamres(_tt(traj), h_torch, **scales).detach().numpy(),
            M.hamres(traj, h_np, **scales),
            rtol=RTOL,
        )
        for kw in ROBUST_CASES:
            ref = M.hamres_robust(traj, h_np, **kw)
            np.testing.assert_allclose(
                MT.hamres_robust(_tt(traj), h_torch, **kw).detach().numpy(),
                ref,
                rtol=RTOL,
                err_msg=str(kw),
            )
        np.testing.assert_allclose(
            MT.energy_drift(_tt(unforced), h_torch).detach().numpy(),
            M.energy_drift(unforced, h_np),
            rtol=RTOL,
        )
        assert torch.isnan(MT.energy_drift(_tt(traj), h_torch)).all()
        np.testing.assert_allclose(
            MT.power_residual(_tt(unforced), h_torch).detach().numpy(),
            M.power_residual(unforced, h_np),
            rtol=RTOL,
        )
    for name, kw in (("rmse", {}), ("nmse", {}), ("nmse", {"normalise": "generated"})):
        ref = getattr(M, name)(traj, other, **kw)
        got = getattr(MT, name)(_tt(traj), _tt(other), **kw)
        for b in ("q", "p"):
            np.testing.assert_allclose(got[b].numpy(), ref[b], rtol=RTOL)


def test_nmse_flags_constant_reference_like_numpy():
    ref = MT.TensorTrajectories(torch.zeros(2, 5, 1), torch.ones(2, 5, 1), torch.zeros(2, 5, 1), 1)
    with pytest.warns(M.DegenerateReferenceWarning):
        out = MT.nmse(ref, ref, with_mask=True)
    assert torch.isnan(out["q"]).all() and not out["q_used"].any()


def _gradcheck_tensors(seed, length=7, forced=True):
    rng = np.random.default_rng(seed)
    traj = random_trajectories(rng, n=2, length=length, dof=2, forced=forced)
    q = torch.tensor(traj.q, requires_grad=True)
    p = torch.tensor(traj.p, requires_grad=True)
    return q, p, torch.tensor(traj.tau), traj.dt


@pytest.mark.parametrize("length", [7, 8])
def test_gradcheck_residual_metrics_wrt_states(length):
    q, p, tau, dt = _gradcheck_tensors(3, length)
    for name, kw in (
        ("hamres", {}),
        ("hamres_robust", {}),
        ("hamres_robust", dict(smooth_sigma=0.0, delta=0.3, scale_q=0.5)),
        ("power_residual", {}),
    ):
        fn = getattr(MT, name)

        def f(q, p, fn=fn, kw=kw):
            return fn(MT.TensorTrajectories(q, p, tau, dt), torch_pendulums, **kw)

        assert torch.autograd.gradcheck(f, (q, p), eps=1e-6, atol=1e-6, rtol=1e-5), name


def test_gradcheck_accuracy_and_drift():
    q, p, tau, dt = _gradcheck_tensors(4, forced=False)
    ref_q, ref_p = q.detach() + 0.3, p.detach() - 0.2

    def acc(q, p):
        pred = MT.TensorTrajectories(q, p, tau, dt)
        ref = MT.TensorTrajectories(ref_q, ref_p, tau, dt)
        r, n = MT.rmse(pred, ref), MT.nmse(pred, ref)
        return torch.cat([r["q"], r["p"], n["q"], n["p"]])

    def drift(q, p):
        return MT.energy_drift(MT.TensorTrajectories(q, p, tau, dt), torch_pendulums)

    assert torch.autograd.gradcheck(acc, (q, p), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(drift, (q, p), eps=1e-6, atol=1e-6)


def test_gradients_reach_a_learned_hamiltonians_parameters():
    # A tiny MLP Hamiltonian; gradcheck w.r.t. its weights (a training-loss use).
    gen = torch.Generator().manual_seed(0)
    w1 = torch.randn(4, 8, generator=gen, dtype=torch.float64, requires_grad=True)
    w2 = torch.randn(8, generator=gen, dtype=torch.float64, requires_grad=True)
    q, p, tau, dt = _gradcheck_tensors(5)
    q, p = q.detach(), p.detach()

    def loss(w1, w2):
        def mlp(q, p):
            return torch.tanh(torch.cat([q, p], -1) @ w1) @ w2 + 0.5 * (p**2).sum(-1)

        return MT.hamres_robust(MT.TensorTrajectories(q, p, tau, dt), mlp).mean()

    assert torch.autograd.gradcheck(loss, (w1, w2), eps=1e-6, atol=1e-6, rtol=1e-5)
    with torch.no_grad():  # evaluation mode still works (∂H taken internally, then detached)
        value = loss(w1, w2)
    assert not value.requires_grad and value.item() == pytest.approx(loss(w1, w2).item())


def test_numpy_returning_hamiltonian_is_refused():
    q, p, tau, dt = _gradcheck_tensors(0)
    with pytest.raises(InputError, match="not a tensor"):
        MT.hamres(MT.TensorTrajectories(q.detach(), p.detach(), tau, dt), NumpyPendulums())


def test_accepts_numpy_trajectories_and_float32():
    traj = random_trajectories(np.random.default_rng(9))
    h = random_quadratic(np.random.default_rng(9), 3)
    np.testing.assert_allclose(MT.hamres(traj, h).detach().numpy(), M.hamres(traj, h), rtol=1e-12)
    arrays = (torch.tensor(a, dtype=torch.float32) for a in (traj.q, traj.p, traj.tau))
    t32 = MT.TensorTrajectories(*arrays, traj.dt)
    out = MT.hamres_robust(t32, h)
    assert out.dtype == torch.float32
    np.testing.assert_allclose(out.numpy(), M.hamres_robust(traj, h), rtol=1e-3)


def test_robust_defaults_are_the_numpy_cores():
    params = inspect.signature(MT.hamres_robust).parameters
    assert {k: params[k].default for k in ROBUST} == ROBUST
