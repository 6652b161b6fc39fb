"""``snis``: self-normalised importance sampling over M candidate latents (eq. 16-17).

At each DDIM step (but the last), M candidates of the next latent are drawn with DDIM noise
σ_k, their clean estimates come from one batched denoiser pass over all B·M candidates, and
one candidate per trajectory is kept by a categorical draw with weights ∝ exp(-λ E) (computed
as a softmax, i.e. with log-sum-exp). The chosen candidate's ε̂ is handed back to the
sampler, so the next step does not evaluate the network again for it.

σ_k: the paper uses "the DDIM noise σ_k" and is silent on η; with the usual η = 0 σ_k is 0
and all M candidates coincide, so SNIS would do nothing. Here the candidates use their own
``noise_eta`` (default 1.0: DDPM's posterior σ_k), independent of the sampler's η;
``noise_eta=None``
uses the sampler's σ_k (paper-literal; a no-op at η = 0). The last step (to the clean sample)
has σ = 0 and no candidates. SNIS needs no gradients: any energy source works, the
Pinocchio oracle included.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from hamcheck.errors import InputError
from hamcheck.guidance.base import ENERGY_OPTION, FORM_OPTION, EnergyGuidance, lag_option
from hamcheck.sampling.guidance import GuidanceOption, Sweep
from hamcheck.sampling.steps import DDIMStep, StepContext, StepResult

if TYPE_CHECKING:
    import torch


# Long mostly for its declared options: one GuidanceOption per keyword, each with its why.
class SNISGuidance(EnergyGuidance):
    name = "snis"
    options: tuple[GuidanceOption, ...] = (
        ENERGY_OPTION,
        # M = 4: the paper's candidate count (§4.2), also hamcheck eval's.
        GuidanceOption(
            "m",
            "--candidates",
            int,
            default=4,
            help="candidates M per DDIM step (eq. 16)",
        ),
        # hamcheck eval's λ and lag are not the paper's (λ = 1, lag 1): with E in physical
        # units at Δt = 0.2 ms those give uniform weights (a random pick). λ = 1e4 and lag 100
        # rows (20 ms at the simulator's Δt) were chosen on one test set and confirmed on
        # another (docs/diffusion.md, "The defaults on the models that learn"); the class
        # keeps the paper's values.
        GuidanceOption(
            "lam",
            "--lam",
            float,
            default=1.0,
            eval_default=1e4,
            help="λ of the weights ∝ exp(-λ E) (eq. 17)",
        ),
        lag_option(eval_default=100),
        FORM_OPTION,
        GuidanceOption(
            "noise_eta",
            None,
            float,
            default=1.0,
            help="η of the candidates' DDIM noise σ_k, apart from the sampler's η (1: DDPM's "
            "posterior; None: the sampler's σ_k, a no-op at η = 0)",
        ),
    )

    # A sweep over M (the paper's Figure 3). The candidates carry their own noise (noise_eta),
    # so the unguided run with the same noise is SNIS with one candidate, nothing to choose;
    # plain none (η = 0) would mix the effect of sampling noise with that of guidance. With
    # noise_eta None the candidates' noise is the sampler's, and none is that run.
    sweep = Sweep(
        "m", "M", "SNIS candidates M", "SNIS sensitivity to M", neutral=1, noise_option="noise_eta"
    )

    def __init__(
        self,
        energy: Any = None,
        m: int = 4,
        lam: float = 1.0,
        noise_eta: float | None = 1.0,
        lag: int = 1,
        form: str = "state",
    ) -> None:
        super().__init__(energy, lag, form)
        if int(m) < 1:
            raise InputError(f"SNIS needs at least one candidate, got m={m}")
        if not (math.isfinite(lam) and lam >= 0):  # inf or nan: NaN weights, a random pick
            raise InputError(f"SNIS lambda must be a finite number >= 0, got {lam}")
        # Not called ``eta``: that is gradient guidance's step size (``--eta`` in hamcheck eval).
        if noise_eta is not None and not (math.isfinite(noise_eta) and noise_eta >= 0):
            raise InputError(
                f"SNIS noise_eta must be a finite number >= 0 or None, got {noise_eta}"
            )
        self.m = int(m)
        self.lam = float(lam)
        self.noise_eta = None if noise_eta is None else float(noise_eta)
        self.last_weights: torch.Tensor | None = None  # [B, M] of the latest step, for study

    def sigma(self, step: DDIMStep) -> float:
        from hamcheck.sampling.ddim import ddim_sigma

        if self.noise_eta is None:
            return step.sigma
        return ddim_sigma(self.noise_eta, step.alpha_bar, step.alpha_bar_prev)

    def step(self, step: DDIMStep, context: StepContext) -> StepResult:
        import torch

        if step.is_last:
            return StepResult(context.update(step.x0, step.eps, step.alpha_bar_prev, 0.0, None))
        b, m = step.x.shape[0], self.m
        sigma = self.sigma(step)
        # Eq. 16, all B·M candidates at once (row b·M + j is candidate j of trajectory b).
        noise = (
            context.draw_noise((b, m, *step.x.shape[1:]), step.x).flatten(0, 1)
            if sigma > 0
            else None
        )
        x0 = step.x0.repeat_interleave(m, 0)
        eps = step.eps.repeat_interleave(m, 0)
        candidates = context.update(x0, eps, step.alpha_bar_prev, sigma, noise)
        if m == 1:  # nothing to choose: exactly the unguided step with the same noise
            return StepResult(candidates)
        with torch.no_grad():
            eps_next = context.denoise(candidates, step.k_prev, step.index + 1)
            x0_next, _ = context.clean(candidates, eps_next, step.k_prev)
            energy = self.energy(context.problem, x0_next)
        log_w = -self.lam * energy.reshape(b, m).double()
        log_w = torch.nan_to_num(log_w, nan=-torch.inf)
        # A trajectory whose every candidate is non-finite falls back to uniform weights.
        log_w = torch.where(torch.isinf(log_w).all(1, keepdim=True), torch.zeros_like(log_w), log_w)
        weights = torch.softmax(log_w, dim=1)  # eq. 17, normalised via log-sum-exp
        self.last_weights = weights
        pick = torch.multinomial(weights.cpu(), 1, generator=context.select_generator).squeeze(1)
        rows = torch.arange(b) * m + pick
        rows = rows.to(candidates.device)
        return StepResult(candidates[rows], eps_next[rows])
