"""The DDIM sampling loop (Song et al., 2020), apart from the network and the guidance.

The three pieces meet through two small interfaces (diffusers' model / scheduler / guider):

- a ``denoise(x, k, step) -> ε̂`` callable that the generator builds around its network (it
  knows the torques, time positions and context subsets; ``x`` may hold r·B rows, r copies of
  each trajectory, for SNIS candidates);
- a guidance object with ``step(step: DDIMStep, sampler: DDIMSampler) -> StepResult``
  (:mod:`hamcheck.guidance`); :class:`hamcheck.guidance.none.NoGuidance` is the plain update.

Latents are normalised states [B, N, S]. Observed pairs (the initial state, an optional
prefix) are imposed on every latent at its noise level and on every clean estimate, and set
exactly on the result, so each sample starts at (q0, p0) to the last bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from hamcheck.nn.diffusion import CosineSchedule

Denoise = Callable[[torch.Tensor, int, int], torch.Tensor]


def ddim_timesteps(diffusion_steps: int, steps: int) -> list[int]:
    """``steps`` diffusion indices from K-1 down to 0, evenly spaced (rounded), K-1 included."""
    if not 1 <= steps <= diffusion_steps:
        raise ValueError(f"DDIM steps must be in 1..{diffusion_steps}, got {steps}")
    if steps == 1:
        return [diffusion_steps - 1]
    grid = np.round(np.linspace(0, diffusion_steps - 1, steps)).astype(int)
    return [int(k) for k in np.unique(grid)[::-1]]


def ddim_sigma(eta: float, ab: float, ab_prev: float) -> float:
    """DDIM's σ_k = η √((1-ᾱ_prev)/(1-ᾱ_k)) √(1 - ᾱ_k/ᾱ_prev); η = 1 is the DDPM posterior."""
    if eta == 0.0:
        return 0.0
    return float(eta * np.sqrt((1 - ab_prev) / (1 - ab)) * np.sqrt(1 - ab / ab_prev))


