"""Random HNNs with non-trivial normalisation, and random states, for the tests of the fused
gradient and rollout against autograd."""

from __future__ import annotations

import torch

from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN


def random_hnn(
    kinetic="mlp", dof=2, dtype=torch.float32, seed=0, width=16, depth=2, features="normalised"
):
    # Non-trivial normalisation and energy scale, so every term of the gradient is exercised.
    torch.manual_seed(seed)
    arch = HNNArchitecture(dof=dof, width=width, depth=depth, kinetic=kinetic, features=features)
    model = SeparableHNN(arch).to(dtype).eval()
    with torch.no_grad():
        model.q_mean.uniform_(-0.2, 0.2)
        model.q_std.uniform_(0.5, 2.0)
        model.p_mean.uniform_(-0.2, 0.2)
        model.p_std.uniform_(0.5, 2.0)
        model.energy_scale.fill_(3.7)
    return model


def random_states(n, dof, seed=0, length=20):
    """(q0 [n, d], p0 [n, d], tau [n, length, d]) in float64, standard normal (tau halved)."""
    g = torch.Generator().manual_seed(seed)
    q0 = torch.randn(n, dof, generator=g, dtype=torch.float64)
    p0 = torch.randn(n, dof, generator=g, dtype=torch.float64)
    tau = 0.5 * torch.randn(n, length, dof, generator=g, dtype=torch.float64)
    return q0, p0, tau
