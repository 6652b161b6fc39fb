"""The one-step Hamiltonian prediction energy of eq. 11-12."""

import numpy as np
import pytest
import torch

from hamcheck.guidance.energy import hamiltonian_prediction_energy, momentum_hessian
from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN, hamiltonian_grad
from hnn_systems import Oscillator, TwoLinkArm, sinusoidal_torques


def _explicit_euler(energy, q0, p0, tau, dt):
    """The trajectory eq. 12 predicts exactly: explicit Euler with the same H and torques."""
    qs, ps = [q0], [p0]
    for i in range(tau.shape[1] - 1):
        dq, dp = hamiltonian_grad(energy, qs[-1], ps[-1])
        qs.append(qs[-1] + dt * dp)
        ps.append(ps[-1] + dt * (tau[:, i] - dq))
    return torch.stack(qs, 1).detach(), torch.stack(ps, 1).detach()


def _batch(system, n=3, length=40, dt=1e-2, seed=0):
    rng = np.random.default_rng(seed)
    d = system.dof
    q0 = torch.from_numpy(rng.uniform(-1, 1, size=(n, d)))
    p0 = torch.from_numpy(rng.uniform(-1, 1, size=(n, d)))
    tau = torch.from_numpy(sinusoidal_torques(rng, n, length, d, dt))
    q, p = _explicit_euler(system.torch_energy, q0, p0, tau, dt)
    return q, p, tau, dt


def _hnn():
    torch.manual_seed(0)
    m = SeparableHNN(HNNArchitecture(dof=2, width=16, depth=2)).double()
    return m.eval()


@pytest.mark.parametrize("system", [Oscillator(dof=2), TwoLinkArm(), _hnn()])
def test_zero_on_exact_discrete_trajectory_positive_when_perturbed(system):
    energy = system if isinstance(system, SeparableHNN) else system.torch_energy
    q, p, tau, dt = _batch(TwoLinkArm() if isinstance(system, SeparableHNN) else system)
    if isinstance(system, SeparableHNN):
        q, p = _explicit_euler(system, q[:, 0], p[:, 0], tau, dt)
    e = hamiltonian_prediction_energy(q, p, tau, dt, energy)
    assert e.shape == (3,)
    assert float(e.abs().max()) < 1e-20
    q_bad = q.clone()
    q_bad[1, 17, 0] += 1e-3
    e_bad = hamiltonian_prediction_energy(q_bad, p, tau, dt, energy)
    assert float(e_bad[1]) > 1e-7  # only trajectory 1 was perturbed
    assert float(e_bad[0]) < 1e-20 and float(e_bad[2]) < 1e-20
    p_bad = p.clone()
    p_bad[2, 5, 1] -= 1e-3
    assert float(hamiltonian_prediction_energy(q, p_bad, tau, dt, energy)[2]) > 1e-7


def test_matches_a_loop_over_steps_and_reductions():
    arm = TwoLinkArm()
    q, p, tau, dt = _batch(arm, length=12)
    g = torch.Generator().manual_seed(1)
    q = q + 1e-2 * torch.randn(q.shape, generator=g, dtype=q.dtype)
    p = p + 1e-2 * torch.randn(p.shape, generator=g, dtype=p.dtype)
    e = hamiltonian_prediction_energy(q, p, tau, dt, arm.torch_energy)
    by_hand = torch.zeros(3, dtype=torch.float64)
    ham = arm
    for i in range(q.shape[1] - 1):
        dq, dp = ham.grad(q[:, i].numpy(), p[:, i].numpy())
        q_pred = q[:, i] + dt * torch.from_numpy(dp)
        p_pred = p[:, i] + dt * (tau[:, i] - torch.from_numpy(dq))
        by_hand += ((q[:, i + 1] - q_pred) ** 2).sum(-1) + ((p[:, i + 1] - p_pred) ** 2).sum(-1)
    torch.testing.assert_close(e, by_hand, rtol=1e-10, atol=1e-14)
    s = hamiltonian_prediction_energy(q, p, tau, dt, arm.torch_energy, reduction="sum")
    torch.testing.assert_close(s, e.sum())
    with pytest.raises(ValueError, match="reduction"):
        hamiltonian_prediction_energy(q, p, tau, dt, arm.torch_energy, reduction="max")
    with pytest.raises(ValueError, match="tau must be"):
        hamiltonian_prediction_energy(q, p, tau[..., :1], dt, arm.torch_energy)


