"""The DPF denoiser: Perceiver IO with AdaLN causal conditioning (paper §3.1, Table 1).

Tokens (context and query alike) are noisy normalised state ⊕ Fourier encoding of the
diffusion step ⊕ sinusoidal encoding of the absolute time position. The encoder reads the
context tokens into a learned latent array (1 cross-attention + self-attention blocks); the
decoder lets the query tokens read the latents (1 cross-attention) and then attend to each
other (``decoder_self_blocks``; 0 makes the cost linear in the number of queries). Torques
enter only through the causal conditioning of eq. 5: h_{t_i} fuses embeddings of τ_{t_{i-1}}
and the noisy s_{t_{i-1}} (h_1 learned) and modulates every decoder block (adaLN-Zero).

``initial_conditioning`` (not in the paper) adds an embedding of the clean initial state
(the row-0 token) and τ_0 to every h_{t_i}, as DiT conditions every token on its class.
Without it, a query at row t learns s_0 only through the latents' read of the context set,
and a cpu-scale DPF trained so ignored it (docs/diffusion.md, "Learning the motion at CPU
scale").

``row_conditioning`` (not in the paper) adds an embedding of each query's own torque τ_{t_i}
and time encoding to its h_{t_i}: the causal path gives a query the torque of the previous
query row, which with random query rows lies several rows back, and the average velocity of
row t depends on the torques up to t and on t itself.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from hamcheck.nn.blocks import AdaLNBlock, Block, mlp
from hamcheck.nn.diffusion_core import (
    DEFAULT_STEPS,
    SamplingCache,
    fourier_step_encoding,
    per_token_steps,
    sinusoidal_time_encoding,
    step_encoding_table,
)


@dataclass(frozen=True)
class PerceiverConfig:
    """Architecture of the DPF network; the defaults are Table 1 (the ``paper`` preset)."""

    state_dim: int
    tau_dim: int
    latents: int = 256
    dim: int = 256
    encoder_self_blocks: int = 8
    decoder_self_blocks: int = 4
    heads: int = 8
    head_dim: int = 32
    ff_mult: int = 4
    step_bands: int = 64
    time_bands: int = 32
    adaln_dim: int = 256
    diffusion_steps: int = DEFAULT_STEPS
    initial_conditioning: bool = False  # the paper: causal conditioning only
    row_conditioning: bool = False  # the paper: causal conditioning only

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class CausalConditioning(nn.Module):
    """h_{t_i} = fuse(MLP_τ(τ_{t_{i-1}}), MLP_s(s_{t_{i-1}})) for i >= 2; h_{t_1} learned."""

    def __init__(self, state_dim: int, tau_dim: int, dim: int) -> None:
        super().__init__()
        self.embed_tau = mlp(tau_dim, dim)
        self.embed_state = mlp(state_dim, dim)
        self.fuse = mlp(2 * dim, dim)
        self.first = nn.Parameter(torch.zeros(dim))
        nn.init.normal_(self.first, std=0.02)

    def forward(
        self, states: torch.Tensor, tau: torch.Tensor, embedded_tau: torch.Tensor | None = None
    ) -> torch.Tensor:
        """states [B, N, S] (noisy, in query order), tau [B, N, dτ] -> h [B, N, dim].
        ``embedded_tau``: MLP_τ(tau[:, :-1]) computed already (it is the same at every step)."""
        if embedded_tau is None:
            embedded_tau = self.embed_tau(tau[:, :-1])
        prev = self.fuse(torch.cat([embedded_tau, self.embed_state(states[:, :-1])], dim=-1))
        first = self.first.expand(states.shape[0], 1, -1).to(prev.dtype)
        return torch.cat([first, prev], dim=1)


class PerceiverDenoiser(nn.Module):
    """ε_θ(k, C_k, Q_k, τ_q): predicts the noise of the query states."""

    def __init__(self, config: PerceiverConfig) -> None:
        super().__init__()
        self.config = c = config
        token_dim = c.state_dim + 2 * c.step_bands + 2 * c.time_bands
        self.embed_context = nn.Linear(token_dim, c.dim)
        self.embed_query = nn.Linear(token_dim, c.dim)
        self.latents = nn.Parameter(torch.randn(c.latents, c.dim) * 0.02)
        self.encoder_cross = Block(c.dim, c.heads, c.head_dim, c.ff_mult, source_dim=c.dim)
        self.encoder_self = nn.ModuleList(
            Block(c.dim, c.heads, c.head_dim, c.ff_mult) for _ in range(c.encoder_self_blocks)
        )
        self.causal = CausalConditioning(c.state_dim, c.tau_dim, c.adaln_dim)
        self.initial = mlp(c.state_dim + c.tau_dim, c.adaln_dim) if c.initial_conditioning else None
        self.row = mlp(c.tau_dim + 2 * c.time_bands, c.adaln_dim) if c.row_conditioning else None
        self.decoder_cross = AdaLNBlock(
            c.dim, c.heads, c.head_dim, c.ff_mult, c.adaln_dim, source_dim=c.dim
        )
        self.decoder_self = nn.ModuleList(
            AdaLNBlock(c.dim, c.heads, c.head_dim, c.ff_mult, c.adaln_dim)
            for _ in range(c.decoder_self_blocks)
        )
        self.out = nn.Sequential(nn.LayerNorm(c.dim), nn.Linear(c.dim, c.state_dim))

    def tokens(self, states: torch.Tensor, k: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        c = self.config
        steps = per_token_steps(k, states.shape[1])
        step = fourier_step_encoding(steps, c.step_bands, c.diffusion_steps).to(states.dtype)
        time = sinusoidal_time_encoding(pos, c.time_bands).to(states.dtype)
        return torch.cat([states, step, time], dim=-1)

    def prepare(
        self, pos: torch.Tensor, tau: torch.Tensor, first: torch.Tensor | None = None
    ) -> SamplingCache:
        """What :meth:`forward` recomputes at every sampling step for queries at positions
        pos [B, N] with torques tau [B, N, dτ], computed once (:class:`SamplingCache`).
        ``first`` [B, 1, S]: the clean row-0 token every step reads, for the initial
        conditioning (None: row 0 changes between steps, so it is not cached)."""
        c = self.config
        dtype = self.embed_query.weight.dtype
        initial = None
        if self.initial is not None and first is not None:
            initial = self.initial(torch.cat([first, tau[:, :1].to(first.dtype)], dim=-1))
        time = sinusoidal_time_encoding(pos, c.time_bands).to(dtype)
        return SamplingCache(
            time=time,
            tau=self.causal.embed_tau(tau[:, :-1]),
            initial=initial,
            steps=step_encoding_table(c.step_bands, c.diffusion_steps, dtype, pos.device),
            row=None if self.row is None else self.row(torch.cat([tau.to(dtype), time], -1)),
        )

    def forward(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        pos: torch.Tensor,
        tau: torch.Tensor,
        context: tuple[torch.Tensor, ...] | torch.Tensor | None = None,
        cache: SamplingCache | None = None,
    ) -> torch.Tensor:
        """x [B, N, S] noisy queries, k [B] or per token [B, N], pos [B, N] time positions,
        tau [B, N, dτ]; context = (states [B, Nc, S], pos [B, Nc][, steps [B, Nc]]), noised at
        the queries' k unless per-token steps are given, or the indices [B, Nc] of the queries
        that are the context pairs (their tokens are the queries' own, as when sampling)
        -> ε̂ [B, N, S]. ``cache``: :meth:`prepare` of these pos and tau (sampling)."""
        if context is None:
            raise ValueError("the DPF denoiser needs a context set (at least one pair)")
        if cache is None:
            queries = self.tokens(x, k, pos)
        else:  # the same values, from the run's constants and a lookup of the step encoding
            steps = per_token_steps(k, x.shape[1])
            queries = torch.cat([x, F.embedding(steps, cache.steps), cache.time], dim=-1)
        if isinstance(context, torch.Tensor):  # rows of the flattened queries (a fast gather)
            b, n, width = queries.shape
            rows = context + torch.arange(b, device=context.device).unsqueeze(1) * n
            picked = queries.reshape(b * n, width).index_select(0, rows.reshape(-1))
            ctx = self.embed_context(picked.view(b, context.shape[1], width))
        else:
            ctx_states, ctx_pos = context[0], context[1]
            ctx_k = context[2] if len(context) > 2 else k  # per-token steps: clean observed pairs
            ctx = self.embed_context(self.tokens(ctx_states, ctx_k, ctx_pos))
        latents = self.latents.expand(x.shape[0], -1, -1).to(x.dtype)
        latents = self.encoder_cross(latents, ctx)
        for block in self.encoder_self:
            latents = block(latents)
        h = self.causal(x, tau, None if cache is None else cache.tau)
        if self.initial is not None:  # row 0 is the clean initial state (clean_observed)
            if cache is not None and cache.initial is not None:
                h = h + cache.initial
            else:
                h = h + self.initial(torch.cat([x[:, :1], tau[:, :1].to(x.dtype)], dim=-1))
        if self.row is not None:  # each query's own torque and time
            if cache is not None and cache.row is not None:
                h = h + cache.row
            else:  # the queries' own time encoding, their last columns
                time = queries[..., -2 * self.config.time_bands :]
                h = h + self.row(torch.cat([tau.to(x.dtype), time], dim=-1))
        z = self.embed_query(queries)
        z = self.decoder_cross(z, h, latents)
        for block in self.decoder_self:
            z = block(z, h)
        return self.out(z)
