"""``none``: the plain DDIM update, no energy involved.

The sampler's types are imported only when a diffusion sampler calls ``step``, so a numpy
generator (a plugin) can take ``--guidance none`` without torch installed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hamcheck.generators.ddim import DDIMSampler, DDIMStep, StepResult


class NoGuidance:
    name = "none"

    def __init__(self, **options: Any) -> None:
        if options:
            raise TypeError(f"guidance 'none' takes no options, got {', '.join(options)}")

    def settings(self) -> dict[str, Any]:
        return {"name": self.name}

    def step(self, step: DDIMStep, sampler: DDIMSampler) -> StepResult:
        from hamcheck.generators.ddim import StepResult

        noise = sampler.draw_noise(tuple(step.x.shape), step.x) if step.sigma > 0 else None
        return StepResult(sampler.update(step.x0, step.eps, step.ab_prev, step.sigma, noise))
