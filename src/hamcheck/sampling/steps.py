"""What the DDIM loop and a guidance strategy exchange at one step.

- :class:`DDIMStep`: what guidance sees (latent x at level k, ε̂, the clean estimate x0, the
  schedule values ᾱ_k, ᾱ_{k_prev} and σ_k);
- :class:`StepResult`: what it answers (the next latent, optionally its ε̂);
- :class:`StepContext`: everything one ``DDIMSampler.sample`` call gives guidance, passed
  explicitly at every step (the sampler keeps no per-call state): the denoiser, the observed
  pairs, the :class:`~hamcheck.sampling.problem.GuidanceProblem`, the two torch generators,
  and the sampler's operations with this call's observed pairs applied.

Importing this module does not import torch (``none`` guidance imports it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

    from hamcheck.sampling.ddim import DDIMSampler
    from hamcheck.sampling.observed import Observed
    from hamcheck.sampling.problem import GuidanceProblem

#: ``denoise(x, k, step) -> ε̂``: the generator's network at diffusion level k, DDIM grid
#: index ``step``; ``x`` may hold r·B rows (r copies of each trajectory, SNIS candidates).
Denoise = Callable[["torch.Tensor", int, int], "torch.Tensor"]


@dataclass
class DDIMStep:
    """What guidance sees at one step: latent x at level k, ε̂ and the clean estimate x0.

    ``alpha_bar`` = ᾱ_k and ``alpha_bar_prev`` = ᾱ_{k_prev} (1 for the last step's clean
    target)."""

    index: int  # position in the grid, 0 = noisiest
    count: int  # number of steps in the grid
    k: int
    k_prev: int  # -1 for the last step (to the clean sample)
    alpha_bar: float
    alpha_bar_prev: float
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


@dataclass(frozen=True)
class StepContext:
    """What one ``sample`` call gives guidance: ``guidance.step(step, context)``.

    Fields: ``sampler`` (the :class:`~hamcheck.sampling.ddim.DDIMSampler`, for its settings),
    ``denoise`` (the network, ``denoise(x, k, step) -> ε̂``), ``observed`` (the known pairs or
    None), ``problem`` (the :class:`~hamcheck.sampling.problem.GuidanceProblem` or None),
    ``noise_generator`` (DDIM and SNIS candidate noise), ``select_generator`` (SNIS choices).

    Methods :meth:`clean`, :meth:`update`, :meth:`draw_noise` are the sampler's, with this
    call's observed pairs and noise generator; the sampler's settings (``eta``, ``timesteps``)
    are on :attr:`sampler`.
    """

    sampler: DDIMSampler
    denoise: Denoise
    observed: Observed | None = None
    problem: GuidanceProblem | None = None
    noise_generator: torch.Generator | None = None
    select_generator: torch.Generator | None = None

    def alpha_bar(self, k: int) -> float:
        """ᾱ_k of the sampler's schedule; k = -1 is the clean target (ᾱ = 1)."""
        return self.sampler.alpha_bar(k)

    def clean(
        self, x: torch.Tensor, eps: torch.Tensor, k: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(x0, ε̂) from x at level k (eq. 13, clipped, observed pairs set clean)."""
        return self.sampler.clean(x, eps, k, self.observed)

    def update(
        self,
        x0: torch.Tensor,
        eps: torch.Tensor,
        alpha_bar_prev: float,
        sigma: float,
        noise: torch.Tensor | None,
    ) -> torch.Tensor:
        """x_prev = √ᾱ_prev x0 + √(1-ᾱ_prev-σ²) ε̂ + σ z (eq. 15), observed pairs imposed."""
        return self.sampler.update(x0, eps, alpha_bar_prev, sigma, noise, self.observed)

    def draw_noise(self, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
        """Standard normal noise of ``shape`` from this call's noise generator, ``like``'s
        dtype and device."""
        return self.sampler.draw_noise(shape, like, self.noise_generator)