@pytest.mark.parametrize("which", ["arm", "hnn"])
def test_gradient_wrt_states_matches_finite_differences(which):
    arm = TwoLinkArm()
    q, p, tau, dt = _batch(arm, n=2, length=6)
    g = torch.Generator().manual_seed(2)
    q = (q + 0.05 * torch.randn(q.shape, generator=g, dtype=q.dtype)).requires_grad_(True)
    p = (p + 0.05 * torch.randn(p.shape, generator=g, dtype=p.dtype)).requires_grad_(True)
    energy = arm.torch_energy if which == "arm" else _hnn()

    def f(q, p):
        return hamiltonian_prediction_energy(q, p, tau, dt, energy)

    assert torch.autograd.gradcheck(f, (q, p), eps=1e-6, atol=1e-7, rtol=1e-5)


def _unit_circle(length, dt, n=2, phase=0.3):
    """Exact H = (q² + p²)/2 motion q = cos t, p = −sin t (torque-free), as [n, T, 1]."""
    steps = torch.arange(length, dtype=torch.float64)
    t = phase * torch.arange(1, n + 1, dtype=torch.float64)[:, None] + dt * steps
    q, p = torch.cos(t)[..., None], -torch.sin(t)[..., None]
    return q, p, torch.zeros_like(q)


@pytest.mark.parametrize("lag", [1, 7, 25])
@pytest.mark.parametrize("source", ["torch", "numpy"])
def test_lagged_energy_matches_the_closed_form_on_the_exact_oscillator(lag, source):
    # One Euler step of h = k·Δt from (cos t, −sin t) misses the exact motion by
    # (a cos t − b sin t, −a sin t − b cos t) with a = cos h − 1, b = sin h − h: its squared
    # norm is a² + b² whatever t, so E_k = (T − k)·((1 − cos h)² + (h − sin h)²).
    from hamcheck.guidance.sources import NumpyEnergy, TorchEnergy

    length, dt = 60, 0.01
    q, p, tau = _unit_circle(length, dt)
    unit = Oscillator(dof=1, m=1.0, k=1.0)
    src = TorchEnergy(unit.torch_energy) if source == "torch" else NumpyEnergy(unit)
    h = lag * dt
    expected = (length - lag) * ((1 - np.cos(h)) ** 2 + (h - np.sin(h)) ** 2)
    e = src.energy(q, p, tau, dt, lag=lag)
    np.testing.assert_allclose(e.numpy(), expected, rtol=1e-9)


def test_a_lag_beyond_the_trajectory_is_one_prediction_first_to_last():
    q, p, tau = _unit_circle(5, 0.1)
    unit = Oscillator(dof=1, m=1.0, k=1.0)
    long = hamiltonian_prediction_energy(q, p, tau, 0.1, unit.torch_energy, lag=50)
    four = hamiltonian_prediction_energy(q, p, tau, 0.1, unit.torch_energy, lag=4)
    torch.testing.assert_close(long, four)
    h = 0.4
    np.testing.assert_allclose(long.numpy(), (1 - np.cos(h)) ** 2 + (h - np.sin(h)) ** 2)
    with pytest.raises(ValueError, match="lag"):
        hamiltonian_prediction_energy(q, p, tau, 0.1, unit.torch_energy, lag=0)


def test_lagged_energy_moves_every_row():
    # The windows overlap, so the gradient of E_k reaches rows that are not multiples of k.
    arm = TwoLinkArm()
    q, p, tau, dt = _batch(arm, n=1, length=30)
    g = torch.Generator().manual_seed(3)
    q = (q + 0.05 * torch.randn(q.shape, generator=g, dtype=q.dtype)).requires_grad_(True)
    e = hamiltonian_prediction_energy(q, p, tau, dt, arm.torch_energy, lag=10)
    (grad,) = torch.autograd.grad(e.sum(), q)
    assert bool((grad[0].abs().sum(-1) > 0).all())


def _rough(system, lag_rows=30, seed=4):
    """A two-link trajectory with noise on every row (so both halves of E are non-zero)."""
    q, p, tau, dt = _batch(system, n=3, length=lag_rows)
    g = torch.Generator().manual_seed(seed)
    q = q + 1e-2 * torch.randn(q.shape, generator=g, dtype=q.dtype)
    p = p + 1e-2 * torch.randn(p.shape, generator=g, dtype=p.dtype)
    return q, p, tau, dt


