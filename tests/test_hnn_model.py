"""SeparableHNN: physical gradients through the normalisation, and the numpy adapter."""

import numpy as np
import pytest
import torch

from hamcheck.errors import InputError
from hamcheck.nn.hnn import HNNArchitecture, HNNHamiltonian, SeparableHNN, hamiltonian_grad

KINETIC = ("mlp", "quadratic", "mass")


def _model(dof=2, seed=0, dtype=torch.float64, kinetic="mlp", features="normalised"):
    torch.manual_seed(seed)
    arch = HNNArchitecture(dof=dof, width=16, depth=2, kinetic=kinetic, features=features)
    m = SeparableHNN(arch).to(dtype)
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(500, dof, generator=g, dtype=dtype) * 0.7 + 0.3
    p = torch.randn(500, dof, generator=g, dtype=dtype) * 3.0 - 1.0
    m.set_normalisation(q, p, qdot=2 * torch.randn_like(q), force=0.5 * torch.randn_like(q))
    return m.eval()


def test_normalisation_is_stored_as_buffers():
    m = _model()
    state = m.state_dict()
    for name in ("q_mean", "q_std", "p_mean", "p_std", "energy_scale"):
        assert name in state
    assert abs(float(m.p_std[0]) - 3.0) < 0.4  # the statistics, not defaults
    assert float(m.energy_scale) != 1.0


@pytest.mark.parametrize("features", ["normalised", "trig"])
@pytest.mark.parametrize("kinetic", KINETIC)
def test_gradient_is_physical_and_matches_finite_differences(kinetic, features):
    m = _model(kinetic=kinetic, features=features)
    q = torch.tensor([[0.4, -0.2]], dtype=torch.float64)
    p = torch.tensor([[1.5, -2.0]], dtype=torch.float64)
    dq, dp = hamiltonian_grad(m, q, p)
    h = 1e-6
    for j in range(2):
        e = torch.zeros(1, 2, dtype=torch.float64)
        e[0, j] = h
        with torch.no_grad():
            fd_q = (m(q + e, p) - m(q - e, p)) / (2 * h)
            fd_p = (m(q, p + e) - m(q, p - e)) / (2 * h)
        assert float(dq[0, j]) == pytest.approx(fd_q.item(), rel=1e-6, abs=1e-9)
        assert float(dp[0, j]) == pytest.approx(fd_p.item(), rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("features", ["normalised", "trig"])
@pytest.mark.parametrize("kinetic", KINETIC)
def test_separable_structure_v_depends_on_q_only(kinetic, features):
    m = _model(kinetic=kinetic, features=features)
    g = torch.Generator().manual_seed(3)
    q = torch.randn(4, 2, dtype=torch.float64, generator=g)
    p1 = torch.randn(4, 2, dtype=torch.float64, generator=g)
    p2 = torch.randn(4, 2, dtype=torch.float64, generator=g)
    # H(q, p1) - H(q, p2) involves K only: changing V's weights leaves it unchanged ...
    before = m(q, p1) - m(q, p2)
    v_before = m(q, p1)
    with torch.no_grad():
        for prm in m.potential.parameters():
            prm.mul_(1.1)
    assert not torch.allclose(m(q, p1), v_before)  # ... while H itself changes
    torch.testing.assert_close(m(q, p1) - m(q, p2), before, rtol=1e-10, atol=1e-10)


def test_numpy_adapter_batched_and_consistent_with_torch():
    m = _model(dof=3)
    ham = HNNHamiltonian(m, chunk=7)  # small chunk: several chunks, same answer
    rng = np.random.default_rng(1)
    q = rng.normal(size=(4, 5, 3))
    p = rng.normal(size=(4, 5, 3))
    e = ham.energy(q, p)
    dq, dp = ham.grad(q, p)
    assert e.shape == (4, 5) and dq.shape == (4, 5, 3) and dp.shape == (4, 5, 3)
    assert e.dtype == np.float64
    tq, tp = hamiltonian_grad(m, torch.from_numpy(q), torch.from_numpy(p))
    np.testing.assert_allclose(dq, tq.numpy(), rtol=1e-12)
    np.testing.assert_allclose(dp, tp.numpy(), rtol=1e-12)
    np.testing.assert_allclose(e, m(torch.from_numpy(q), torch.from_numpy(p)).detach().numpy())
    single = ham.grad(q[1, 2], p[1, 2])
    np.testing.assert_allclose(single[0], dq[1, 2], rtol=1e-12)
    with pytest.raises(ValueError, match=r"\[\.\.\., 3\]"):
        ham.grad(q[..., :2], p[..., :2])


@pytest.mark.parametrize("kinetic", KINETIC)
def test_torch_gradient_keeps_the_graph_for_guidance(kinetic):
    m = _model(kinetic=kinetic)
    q = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)
    p = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)
    dq, dp = hamiltonian_grad(m, q, p, create_graph=True)
    (dq.square().sum() + dp.square().sum()).backward()
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


