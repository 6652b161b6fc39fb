"""Diffusion core shared by the DPF and the Transformer baseline.

- :class:`CosineSchedule`: Nichol & Dhariwal's cosine ᾱ with K = 1000 steps, forward noising
  q(s_k | s_0) and the clean estimate implied by an ε-prediction (eq. 13).
- :class:`StateNormaliser`: per-dimension mean/std of the training states. The networks and
  the sampler work on normalised states; guidance energies and outputs are physical.
- :func:`fourier_step_encoding` / :func:`sinusoidal_time_encoding`: the token encodings of
  Table 1 (diffusion step: 64 bands -> R^128; time: 32 bands -> R^64).
- :class:`SamplingCache` / :func:`step_encoding_table`: what a denoiser reads at every step
  of one sampling run that does not change between steps, computed once (sampling only).

Indices are 0-based: k ∈ {0, ..., K-1}, ᾱ_k = Π_{s<=k} (1 - β_s) (the paper's k = 1..K).
Names: ``alpha_bar(k)`` is ᾱ_k at step k (here a tensor, on the DDIM sampler a float) and
``alpha_bar`` a value of it; ``alphas_cumprod`` is the table [K] of every step's ᾱ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
from torch import nn

DEFAULT_STEPS = 1000
COSINE_OFFSET = 0.008  # Nichol & Dhariwal's s: keeps β_0 from being vanishingly small
MAX_BETA = 0.999  # their clip: the last β would otherwise be 1 (ᾱ = 0 exactly)


class CosineSchedule(nn.Module):
    """ᾱ_k = f(k+1) / f(0), f(u) = cos²((u/K + s)/(1 + s) · π/2), betas clipped at 0.999.

    Stored as float64 buffers: ᾱ near k = K-1 is ~1e-9 and float32 loses the tail.
    """

    def __init__(self, steps: int = DEFAULT_STEPS) -> None:
        super().__init__()
        if steps < 2:
            raise ValueError(f"a diffusion schedule needs at least 2 steps, got {steps}")
        self.steps = int(steps)
        u = torch.arange(steps + 1, dtype=torch.float64) / steps
        f = torch.cos((u + COSINE_OFFSET) / (1 + COSINE_OFFSET) * math.pi / 2) ** 2
        betas = (1 - f[1:] / f[:-1]).clamp(max=MAX_BETA)
        self.register_buffer("betas", betas, persistent=False)
        # ᾱ of every step [K]; read it through alpha_bar(k), which also knows k = -1
        self.register_buffer("alphas_cumprod", torch.cumprod(1 - betas, 0), persistent=False)

    def alpha_bar(self, k: torch.Tensor | int, like: torch.Tensor | None = None) -> torch.Tensor:
        """ᾱ_k at step(s) k; k = -1 means "clean" (ᾱ = 1), the target of the last DDIM step."""
        table = self.alphas_cumprod
        k = torch.as_tensor(k, device=table.device)
        out = torch.where(k >= 0, table[k.clamp(min=0)], torch.ones_like(table[0]))
        if like is not None:
            out = out.to(device=like.device, dtype=like.dtype)
        return out

    def add_noise(self, s0: torch.Tensor, noise: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """s_k = √ᾱ_k s_0 + √(1-ᾱ_k) ε with k [B] broadcast over the trailing axes of s0."""
        alpha_bar = _expand(self.alpha_bar(k, like=s0), s0)
        return alpha_bar.sqrt() * s0 + (1 - alpha_bar).sqrt() * noise

    def clean_estimate(self, s_k: torch.Tensor, eps: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """Eq. 13: ŝ_0 = (s_k - √(1-ᾱ_k) ε̂) / √ᾱ_k."""
        alpha_bar = _expand(self.alpha_bar(k, like=s_k), s_k)
        return (s_k - (1 - alpha_bar).sqrt() * eps) / alpha_bar.sqrt()

    def implied_noise(self, s_k: torch.Tensor, s0: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """The ε that maps s_0 to s_k (used after clipping the clean estimate)."""
        alpha_bar = _expand(self.alpha_bar(k, like=s_k), s_k)
        return (s_k - alpha_bar.sqrt() * s0) / (1 - alpha_bar).sqrt()


def _expand(values: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """[B] (or scalar) -> [B, 1, ..., 1] to broadcast against ``like`` [B, ...]."""
    if values.ndim == 0:
        return values
    return values.reshape(values.shape[0], *([1] * (like.ndim - 1)))


class StateNormaliser(nn.Module):
    """s = [q, p] -> (s - mean) / std per dimension, with statistics of the training states.

    Buffers, so they travel in the checkpoint with the weights. A constant dimension (std 0)
    is divided by 1 instead of 0.
    """

    def __init__(self, state_dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(state_dim))
        self.register_buffer("std", torch.ones(state_dim))
        # Range of the normalised training states: the sampler's default clip bounds.
        self.register_buffer("low", torch.full((state_dim,), -5.0))
        self.register_buffer("high", torch.full((state_dim,), 5.0))

    @torch.no_grad()
    def fit(self, states: torch.Tensor, centred: bool = True) -> None:
        """``centred=False`` keeps the mean at 0 and scales by the RMS (zero stays zero)."""
        flat = states.reshape(-1, states.shape[-1]).to(self.mean.dtype)
        self.mean.copy_(flat.mean(0) if centred else torch.zeros_like(self.mean))
        std = flat.std(0) if centred else flat.pow(2).mean(0).sqrt()
        self.std.copy_(torch.where(std > 1e-12, std, torch.ones_like(std)))
        z = (flat - self.mean) / self.std
        self.low.copy_(z.min(0).values)
        self.high.copy_(z.max(0).values)

    def normalise(self, s: torch.Tensor) -> torch.Tensor:
        return (s - self.mean.to(s.dtype)) / self.std.to(s.dtype)

    def unnormalise(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.std.to(z.dtype) + self.mean.to(z.dtype)


def per_token_steps(k: torch.Tensor, tokens: int) -> torch.Tensor:
    """Diffusion steps [B] (one per trajectory) or [B, N] (one per token) -> [B, N].

    Per-token steps let clean observed pairs (step 0) sit beside noisy ones (step k).
    """
    return k.unsqueeze(1).expand(-1, tokens) if k.ndim == 1 else k


def fourier_step_encoding(
    k: torch.Tensor, bands: int = 64, steps: int = DEFAULT_STEPS
) -> torch.Tensor:
    """Diffusion step k [...] -> [..., 2·bands]: sin/cos at log-spaced frequencies.

    The angle of band j is (k/K)·π·2^{j·log2(K)/(bands-1)}, so the lowest band turns by half a
    period over the whole schedule and the highest resolves single steps.
    """
    pos = k.to(torch.float32) / steps
    exponents = torch.linspace(0.0, math.log2(steps), bands, device=k.device)
    angles = pos.unsqueeze(-1) * math.pi * torch.exp2(exponents)
    return torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)


def sinusoidal_time_encoding(
    position: torch.Tensor, bands: int = 32, base: float = 1e4
) -> torch.Tensor:
    """Absolute time position [...] (in training steps, t / Δt_train) -> [..., 2·bands].

    Vaswani et al.'s encoding: frequencies base^(-j/bands). It depends on the absolute
    position only, so step i encodes the same in a trajectory of any length.
    """
    freqs = base ** (-torch.arange(bands, device=position.device, dtype=torch.float32) / bands)
    angles = position.to(torch.float32).unsqueeze(-1) * freqs
    return torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)


def step_encoding_table(
    bands: int, steps: int, dtype: torch.dtype, device: torch.device | str | None = None
) -> torch.Tensor:
    """[K, 2·bands]: :func:`fourier_step_encoding` of every step 0..K-1, in ``dtype``.

    Row k is bit for bit the encoding of a token at step k: the encoding is elementwise in k
    (sin and cos go through the same vectorised kernels whatever a tensor's size), so looking
    rows up replaces computing B·N·bands sines and cosines at every DDIM step.
    """
    k = torch.arange(steps, device=device)
    return fourier_step_encoding(k, bands, steps).to(dtype)


@dataclass
class SamplingCache:
    """The inputs of one sampling run that stay the same at every DDIM step, per trajectory
    row [B, ...], computed once by the network's ``prepare`` (the DPF's and the Transformer's
    ``forward(..., cache=...)`` then reuse them instead of recomputing them each step):

    - ``time``: the time encoding of the query positions [B, N, 2·time_bands];
    - ``tau``: the DPF's torque embedding MLP_τ(τ_{t_{i-1}}) [B, N-1, adaln_dim]; the
      Transformer's torques in the network's dtype [B, N, dτ];
    - ``initial``: the initial-conditioning embedding of the clean row-0 token [B, 1, dim]
      (None: the network has none, or row 0 is not clean and changes between steps);
    - ``steps``: :func:`step_encoding_table` of the network;
    - ``row``: the DPF's row-conditioning embedding of each query's own torque and time
      [B, N, adaln_dim] (None: the network has none).

    ``rows(a, b)`` is the cache of trajectories a..b-1 (views), for a batch run in chunks.
    """

    time: torch.Tensor
    tau: torch.Tensor
    initial: torch.Tensor | None
    steps: torch.Tensor
    row: torch.Tensor | None = None

    def rows(self, start: int, stop: int) -> SamplingCache:
        def cut(value: torch.Tensor | None, name: str) -> torch.Tensor | None:
            return value if value is None or name == "steps" else value[start:stop]

        return SamplingCache(**{f.name: cut(getattr(self, f.name), f.name) for f in fields(self)})
