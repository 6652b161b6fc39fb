"""Attention building blocks shared by the Perceiver IO (DPF) and the Transformer baseline.

Pre-LayerNorm residual blocks; attention goes through
``torch.nn.functional.scaled_dot_product_attention`` (fused kernels where available).
:class:`AdaLNBlock` is DiT's adaLN-Zero block: shift/scale/gate come from a per-token
conditioning vector, and the layer producing them starts at zero so the block starts as the
identity.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    """Multi-head attention of ``x`` [B, N, dim] over ``source`` [B, M, source_dim]."""

    def __init__(self, dim: int, heads: int, head_dim: int, source_dim: int | None = None) -> None:
        super().__init__()
        inner = heads * head_dim
        self.heads = heads
        self.to_q = nn.Linear(dim, inner, bias=False)
        self.to_kv = nn.Linear(source_dim or dim, 2 * inner, bias=False)
        self.out = nn.Linear(inner, dim)

    def forward(self, x: torch.Tensor, source: torch.Tensor | None = None) -> torch.Tensor:
        source = x if source is None else source
        b, n, _ = x.shape
        q = self.to_q(x)
        k, v = self.to_kv(source).chunk(2, dim=-1)
        # [B, N, H*D] -> [B, H, N, D]
        q, k, v = (t.reshape(b, t.shape[1], self.heads, -1).transpose(1, 2) for t in (q, k, v))
        y = F.scaled_dot_product_attention(q, k, v)
        return self.out(y.transpose(1, 2).reshape(b, n, -1))


class FeedForward(nn.Sequential):
    def __init__(self, dim: int, mult: int) -> None:
        super().__init__(nn.Linear(dim, mult * dim), nn.GELU(), nn.Linear(mult * dim, dim))


class Block(nn.Module):
    """x + Attn(LN x [, LN source]); x + FF(LN x). Self-attention when no source is given."""

    def __init__(
        self, dim: int, heads: int, head_dim: int, ff_mult: int, source_dim: int | None = None
    ) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.source_norm = nn.LayerNorm(source_dim) if source_dim is not None else None
        self.attn = Attention(dim, heads, head_dim, source_dim)
        self.ff_norm = nn.LayerNorm(dim)
        self.ff = FeedForward(dim, ff_mult)

    def forward(self, x: torch.Tensor, source: torch.Tensor | None = None) -> torch.Tensor:
        src = None if source is None else self.source_norm(source)
        x = x + self.attn(self.norm(x), src)
        return x + self.ff(self.ff_norm(x))


class AdaLNBlock(nn.Module):
    """adaLN-Zero block: z̃ = LN(z)·(1+γ) + β (eq. 5) before attention and FF, gated residuals.

    ``cond`` [B, N, cond_dim] is one vector per token (the causal embedding h_{t_i}); a zeroed
    linear layer maps it to (β, γ, gate) for the attention and the feed-forward, so every block
    is the identity at initialisation.
    """

    def __init__(
        self,
        dim: int,
        heads: int,
        head_dim: int,
        ff_mult: int,
        cond_dim: int,
        source_dim: int | None = None,
    ) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False)
        self.source_norm = nn.LayerNorm(source_dim) if source_dim is not None else None
        self.attn = Attention(dim, heads, head_dim, source_dim)
        self.ff_norm = nn.LayerNorm(dim, elementwise_affine=False)
        self.ff = FeedForward(dim, ff_mult)
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(cond_dim, 6 * dim))
        nn.init.zeros_(self.modulation[1].weight)
        nn.init.zeros_(self.modulation[1].bias)

    def forward(
        self, z: torch.Tensor, cond: torch.Tensor, source: torch.Tensor | None = None
    ) -> torch.Tensor:
        shift_a, scale_a, gate_a, shift_f, scale_f, gate_f = self.modulation(cond).chunk(6, -1)
        src = None if source is None else self.source_norm(source)
        z = z + gate_a * self.attn(modulate(self.norm(z), shift_a, scale_a), src)
        return z + gate_f * self.ff(modulate(self.ff_norm(z), shift_f, scale_f))


def modulate(z: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """Eq. 5: z ⊙ (1 + γ) + β."""
    return z * (1 + scale) + shift


def mlp(n_in: int, width: int, n_out: int | None = None) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, width), nn.SiLU(), nn.Linear(width, n_out or width))
