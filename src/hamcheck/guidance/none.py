"""``none``: the plain DDIM update, no energy involved.

Neither this module nor the sampling types it uses import torch, so a numpy generator (a
plugin) can take ``--guidance none`` without torch installed.
"""

from __future__ import annotations

from typing import Any

from hamcheck.sampling.guidance import GuidanceOption
from hamcheck.sampling.steps import DDIMStep, StepContext, StepResult


class NoGuidance:
    """The :class:`~hamcheck.sampling.guidance.Guidance` that guides nothing; no options."""

    name = "none"
    options: tuple[GuidanceOption, ...] = ()

    def __init__(self, **options: Any) -> None:
        if options:
            raise TypeError(f"guidance 'none' takes no options, got {', '.join(options)}")

    def step(self, step: DDIMStep, context: StepContext) -> StepResult:
        noise = context.draw_noise(tuple(step.x.shape), step.x) if step.sigma > 0 else None
        return StepResult(context.update(step.x0, step.eps, step.alpha_bar_prev, step.sigma, noise))
