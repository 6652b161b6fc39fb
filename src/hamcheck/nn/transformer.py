"""The Transformer diffusion baseline (paper Appendix A, Table 3).

Each token is noisy normalised state ⊕ torque ⊕ Fourier diffusion step ⊕ sinusoidal time;
Linear + LayerNorm to ``dim``, ``layers`` pre-LN encoder blocks, LayerNorm + Linear back to
the state dimension. No latent bottleneck, no context/query split, no AdaLN: it sees the
whole fixed-length trajectory at once.

``initial_conditioning`` (not in the paper) adds an embedding of the clean initial state
(the row-0 token) and τ_0 to every token, so no row has to find row 0 by attention.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from hamcheck.nn.blocks import Block, mlp
from hamcheck.nn.diffusion_core import (
    DEFAULT_STEPS,
    SamplingCache,
    fourier_step_encoding,
    per_token_steps,
    sinusoidal_time_encoding,
    step_encoding_table,
)


@dataclass(frozen=True)
class TransformerConfig:
    """Defaults are Table 3 (the ``paper`` preset); ``length`` is the fixed trajectory length."""

    state_dim: int
    tau_dim: int
    length: int = 1000
    dim: int = 256
    layers: int = 4
    heads: int = 8
    head_dim: int = 32
    ff_mult: int = 4
    step_bands: int = 64
    time_bands: int = 32
    diffusion_steps: int = DEFAULT_STEPS
    initial_conditioning: bool = False  # the paper: none

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class TransformerDenoiser(nn.Module):
    def __init__(self, config: TransformerConfig) -> None:
        super().__init__()
        self.config = c = config
        token_dim = c.state_dim + c.tau_dim + 2 * c.step_bands + 2 * c.time_bands
        self.embed = nn.Sequential(nn.Linear(token_dim, c.dim), nn.LayerNorm(c.dim))
        self.initial = mlp(c.state_dim + c.tau_dim, c.dim) if c.initial_conditioning else None
        self.blocks = nn.ModuleList(
            Block(c.dim, c.heads, c.head_dim, c.ff_mult) for _ in range(c.layers)
        )
        self.out = nn.Sequential(nn.LayerNorm(c.dim), nn.Linear(c.dim, c.state_dim))

    def prepare(
        self, pos: torch.Tensor, tau: torch.Tensor, first: torch.Tensor | None = None
    ) -> SamplingCache:
        """What :meth:`forward` recomputes at every sampling step for tokens at positions
        pos [B, N] with torques tau [B, N, dτ], computed once (:class:`SamplingCache`);
        ``first`` [B, 1, S] is the clean row-0 token (None: row 0 is not fixed)."""
        c = self.config
        dtype = self.embed[0].weight.dtype
        initial = None
        if self.initial is not None and first is not None:
            initial = self.initial(torch.cat([first, tau[:, :1].to(first.dtype)], dim=-1))
        return SamplingCache(
            time=sinusoidal_time_encoding(pos, c.time_bands).to(dtype),
            tau=tau.to(dtype),
            initial=initial,
            steps=step_encoding_table(c.step_bands, c.diffusion_steps, dtype, pos.device),
        )

    def forward(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        pos: torch.Tensor,
        tau: torch.Tensor,
        context: Any = None,  # unused: the baseline has no context set
        cache: SamplingCache | None = None,
    ) -> torch.Tensor:
        """``cache``: :meth:`prepare` of these pos and tau (sampling): the same tokens from the
        run's constants and a lookup of the step encoding."""
        c = self.config
        steps = per_token_steps(k, x.shape[1])  # observed rows are clean tokens (step 0)
        if cache is None:
            step = fourier_step_encoding(steps, c.step_bands, c.diffusion_steps).to(x.dtype)
            time = sinusoidal_time_encoding(pos, c.time_bands).to(x.dtype)
            z = self.embed(torch.cat([x, tau.to(x.dtype), step, time], dim=-1))
        else:
            z = self.embed(
                torch.cat([x, cache.tau, F.embedding(steps, cache.steps), cache.time], -1)
            )
        if self.initial is not None:  # row 0 is the clean initial state (clean_observed)
            if cache is not None and cache.initial is not None:
                z = z + cache.initial
            else:
                z = z + self.initial(torch.cat([x[:, :1], tau[:, :1].to(x.dtype)], dim=-1))
        for block in self.blocks:
            z = block(z)
        return self.out(z)