@dataclass
class Observed:
    """Known pairs: query positions ``index`` [n_obs] with normalised clean states ``values``
    [B, n_obs, S]; ``noise`` [B, n_obs, S] is the fixed ε that brings them to any level k."""

    index: torch.Tensor
    values: torch.Tensor
    noise: torch.Tensor
    # values and noise repeated r times (SNIS candidates), made once per r; treat the three
    # fields as read-only once imposing started.
    _repeated: dict[int, tuple[torch.Tensor, torch.Tensor]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _prefix: bool | None = field(default=None, init=False, repr=False, compare=False)

    def repeated(self, reps: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(values, noise) for r·B rows: each trajectory's r times in a row."""
        if reps == 1:
            return self.values, self.noise
        if reps not in self._repeated:
            self._repeated[reps] = (
                self.values.repeat_interleave(reps, 0),
                self.noise.repeat_interleave(reps, 0),
            )
        return self._repeated[reps]

    def impose(self, x: torch.Tensor, ab: float) -> torch.Tensor:
        """x [r·B, N, S] with the observed rows at noise level ᾱ = ``ab`` (1 = clean)."""
        values, noise = self.repeated(x.shape[0] // self.values.shape[0])
        known = (ab**0.5) * values + ((1 - ab) ** 0.5) * noise
        if self._prefix is None:  # rows 0..n-1, as the generators observe them
            first = torch.arange(self.index.numel(), device=self.index.device)
            self._prefix = torch.equal(self.index.reshape(-1).to(first.dtype), first)
        if self._prefix and known.dtype == x.dtype:
            return torch.cat([known, x[:, known.shape[1] :]], dim=1)  # the same values, one op
        x = x.clone()
        x[:, self.index] = known
        return x


@dataclass
class DDIMStep:
    """What guidance sees at one step: latent x at level k, ε̂ and the clean estimate x0."""

    index: int  # position in the grid, 0 = noisiest
    count: int  # number of steps in the grid
    k: int
    k_prev: int  # -1 for the last step (to the clean sample)
    ab: float
    ab_prev: float
    sigma: float  # the sampler's σ_k for its η
    x: torch.Tensor
    eps: torch.Tensor
    x0: torch.Tensor

    @property
    def is_last(self) -> bool:
        return self.k_prev < 0


@dataclass
class StepResult:
    """The next latent, and optionally ε̂ of that latent at k_prev (SNIS computed it already
    for the chosen candidate; the sampler then skips the denoiser call of the next step)."""

    x_prev: torch.Tensor
    eps_prev: torch.Tensor | None = None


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
        # ᾱ_k as Python floats (exactly float(schedule.ab(k))), read several times a step.
        self._alpha_bar = [float(a) for a in schedule.alpha_bar.tolist()]
        # Set for the duration of one ``sample`` call, for guidance to use.
        self.observed: Observed | None = None
        self.noise_generator: torch.Generator | None = None
        self.select_generator: torch.Generator | None = None
        self.denoise: Denoise | None = None
        self.problem: Any = None

    def settings(self) -> dict[str, Any]:
        clip = self.clip if self.clip is None or isinstance(self.clip, float | int) else "data"
        return {"steps": self.steps, "eta": self.eta, "clip": clip, "smooth": self.smooth}

    def ab(self, k: int) -> float:
        """ᾱ_k; k = -1 is the clean target of the last step (ᾱ = 1)."""
        return self._alpha_bar[k] if k >= 0 else 1.0

    # -- the pieces of one step, used by the loop and by guidance -------------------------

    def clean(
        self, x: torch.Tensor, eps: torch.Tensor, k: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(x0, ε̂) from x at level k: eq. 13, clipped, observed pairs set clean."""
        ab = self.ab(k)
        x0 = (x - (1 - ab) ** 0.5 * eps) / ab**0.5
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
        if self.observed is not None:
            x0 = self.observed.impose(x0, 1.0)
            changed = True
        if changed:  # keep (x, x0, ε̂) consistent: ε̂ = the noise that maps x0 to x
            eps = (x - ab**0.5 * x0) / (1 - ab) ** 0.5
        return x0, eps

    def update(
        self,
        x0: torch.Tensor,
        eps: torch.Tensor,
        ab_prev: float,
        sigma: float,
        noise: torch.Tensor | None,
    ) -> torch.Tensor:
        """x_prev = √ᾱ_prev x0 + √(1-ᾱ_prev-σ²) ε̂ + σ z (eq. 15; η = 0 drops the σ terms)."""
        coef = max(1 - ab_prev - sigma**2, 0.0) ** 0.5
        x_prev = ab_prev**0.5 * x0 + coef * eps
        if sigma > 0:
            x_prev = x_prev + sigma * noise
        if self.observed is not None:
            x_prev = self.observed.impose(x_prev, ab_prev)
        return x_prev

    def draw_noise(self, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
        return torch.randn(shape, generator=self.noise_generator, dtype=like.dtype).to(like.device)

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
        ``problem`` (a :class:`hamcheck.guidance.base.GuidanceProblem`) is for guidance.
        """
        self.observed, self.noise_generator, self.denoise = observed, noise_generator, denoise
        self.problem, self.select_generator = problem, select_generator
        try:
            x = x_init
            k0 = self.timesteps[0]
            if observed is not None:
                x = observed.impose(x, self.ab(k0))
            cached: torch.Tensor | None = None
            for i, k in enumerate(self.timesteps):
                k_prev = self.timesteps[i + 1] if i + 1 < len(self.timesteps) else -1
                ab, ab_prev = self.ab(k), self.ab(k_prev)
                eps = cached if cached is not None else denoise(x, k, i)
                x0, eps = self.clean(x, eps, k)
                step = DDIMStep(
                    i, len(self.timesteps), k, k_prev, ab, ab_prev,
                    ddim_sigma(self.eta, ab, ab_prev) if k_prev >= 0 else 0.0,
                    x, eps, x0,
                )  # fmt: skip
                result = guidance.step(step, self)
                x, cached = result.x_prev, result.eps_prev
            if observed is not None:
                x = observed.impose(x, 1.0)
            return x
        finally:
            self.observed = self.noise_generator = self.denoise = None
            self.problem = self.select_generator = None
