"""The DDIM sampling loop (Song et al., 2020), apart from the network and the guidance.

The three pieces meet through two small interfaces (diffusers' model / scheduler / guider):

- a ``denoise(x, k, step) -> ε̂`` callable that the generator builds around its network (it
  knows the torques, time positions and context subsets; ``x`` may hold r·B rows, r copies of
  each trajectory, for SNIS candidates);
- a guidance object with ``step(step: DDIMStep, context: StepContext) -> StepResult``
  (:mod:`hamcheck.sampling.guidance`); :class:`hamcheck.guidance.none.NoGuidance` is the
  plain update.

Latents are normalised states [B, N, S]. Observed pairs (the initial state, an optional
prefix; :class:`~hamcheck.sampling.observed.Observed`) are imposed on every latent at its noise
level and on every clean estimate, and set exactly on the result, so each sample starts at
(q0, p0) to the last bit.

The sampler holds its settings only: what one ``sample`` call needs (the denoiser, the
observed pairs, the problem, the generators) lives in that call's
:class:`~hamcheck.sampling.steps.StepContext`, so one sampler can serve several runs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hamcheck.nn.diffusion_core import CosineSchedule
from hamcheck.sampling.observed import Observed
from hamcheck.sampling.steps import DDIMStep, Denoise, StepContext, StepResult

__all__ = [
    "DDIMSampler",
    "DDIMStep",
    "Denoise",
    "Observed",
    "StepContext",
    "StepResult",
    "ddim_sigma",
    "ddim_timesteps",
    "gaussian_smooth_rows",
]


def ddim_timesteps(diffusion_steps: int, steps: int) -> list[int]:
    """``steps`` diffusion indices from K-1 down to 0, evenly spaced (rounded), K-1 included."""
    if not 1 <= steps <= diffusion_steps:
        raise ValueError(f"DDIM steps must be in 1..{diffusion_steps}, got {steps}")
    if steps == 1:
        return [diffusion_steps - 1]
    grid = np.round(np.linspace(0, diffusion_steps - 1, steps)).astype(int)
    return [int(k) for k in np.unique(grid)[::-1]]


def ddim_sigma(eta: float, alpha_bar: float, alpha_bar_prev: float) -> float:
    """DDIM's σ_k = η √((1-ᾱ_prev)/(1-ᾱ_k)) √(1 - ᾱ_k/ᾱ_prev); η = 1 is the DDPM posterior."""
    if eta == 0.0:
        return 0.0
    ratio = (1 - alpha_bar_prev) / (1 - alpha_bar)
    return float(eta * np.sqrt(ratio) * np.sqrt(1 - alpha_bar / alpha_bar_prev))


def gaussian_smooth_rows(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """x [B, N, S] convolved along N with a normalised Gaussian of σ = ``sigma`` rows,
    edges replicated (a constant trajectory stays constant)."""
    radius = min(int(np.ceil(3 * sigma)), x.shape[1] - 1)
    if radius < 1:
        return x
    offsets = torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device)
    kernel = torch.exp(-0.5 * (offsets / sigma) ** 2)
    kernel = (kernel / kernel.sum()).expand(x.shape[2], 1, -1)
    rows = x.transpose(1, 2)  # [B, S, N]
    padded = torch.nn.functional.pad(rows, (radius, radius), mode="replicate")
    return torch.nn.functional.conv1d(padded, kernel, groups=x.shape[2]).transpose(1, 2)


