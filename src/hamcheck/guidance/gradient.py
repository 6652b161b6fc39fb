"""``gradient``: a step on the clean estimate along -∇E (eq. 14-15, Steered Diffusion).

    x̃0 = x̂0 - η √(1-ᾱ_k) ∇_{x̂0} E(x̂0; τ),   x_{k-1} = √ᾱ_{k-1} x̃0 + √(1-ᾱ_{k-1}) ε̂

E is physical (eq. 11-12 with the request's Δt); its gradient is taken with respect to the
*normalised* clean estimate the sampler works on (autograd through the un-normalisation).
η is measured in the units of the absolutely normalised state (the paper's "normalized
state"), whatever the model's latent: for an offset-latent model (hamcheck.nn.
diffusion_model) the step is mapped through ``GuidanceProblem.step_scale``, so η = 0.01
moves a state by the same physical amount under both representations.
Defaults are the paper's one-step rule (η = 0.01, one step, every DDIM step); the options
give the paper authors' practical variant: ``normalize`` the gradient (unit L2 norm per
trajectory), repeat it ``inner_steps`` times, and only on a ``window`` of the DDIM steps.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from hamcheck.errors import InputError
from hamcheck.guidance.base import ENERGY_OPTION, FORM_OPTION, EnergyGuidance, lag_option
from hamcheck.sampling.guidance import GuidanceOption
from hamcheck.sampling.steps import DDIMStep, StepContext, StepResult

if TYPE_CHECKING:
    import torch

NORMALIZE = ("none", "l2")


def parse_window(window: Any) -> slice | None:
    """None (every step), a (start, stop) pair or a "start:stop" string over grid indices
    (0 = the noisiest step; Python slice rules, so "-5:" is the last five steps)."""
    if window is None or window == "":
        return None
    if isinstance(window, slice):
        return window
    if isinstance(window, str):
        parts = window.split(":")
        if len(parts) != 2:
            raise InputError(f"window must look like 'start:stop', got {window!r}")
        try:
            bounds = [int(p) if p.strip() else None for p in parts]
        except ValueError:
            raise InputError(f"window must look like 'start:stop', got {window!r}") from None
        return slice(*bounds)
    try:
        start, stop = window
    except (TypeError, ValueError):
        raise InputError(f"window must be (start, stop) or 'start:stop', got {window!r}") from None
    return slice(start, stop)


# Long mostly for its declared options: one GuidanceOption per keyword, each with its why.
class GradientGuidance(EnergyGuidance):
    name = "gradient"
    options: tuple[GuidanceOption, ...] = (
        ENERGY_OPTION,
        # η = 0.01: the paper's step size (§4.2), also hamcheck eval's.
        GuidanceOption(
            "eta",
            "--eta",
            float,
            default=0.01,
            eval_default=0.01,
            help="step size on the clean estimate, in absolutely normalised-state units (eq. 14)",
        ),
        GuidanceOption(
            "normalize",
            None,
            object,  # a bool or its name: True or 'l2', False or 'none'
            default=False,
            help="divide the gradient by its L2 norm per trajectory (True or 'l2'; False or "
            "'none')",
            choices=(False, True, "none", "l2"),
        ),
        GuidanceOption("inner_steps", None, int, default=1, help="gradient steps per DDIM step"),
        GuidanceOption(
            "window",
            None,
            str,
            default=None,
            help="the DDIM steps it acts on: 'start:stop' over grid indices, 0 = the noisiest "
            "(None: every step)",
        ),
        # hamcheck eval keeps the paper's one-step energy (lag 1) for gradient guidance: at
        # lag 100 (SNIS's eval default) its step moves the samples too far (oracle HamRes
        # 1.65-5.8x on 2dof, RMSE_q 1.02-1.35x on 3dof in the study; docs/diffusion.md, "The
        # defaults on the models that learn").
        lag_option(eval_default=1),
        FORM_OPTION,
    )

    def __init__(
        self,
        energy: Any = None,
        eta: float = 0.01,
        normalize: bool | str = False,
        inner_steps: int = 1,
        window: Any = None,
        lag: int = 1,
        form: str = "state",
    ) -> None:
        super().__init__(energy, lag, form)
        if not (math.isfinite(eta) and eta >= 0):  # nan or inf would wreck every sample
            raise InputError(f"gradient guidance eta must be a finite number >= 0, got {eta}")
        if inner_steps < 1:
            raise InputError(f"inner_steps must be >= 1, got {inner_steps}")
        normalize = {True: "l2", False: "none"}.get(normalize, normalize)
        if normalize not in NORMALIZE:
            raise InputError(f"normalize must be one of {NORMALIZE}, got {normalize!r}")
        self.eta = float(eta)
        self.normalize = normalize
        self.inner_steps = int(inner_steps)
        self.window = parse_window(window)

    def active(self, step: DDIMStep) -> bool:
        return self.window is None or step.index in range(step.count)[self.window]

    def guide(self, x0: torch.Tensor, step: DDIMStep, context: StepContext) -> torch.Tensor:
        """x̃0 after ``inner_steps`` steps of size η√(1-ᾱ_k) along -∇E (or its unit direction)."""
        import torch

        problem = context.problem
        source = self.source(problem)
        if not source.differentiable:
            raise InputError(
                f"gradient guidance needs a differentiable energy; {source.label} is not "
                "(use snis, or an HNN / torch Hamiltonian)"
            )
        size = self.eta * (1 - step.alpha_bar) ** 0.5
        # c = ∂z/∂a per dimension (latent z, absolutely normalised state a): ∇_a E = c ∇_z E,
        # and a step Δa is Δz = c Δa in the latent. c = 1 for an absolute-latent model.
        c = 1.0 if problem.step_scale is None else problem.step_scale.to(x0)
        for _ in range(self.inner_steps):
            with torch.enable_grad():
                leaf = x0.detach().requires_grad_(True)
                (grad,) = torch.autograd.grad(self.energy(problem, leaf).sum(), leaf)
            grad = grad * c
            if self.normalize == "l2":
                norm = grad.flatten(1).norm(dim=1).clamp_min(1e-12)
                grad = grad / norm.reshape(-1, 1, 1)
            x0 = x0.detach() - size * c * grad
            if context.observed is not None:  # the known pairs are not the energy's to move
                x0 = context.observed.impose(x0, 1.0)
        return x0

    def step(self, step: DDIMStep, context: StepContext) -> StepResult:
        x0 = self.guide(step.x0, step, context) if self.active(step) else step.x0
        noise = context.draw_noise(tuple(step.x.shape), step.x) if step.sigma > 0 else None
        return StepResult(context.update(x0, step.eps, step.alpha_bar_prev, step.sigma, noise))
