"""SeparableHNN: physical gradients through the normalisation, and the numpy adapter."""

import numpy as np
import pytest
import torch

from hamcheck.nn.hnn import HNNArchitecture, HNNHamiltonian, SeparableHNN, hamiltonian_grad


def _model(dof=2, seed=0, dtype=torch.float64):
    torch.manual_seed(seed)
    m = SeparableHNN(HNNArchitecture(dof=dof, width=16, depth=2)).to(dtype)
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


def test_gradient_is_physical_and_matches_finite_differences():
    m = _model()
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


def test_separable_structure_v_depends_on_q_only():
    m = _model()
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


def test_torch_gradient_keeps_the_graph_for_guidance():
    m = _model()
    q = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)
    p = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)
    dq, dp = hamiltonian_grad(m, q, p, create_graph=True)
    (dq.square().sum() + dp.square().sum()).backward()
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0