@pytest.mark.parametrize("kinetic", ["quadratic", "mass"])
@pytest.mark.parametrize("dof", [1, 2, 3])
def test_structured_kinetic_energy_is_a_positive_quadratic_form_in_p(dof, kinetic):
    m = _model(dof=dof, kinetic=kinetic, seed=4)
    g = torch.Generator().manual_seed(5)
    q = torch.randn(50, dof, dtype=torch.float64, generator=g)
    p = 3 * torch.randn(50, dof, dtype=torch.float64, generator=g)
    with torch.no_grad():
        v = m(q, torch.zeros_like(p))
        k1, k2, k_neg = m(q, p) - v, m(q, 2 * p) - v, m(q, -p) - v
    assert (k1 > 0).all()  # A(q) = L Lᵀ with a positive diagonal: positive definite
    torch.testing.assert_close(k2, 4 * k1, rtol=1e-10, atol=1e-12)  # degree 2 in p
    torch.testing.assert_close(k_neg, k1, rtol=1e-10, atol=1e-12)
    # ∂H/∂p = A(q) p is linear in p: Euler's identity p · ∂H/∂p = 2 K
    _, dp = hamiltonian_grad(m, q, p)
    torch.testing.assert_close((p * dp).sum(-1), 2 * k1, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("kinetic", ["quadratic", "mass"])
def test_structured_kinetic_energy_matches_a_hand_built_cholesky_factor(kinetic):
    m = _model(dof=2, kinetic=kinetic)
    eps = m.kinetic.eps
    zq = torch.zeros(1, 2, dtype=torch.float64)
    zp = torch.tensor([0.7, -1.3], dtype=torch.float64)
    with torch.no_grad():
        a, b, c = m.kinetic.net(zq)[0].tolist()  # diagonal (a, b), then below it (c)
        got = m.kinetic(zq, zp[None])[0, 0]
    softplus = torch.nn.functional.softplus
    d1, d2 = (float(softplus(torch.tensor(x, dtype=torch.float64))) + eps for x in (a, b))
    lower = torch.tensor([[d1, 0.0], [c, d2]], dtype=torch.float64)
    a_matrix = lower @ lower.T  # "quadratic": A = L Lᵀ; "mass": M = L Lᵀ, A = M⁻¹
    if kinetic == "mass":
        a_matrix = torch.linalg.inv(a_matrix)
    expected = 0.5 * zp @ a_matrix @ zp
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-12)


def test_unknown_kinetic_form_is_an_input_error():
    with pytest.raises(InputError, match="kinetic form 'cubic'"):
        HNNArchitecture(dof=2, width=8, depth=1, kinetic="cubic")


def test_trig_features_are_the_normalised_angles_with_their_sines_and_cosines():
    m = _model(dof=3, features="trig")
    q = torch.tensor([[0.4, -2.0, 7.0]], dtype=torch.float64)
    z = (q - m.q_mean) / m.q_std
    expected = torch.cat([z, torch.sin(q), torch.cos(q)], dim=-1)
    torch.testing.assert_close(m.position_features(q), expected, rtol=0, atol=0)
    assert m.potential[0].in_features == 9 and m.kinetic[0].in_features == 3 + 9
    # With the weights on ẑ_q set to zero, H sees q through sin and cos only: a full turn of
    # any joint leaves it unchanged (the kinetic MLP's input is [ẑ_p, ẑ_q, sin q, cos q])
    with torch.no_grad():
        m.kinetic[0].weight[:, 3:6] = 0.0
        m.potential[0].weight[:, 0:3] = 0.0
        turned = q + torch.tensor([[0.0, 2 * torch.pi, -2 * torch.pi]], dtype=torch.float64)
        p = torch.tensor([[0.3, -0.7, 1.1]], dtype=torch.float64)
        torch.testing.assert_close(m(turned, p), m(q, p), rtol=1e-12, atol=1e-12)
        m.potential[0].weight[:, 1] = 1.0  # and the normalised angle itself is seen
        assert not torch.allclose(m(turned, p), m(q, p))


def test_unknown_position_features_are_an_input_error():
    with pytest.raises(InputError, match="position features 'fourier'"):
        HNNArchitecture(dof=2, width=8, depth=1, features="fourier")


def test_the_cli_offers_every_position_feature():
    from hamcheck.cli.train import hnn
    from hamcheck.nn.hnn import POSITION_FEATURES

    (option,) = [p for p in hnn.params if p.name == "features"]
    assert tuple(option.type.choices) == POSITION_FEATURES


def test_the_cli_offers_every_kinetic_form():
    from hamcheck.cli.train import hnn
    from hamcheck.nn.hnn import KINETIC_FORMS

    (option,) = [p for p in hnn.params if p.name == "kinetic"]
    assert tuple(option.type.choices) == KINETIC_FORMS