# Long as a class, short per method: the loop and the step pieces it hands guidance
# (clean, update, draw_noise) share one schedule and its settings.
class DDIMSampler:
    """Configurable DDIM: ``steps`` (default 20) with K-1 in the grid, η, clean-estimate clip,
    and an optional Gaussian smoothing of the clean estimate along time (``smooth`` = σ in
    rows; 0 = off, the paper's sampler).

    ``clip`` bounds the clean estimate (normalised units): a number c for [-c, c], or a pair
    of per-dimension (low, high) tensors (the generators pass the training data's range);
    ε̂ is then recomputed from the clipped estimate so the update stays a DDIM step (as
    diffusers does); None disables it. At k = K-1 the cosine schedule has √ᾱ ≈ 5e-5, so
    the unclipped estimate is ε̂'s error x 2·10⁴, and the clip decides what the first step
    puts into the latent (√ᾱ_prev x̂0 ≈ 0.08 x̂0): a tight clip matters.
    """

    def __init__(
        self,
        schedule: CosineSchedule,
        steps: int = 20,
        eta: float = 0.0,
        clip: float | tuple[torch.Tensor, torch.Tensor] | None = 5.0,
        smooth: float = 0.0,
    ) -> None:
        if eta < 0:
            raise ValueError(f"DDIM eta must be >= 0, got {eta}")
        if smooth < 0:
            raise ValueError(f"smooth (σ in rows) must be >= 0, got {smooth}")
        self.smooth = float(smooth)
        if isinstance(clip, int | float) and clip <= 0:
            raise ValueError(f"clip must be positive or None, got {clip}")
        self.schedule = schedule
        self.steps = int(steps)
        self.eta = float(eta)
        self.clip = clip
        self.timesteps = ddim_timesteps(schedule.steps, self.steps)
        # ᾱ of every step as Python floats (exactly float(schedule.alpha_bar(k))), read
        # several times a step.
        self._alphas_cumprod = [float(a) for a in schedule.alphas_cumprod.tolist()]

    def settings(self) -> dict[str, Any]:
        clip = self.clip if self.clip is None or isinstance(self.clip, float | int) else "data"
        return {"steps": self.steps, "eta": self.eta, "clip": clip, "smooth": self.smooth}

    def alpha_bar(self, k: int) -> float:
        """ᾱ_k; k = -1 is the clean target of the last step (ᾱ = 1)."""
        return self._alphas_cumprod[k] if k >= 0 else 1.0

    # -- the pieces of one step, used by the loop and by guidance (through StepContext) ----

    def clean(
        self, x: torch.Tensor, eps: torch.Tensor, k: int, observed: Observed | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(x0, ε̂) from x at level k: eq. 13, clipped, ``observed`` pairs set clean."""
        alpha_bar = self.alpha_bar(k)
        x0 = (x - (1 - alpha_bar) ** 0.5 * eps) / alpha_bar**0.5
        changed = False
        if self.smooth > 0:
            x0, changed = gaussian_smooth_rows(x0, self.smooth), True
        if self.clip is not None:
            if isinstance(self.clip, tuple):
                low, high = (b.to(x0.dtype) for b in self.clip)
                x0 = torch.maximum(torch.minimum(x0, high), low)
            else:
                x0 = x0.clamp(-self.clip, self.clip)
            changed = True
        if observed is not None:
            x0 = observed.impose(x0, 1.0)
            changed = True
        if changed:  # keep (x, x0, ε̂) consistent: ε̂ = the noise that maps x0 to x
            eps = (x - alpha_bar**0.5 * x0) / (1 - alpha_bar) ** 0.5
        return x0, eps

    def update(
        self,
        x0: torch.Tensor,
        eps: torch.Tensor,
        alpha_bar_prev: float,
        sigma: float,
        noise: torch.Tensor | None,
        observed: Observed | None = None,
    ) -> torch.Tensor:
        """x_prev = √ᾱ_prev x0 + √(1-ᾱ_prev-σ²) ε̂ + σ z (eq. 15; η = 0 drops the σ terms),
        ``observed`` pairs imposed at ᾱ_prev."""
        coef = max(1 - alpha_bar_prev - sigma**2, 0.0) ** 0.5
        x_prev = alpha_bar_prev**0.5 * x0 + coef * eps
        if sigma > 0:
            x_prev = x_prev + sigma * noise
        if observed is not None:
            x_prev = observed.impose(x_prev, alpha_bar_prev)
        return x_prev

    def draw_noise(
        self,
        shape: tuple[int, ...],
        like: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """N(0, I) noise of ``shape`` drawn on the CPU from ``generator`` (None: torch's
        global one), then moved to ``like``'s dtype and device."""
        return torch.randn(shape, generator=generator, dtype=like.dtype).to(like.device)

    # -- the loop --------------------------------------------------------------------------

    def sample(
        self,
        denoise: Denoise,
        x_init: torch.Tensor,
        guidance: Any,
        noise_generator: torch.Generator,
        observed: Observed | None = None,
        problem: Any = None,
        select_generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Run the grid from x_init ~ N(0, I) [B, N, S]; returns the clean sample [B, N, S].

        ``noise_generator`` draws DDIM noise (and SNIS candidates), ``select_generator`` the
        SNIS choices, so guidance that draws nothing leaves the noise stream untouched.
        ``problem`` (a :class:`hamcheck.sampling.problem.GuidanceProblem`) is for guidance.
        All of them reach guidance through one :class:`StepContext` made for this call;
        nothing is stored on the sampler.
        """
        context = StepContext(self, denoise, observed, problem, noise_generator, select_generator)
        x = x_init
        k0 = self.timesteps[0]
        if observed is not None:
            x = observed.impose(x, self.alpha_bar(k0))
        cached: torch.Tensor | None = None
        for i, k in enumerate(self.timesteps):
            k_prev = self.timesteps[i + 1] if i + 1 < len(self.timesteps) else -1
            alpha_bar, alpha_bar_prev = self.alpha_bar(k), self.alpha_bar(k_prev)
            eps = cached if cached is not None else denoise(x, k, i)
            x0, eps = self.clean(x, eps, k, observed)
            sigma = ddim_sigma(self.eta, alpha_bar, alpha_bar_prev) if k_prev >= 0 else 0.0
            step = DDIMStep(
                i, len(self.timesteps), k, k_prev, alpha_bar, alpha_bar_prev, sigma, x, eps, x0
            )
            result = guidance.step(step, context)
            x, cached = result.x_prev, result.eps_prev
        if observed is not None:
            x = observed.impose(x, 1.0)
        return x