def test_momentum_hessian_is_the_inverse_of_the_hand_derived_mass_matrix():
    arm = TwoLinkArm()
    q, p, _, _ = _rough(arm)
    got = momentum_hessian(arm.torch_energy, q, p)
    expected = np.linalg.inv(arm.mass_matrix(q.numpy()))
    np.testing.assert_allclose(got.numpy(), expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("lag", [1, 6])
@pytest.mark.parametrize("source", ["torch", "numpy"])
def test_momentum_form_matches_a_loop_with_the_hand_mass_matrix(lag, source):
    # Position half: the momentum the displacement implies, M(q_i)(q_{i+k} − q_i)/(kΔt),
    # against p_i, which is M(q_i)/(kΔt) times the state form's residual.
    from hamcheck.guidance.sources import NumpyEnergy, TorchEnergy

    arm = TwoLinkArm()
    q, p, tau, dt = _rough(arm)
    src = TorchEnergy(arm.torch_energy) if source == "torch" else NumpyEnergy(arm)
    e = src.energy(q, p, tau, dt, lag=lag, form="momentum")
    k, h = lag, lag * dt
    by_hand = np.zeros(3)
    qn, pn, taun = q.numpy(), p.numpy(), tau.numpy()
    for i in range(q.shape[1] - k):
        mass = arm.mass_matrix(qn[:, i])
        implied = np.einsum("bij,bj->bi", mass, qn[:, i + k] - qn[:, i]) / h
        dq, _ = arm.grad(qn[:, i], pn[:, i])
        p_pred = pn[:, i] + h * (taun[:, i] - dq)
        by_hand += ((implied - pn[:, i]) ** 2).sum(-1) + ((pn[:, i + k] - p_pred) ** 2).sum(-1)
    np.testing.assert_allclose(e.numpy(), by_hand, rtol=1e-9)
    state = src.energy(q, p, tau, dt, lag=lag)
    assert not np.allclose(state.numpy(), e.numpy())  # the form changes the number


def test_momentum_form_is_zero_on_the_exact_discrete_trajectory_and_differentiable():
    arm = TwoLinkArm()
    q, p, tau, dt = _batch(arm)
    e = hamiltonian_prediction_energy(q, p, tau, dt, arm.torch_energy, form="momentum")
    assert float(e.abs().max()) < 1e-20
    q, p, tau, dt = _rough(arm, lag_rows=6)
    q, p = q.requires_grad_(True), p.requires_grad_(True)
    torch.manual_seed(0)
    # A kinetic energy quadratic in p, so ∂²H/∂p² is positive definite (an MLP's need not be).
    hnn = SeparableHNN(HNNArchitecture(dof=2, width=16, depth=2, kinetic="quadratic")).double()
    for energy in (arm.torch_energy, hnn.eval()):

        def f(q, p, energy=energy):
            return hamiltonian_prediction_energy(q, p, tau, dt, energy, lag=2, form="momentum")

        # Loose enough for the finite differences' round-off on E ~ 1e2, tight against a
        # missing second-derivative term (entries 1e-3..1e2).
        assert torch.autograd.gradcheck(f, (q, p), eps=1e-6, atol=1e-6, rtol=1e-4)


def test_a_bad_form_or_a_source_without_a_mass_matrix_is_refused():
    from hamcheck.errors import InputError
    from hamcheck.guidance.sources import NumpyEnergy

    q, p, tau = _unit_circle(5, 0.1)
    unit = Oscillator(dof=1, m=1.0, k=1.0)
    with pytest.raises(ValueError, match="form"):
        hamiltonian_prediction_energy(q, p, tau, 0.1, unit.torch_energy, form="velocity")
    with pytest.raises(InputError, match="mass_matrix"):
        NumpyEnergy(unit).energy(q, p, tau, 0.1, form="momentum")


def test_the_cli_offers_every_energy_form():
    import click

    from hamcheck.cli.eval import eval_command
    from hamcheck.guidance.forms import RESIDUAL_FORMS

    with click.Context(eval_command) as ctx:
        (option,) = [p for p in eval_command.get_params(ctx) if "--energy-form" in p.opts]
    assert tuple(option.type.choices) == RESIDUAL_FORMS
