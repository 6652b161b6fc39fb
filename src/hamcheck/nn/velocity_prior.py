"""A learnt initial velocity q̇0 = A(q0) p0, the baseline of the diffusion models' velocity latent.

The exact velocity of a rigid arm is M(q)⁻¹ p: linear in the momentum, with a matrix that
depends on the configuration only. :class:`VelocityPrior` has that form, with A(q) an MLP of
(q normalised, sin q, cos q) -> d x d, and is fitted by regression on finite differences of the
training trajectories (:mod:`hamcheck.train.velocity_prior`), never from the arm's own mass
matrix. Why: the diffusion models learnt M⁻¹p through AdaLN modulations and the noise, to
several percent (2dof) and worse than 100 % (3dof); in 90 s a plain MLP of (q, p) learns it to
40 % on 3dof and the product form to 13-21 % (0.1 % on 2dof), 2.5 % after the cpu preset's
20,000 steps (docs/diffusion.md, "The velocity prior"). The diffusion latent is then what the
prior leaves: the average velocity minus this one, i.e. the effect of the torques and forces.
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

PRIOR_WIDTH = 256
PRIOR_LAYERS = 3


class VelocityPrior(nn.Module):
    """q̇ ≈ A(q) p for states of a ``dof``-joint arm; physical units (rad/s)."""

    def __init__(self, dof: int, width: int = PRIOR_WIDTH, layers: int = PRIOR_LAYERS) -> None:
        super().__init__()
        self.dof = int(dof)
        sizes = [3 * self.dof] + [width] * layers
        blocks: list[nn.Module] = []
        for n_in, n_out in itertools.pairwise(sizes):
            blocks += [nn.Linear(n_in, n_out), nn.SiLU()]
        self.net = nn.Sequential(*blocks, nn.Linear(width, self.dof * self.dof))
        # Statistics of the training states, set by fit_scales: A is learnt in normalised units.
        self.register_buffer("q_mean", torch.zeros(self.dof))
        self.register_buffer("q_std", torch.ones(self.dof))
        self.register_buffer("p_std", torch.ones(self.dof))
        self.register_buffer("v_std", torch.ones(self.dof))

    @torch.no_grad()
    def fit_scales(self, q: torch.Tensor, p: torch.Tensor, qdot: torch.Tensor) -> None:
        """Per-joint scales of states q, p [..., d] and their velocities q̇ [..., d]."""

        def std(x: torch.Tensor) -> torch.Tensor:
            s = x.reshape(-1, self.dof).std(0)
            return torch.where(s > 1e-12, s, torch.ones_like(s))

        self.q_mean.copy_(q.reshape(-1, self.dof).mean(0))
        self.q_std.copy_(std(q))
        self.p_std.copy_(std(p))
        self.v_std.copy_(std(qdot))

    def matrix(self, q: torch.Tensor) -> torch.Tensor:
        """A(q) [..., d, d] in normalised units (q̇ / v_std = A · p / p_std)."""
        q = q.to(self.q_std.dtype)
        features = torch.cat([(q - self.q_mean) / self.q_std, torch.sin(q), torch.cos(q)], -1)
        return self.net(features).unflatten(-1, (self.dof, self.dof))

    def forward(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        """q̇ [..., d] of states q, p [..., d]."""
        scaled = (p.to(self.p_std.dtype) / self.p_std).unsqueeze(-1)
        return (self.matrix(q) @ scaled).squeeze(-1) * self.v_std
