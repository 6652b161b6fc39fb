"""What the two diffusion generators (``dpf``, ``transformer``) share: a :class:`SampleRequest`
turned into a DDIM run and back into :class:`Trajectories`.

The model comes from its checkpoint (:func:`load_diffusion_checkpoint`: EMA or raw weights).
The pieces of a run live beside this module: the request's checks
(:mod:`~hamcheck.generators.diffusion_request`), the run's tensors and random draws
(:mod:`~hamcheck.generators.diffusion_inputs`: a function of ``request.seed`` only) and the
network's calls (:mod:`~hamcheck.generators.diffusion_denoise`: ``fast = True``, the default,
computes what does not change between DDIM steps once per run and gives the same ε̂, bit for
bit, as ``fast = False``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from hamcheck.errors import InputError
from hamcheck.generators.diffusion_denoise import CHUNK_TOKENS, fast_denoiser, reference_denoiser
from hamcheck.generators.diffusion_inputs import RunInputs, run_inputs
from hamcheck.generators.diffusion_request import check_request, known_rows
from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.sampling.ddim import DDIMSampler
from hamcheck.sampling.guidance import resolve_guidance
from hamcheck.sampling.problem import GuidanceProblem
from hamcheck.sampling.steps import Denoise
from hamcheck.types import SampleRequest, Trajectories, check_answer

__all__ = ["SAMPLER_OPTIONS", "DiffusionGenerator"]

SAMPLER_OPTIONS = {"steps", "eta", "clip", "smooth"}


def load_diffusion_checkpoint(
    path: str | Path | Any, kind: str, arm: Any, weights: str = "ema"
) -> tuple[DiffusionModel, Any]:
    """(model in eval mode, checkpoint); ``weights`` = "ema" (default) or "raw". ``path`` may
    be a :class:`~hamcheck.nn.checkpoint.Checkpoint` read already."""
    from hamcheck.nn.checkpoint import load_checkpoint

    ckpt = load_checkpoint(path, kind=kind, arm=arm)
    if weights not in ("ema", "raw"):
        raise InputError(f"weights must be 'ema' or 'raw', got {weights!r}")
    try:
        model = DiffusionModel.from_config(ckpt.config["model"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{ckpt.path} has an incomplete {kind} config: {exc}") from None
    # The training checkpoint keeps both weight sets, each under its own prefix.
    prefix = "ema." if weights == "ema" else "model."
    state = {k[len(prefix) :]: v for k, v in ckpt.tensors.items() if k.startswith(prefix)}
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise InputError(f"{ckpt.path} does not match its own architecture: {first}") from None
    return model.eval(), ckpt


class DiffusionGenerator:
    """Shared sampling; subclasses say how long the network's output is (``_length``) and
    which context pairs it reads at each step (``_context``)."""

    name = "diffusion"
    kind = "diffusion"
    extra_options: frozenset[str] = frozenset()
    # The generator protocol's optional attributes (hamcheck.generators.base). Not causal:
    # every row of a sample depends on the whole request (the noise is drawn for all rows,
    # the network attends across them, the DPF's context subsets depend on the length).
    # max_length None: any length; the fixed-length Transformer overrides it. Guidance acts
    # inside the DDIM loop.
    takes_guidance = True
    causal = False
    max_length: int | None = None

    def __init__(
        self,
        model: DiffusionModel,
        arm: Any = None,
        steps: int = 20,
        eta: float = 0.0,
        clip: float | str | None = "data",
        device: str = "cpu",
        checkpoint: Any = None,
        smooth: float = 0.0,
        fast: bool = True,
        chunk_tokens: int = CHUNK_TOKENS,
    ) -> None:
        """``fast``/``chunk_tokens``: how the network is called
        (:mod:`~hamcheck.generators.diffusion_denoise`); the samples do not depend on them."""
        self.fast = bool(fast)
        self.chunk_tokens = int(chunk_tokens)
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.arm = arm
        if clip == "data":  # the per-dimension range of the training latents
            clip = (self.model.latent.low.clone(), self.model.latent.high.clone())
        elif isinstance(clip, str):
            raise InputError(f"clip must be a number, 'data' or None, got {clip!r}")
        self.sampler = DDIMSampler(
            self.model.schedule, steps=steps, eta=eta, clip=clip, smooth=float(smooth)
        )
        self.checkpoint = checkpoint

    @classmethod
    def load(cls, arm: Any, checkpoint: Any = None, **options: Any) -> DiffusionGenerator:
        if checkpoint is None:
            raise InputError(
                f"generator {cls.name!r} needs a checkpoint (hamcheck train {cls.kind})"
            )
        unknown = set(options) - SAMPLER_OPTIONS - cls.extra_options - {"device", "weights"}
        if unknown:
            known = ", ".join(sorted(SAMPLER_OPTIONS | cls.extra_options | {"device", "weights"}))
            raise InputError(
                f"unknown {cls.name} options: {', '.join(sorted(unknown))} (known: {known})"
            )
        if isinstance(arm, str):
            from hamcheck.arms import load as load_arm

            arm = load_arm(arm)
        weights = options.pop("weights", "ema")
        model, ckpt = load_diffusion_checkpoint(checkpoint, cls.kind, arm, weights)
        return cls(model, arm=arm, checkpoint=ckpt, **options)

    # -- hooks for subclasses ------------------------------------------------------------

    def _length(self, request_length: int) -> int:
        """Rows the network generates for a request of ``request_length`` rows."""
        return request_length

    def _context(
        self, n: int, length: int, observed: int, gen: torch.Generator
    ) -> list[torch.Tensor] | None:
        """Per DDIM step, context query indices [B, Nc] (None: the network takes none);
        rows 0..observed-1 are the known pairs."""
        return None

    # -- sampling --------------------------------------------------------------------------

    def _denoiser(self, run: RunInputs) -> Denoise:
        # A network without the sampling cache (one swapped in by a caller) takes the
        # reference path: the same ε̂, recomputed at every step.
        if self.fast and callable(getattr(self.model.net, "prepare", None)):
            return fast_denoiser(self.model, run, self.device, self.chunk_tokens)
        return reference_denoiser(self.model, run, self.device)

    def _problem(self, request: SampleRequest, run: RunInputs) -> GuidanceProblem:
        """What guidance judges: physical states of the requested rows under their torques."""
        model, pos0, s_first = self.model, run.pos[0], run.s_first
        return GuidanceProblem(
            unnormalise=lambda z: model.decode(z, s_first, pos0),
            tau=run.tau_phys,
            rows=run.t,  # the energy judges the requested rows only, not a fixed-length trim
            dt=request.dt,
            dof=model.dof,
            arm=self.arm if self.arm is not None else request.arm,
            step_scale=model.step_scale(pos0),
        )

    def sample(
        self, request: SampleRequest, guidance: Any = None, prefix: Any = None
    ) -> Trajectories:
        """``request.n`` trajectories of ``request.length`` rows starting at (q0, p0).

        ``prefix`` = (q, p) arrays [N, P, d] optionally fixes the first P rows (an observed
        prefix; its row 0 must be (q0, p0)): imposed like the initial state, and in the
        DPF's context set at every step.
        """
        check_request(self.model, self.name, request)
        known = known_rows(request, prefix)
        strategy = resolve_guidance(guidance)
        rows = self._length(request.length)
        run = run_inputs(self.model, request, known, rows, self._context, self.device)
        x = self.sampler.sample(
            self._denoiser(run), run.x_init, strategy, run.noise_gen, run.observed,
            self._problem(request, run), select_generator=run.select_gen,
        )  # fmt: skip
        model, d, t = self.model, self.model.dof, run.t
        states = model.decode(x[:, :t], run.s_first, run.pos[0]).double().cpu().numpy()
        q, p = states[..., :d].copy(), states[..., d:].copy()
        # The known rows exactly, not through a float32 round trip.
        q[:, : run.n_known], p[:, : run.n_known] = known[..., :d], known[..., d:]
        meta = {
            "generator": self.name,
            "guidance": getattr(strategy, "name", type(strategy).__name__),
            "seed": request.seed,
            "sampler": self.sampler.settings(),
        }
        traj = Trajectories(q=q, p=p, tau=np.asarray(request.tau), dt=request.dt, meta=meta)
        return check_answer(request, traj, generator=self.name)
