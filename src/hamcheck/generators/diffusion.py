"""What the two diffusion generators (``dpf``, ``transformer``) share: loading a checkpoint,
turning a :class:`SampleRequest` into a DDIM run, and back into :class:`Trajectories`.

Randomness is a function of ``request.seed`` only: one torch generator for the initial noise
and the DDIM / SNIS candidate noise, one for the DPF context subsets, one for SNIS choices.

The network is called through :meth:`DiffusionGenerator._fast_denoise` (``fast = True``, the
default): under ``torch.inference_mode``, with what does not change between DDIM steps
computed once per run (time encodings, the torque embedding, the initial conditioning, the
step encodings as a table; :class:`hamcheck.nn.diffusion.SamplingCache`), the DPF's context
tokens gathered from the query tokens, and the batch split into chunks of about
``chunk_tokens`` query tokens (the per-trajectory cost of these small networks rises once a
batch's activations outgrow the CPU's caches: docs/benchmarks.md). It returns the same ε̂,
bit for bit, as ``fast = False``, which recomputes everything at every step as the network is
called in training (tests/test_sampler_fast.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hamcheck.errors import InputError
from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.sampling.ddim import DDIMSampler
from hamcheck.sampling.guidance import resolve_guidance
from hamcheck.sampling.observed import Observed
from hamcheck.sampling.problem import GuidanceProblem
from hamcheck.sampling.steps import Denoise
from hamcheck.types import SampleRequest, Trajectories, check_answer

__all__ = [
    "CHUNK_TOKENS",
    "SAMPLER_OPTIONS",
    "DiffusionGenerator",
    "chunk_bounds",
    "load_diffusion_checkpoint",
]

SAMPLER_OPTIONS = {"steps", "eta", "clip", "smooth"}

#: Query tokens per network call when sampling (a batch above it runs in chunks). On the
#: 2-core machine the DPF's cost per trajectory was lowest at 1600-2400 query tokens per call.
CHUNK_TOKENS = 2048


def chunk_bounds(rows: int, tokens_per_row: int, budget: int) -> list[tuple[int, int]]:
    """[(start, stop)] splitting ``rows`` trajectories into the fewest chunks of at most
    ``budget`` tokens (at least one row each), of sizes differing by at most one: no small
    last chunk, so every matmul of a chunk still has many rows. ``budget`` <= 0: one chunk."""
    if budget <= 0 or rows * tokens_per_row <= budget:
        return [(0, rows)]
    per_chunk = max(1, budget // max(1, tokens_per_row))
    count = -(-rows // per_chunk)
    size, extra = divmod(rows, count)
    bounds, start = [], 0
    for i in range(count):
        stop = start + size + (1 if i < extra else 0)
        bounds.append((start, stop))
        start = stop
    return bounds


def load_diffusion_checkpoint(
    path: str | Path, kind: str, arm: Any, weights: str = "ema"
) -> tuple[DiffusionModel, Any]:
    """(model in eval mode, checkpoint); ``weights`` = "ema" (default) or "raw"."""
    from hamcheck.nn.checkpoint import load_checkpoint

    ckpt = load_checkpoint(path, kind=kind, arm=arm)
    if weights not in ("ema", "raw"):
        raise InputError(f"weights must be 'ema' or 'raw', got {weights!r}")
    try:
        model = DiffusionModel.from_config(ckpt.config["model"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path} has an incomplete {kind} config: {exc}") from None
    prefix = "ema." if weights == "ema" else "model."
    state = {k[len(prefix) :]: v for k, v in ckpt.tensors.items() if k.startswith(prefix)}
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise InputError(f"{path} does not match its own architecture: {first}") from None
    return model.eval(), ckpt


# Long as a class, short per method: loading, the request checks and the pieces of a run
# (inputs, both denoisers, the guidance problem) share the model and the sampler.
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
        """``fast``/``chunk_tokens``: how the network is called (module docstring); the
        samples do not depend on them."""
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

    def _known_rows(self, request: SampleRequest, prefix: Any) -> np.ndarray:
        """[B, P, 2d] float64 physical states of the known rows (P = 1: the initial state)."""
        first = np.concatenate([request.q0, request.p0], -1)[:, None]
        if prefix is None:
            return first
        q, p = (np.asarray(a, dtype=np.float64) for a in prefix)
        want = (request.n, q.shape[1] if q.ndim == 3 else -1, request.q0.shape[1])
        if q.ndim != 3 or q.shape != want or p.shape != q.shape:
            raise InputError(
                f"prefix q, p must both be [N, P, d] = {want}, got {q.shape}, {p.shape}"
            )
        if not 1 <= q.shape[1] <= request.length:
            raise InputError(f"prefix length must be in 1..{request.length}, got {q.shape[1]}")
        if not (np.isfinite(q).all() and np.isfinite(p).all()):
            raise InputError("prefix has non-finite values")
        if not (np.array_equal(q[:, 0], request.q0) and np.array_equal(p[:, 0], request.p0)):
            raise InputError("prefix row 0 must be the request's (q0, p0)")
        return np.concatenate([q, p], -1)

    def _check(self, request: SampleRequest) -> None:
        dof = self.model.dof
        if request.q0.shape[1] != dof:
            raise InputError(
                f"{self.name} model is for {dof} dof, the request has {request.q0.shape[1]}"
            )
        if request.tau.shape[2] != self.model.arch.tau_dim:
            raise InputError(
                f"{self.name} model takes {self.model.arch.tau_dim} torques, "
                f"the request has {request.tau.shape[2]}"
            )

    def _fast_denoise(
        self,
        b: int,
        pos: torch.Tensor,
        tau_n: torch.Tensor,
        clean_values: torch.Tensor,
        clean: bool,
        contexts: list[torch.Tensor] | None,
    ) -> Any:
        """The ``denoise(x, k, step)`` of one run: the reference denoiser's ε̂, with the run's
        constants made once per number of copies r of each trajectory (1, or SNIS's M)."""
        model, dev, budget = self.model, self.device, self.chunk_tokens
        n_known = clean_values.shape[1]
        runs: dict[int, dict[str, Any]] = {}

        def run_for(reps: int) -> dict[str, Any]:
            if reps not in runs:
                rep = (lambda a: a.repeat_interleave(reps, 0)) if reps > 1 else (lambda a: a)
                pos_r, tau_r, clean_r = rep(pos), rep(tau_n), rep(clean_values)
                runs[reps] = {
                    "pos": pos_r,
                    "tau": tau_r,
                    "clean": clean_r,
                    "cache": model.prepare(pos_r, tau_r, clean_r[:, :1] if clean else None),
                    "contexts": None if contexts is None else [rep(c).to(dev) for c in contexts],
                    "chunks": chunk_bounds(b * reps, pos.shape[1], budget),
                }
            return runs[reps]

        def denoise(x: torch.Tensor, k: int, step: int) -> torch.Tensor:
            with torch.inference_mode():
                run = run_for(x.shape[0] // b)
                steps = torch.full(x.shape[:2], k, dtype=torch.long, device=dev)
                if clean:  # the network reads the observed rows clean, as step-0 tokens
                    x = torch.cat([run["clean"], x[:, n_known:]], dim=1)
                    steps[:, :n_known] = 0
                index = None if run["contexts"] is None else run["contexts"][step]
                pos_r, tau_r, cache = run["pos"], run["tau"], run["cache"]
                outs = []
                for lo, hi in run["chunks"]:
                    ctx = None if index is None else index[lo:hi]
                    rows = (x[lo:hi], steps[lo:hi], pos_r[lo:hi], tau_r[lo:hi], ctx)
                    outs.append(model(*rows, cache=cache.rows(lo, hi)))
                out = outs[0] if len(outs) == 1 else torch.cat(outs)
                return model.eps(x, out, steps)

        return denoise

    def _inputs(self, request: SampleRequest, known: np.ndarray) -> _RunInputs:
        """The tensors of one run, and its random draws in their fixed order (the initial
        latent, then the observed rows' noise, from the noise generator; the DPF's context
        subsets from their own)."""
        model, dev = self.model, self.device
        b, t = request.n, request.length
        n = self._length(t)
        dtype = next(model.parameters()).dtype
        tau_phys = torch.as_tensor(request.tau, dtype=dtype, device=dev)
        if n > t:  # fixed-length network: hold the last torque over the rows to be trimmed
            tau_phys = torch.cat([tau_phys, tau_phys[:, -1:].expand(-1, n - t, -1)], dim=1)
        pos = model.positions(n, request.dt, dev).expand(b, -1)
        s_known = torch.as_tensor(known, dtype=dtype, device=dev)  # [B, P, S] physical
        n_known, s_first = s_known.shape[1], s_known[:, 0]
        seed = request.seed
        noise_gen = torch.Generator().manual_seed(seed)
        context_gen = torch.Generator().manual_seed(seed + 1_000_003)
        select_gen = torch.Generator().manual_seed(seed + 2_000_006)
        x_init = torch.randn((b, n, model.arch.state_dim), generator=noise_gen).to(dev, dtype)
        observed = Observed(
            index=torch.arange(n_known, device=dev),
            values=model.encode(s_known, s_first, pos[0]),
            noise=torch.randn((b, n_known, model.arch.state_dim), generator=noise_gen).to(
                dev, dtype
            ),
        )
        contexts = self._context(b, n, n_known, context_gen)
        # What the network reads on the observed rows: row 0 as the condition token.
        clean_values = observed.values.clone()
        clean_values[:, 0] = model.condition(s_first)
        return _RunInputs(
            b, t, tau_phys, model.torques.normalise(tau_phys), pos, s_first, n_known, x_init,
            observed, contexts, clean_values, noise_gen, select_gen,
        )  # fmt: skip

    def _reference_denoise(self, run: _RunInputs) -> Denoise:
        """ε̂ recomputed at every step, as the network is called in training."""
        model, dev, n_known = self.model, self.device, run.n_known
        clean = model.clean_observed

        def denoise(x: torch.Tensor, k: int, step: int) -> torch.Tensor:
            reps = x.shape[0] // run.b
            rep = (lambda a: a.repeat_interleave(reps, 0)) if reps > 1 else (lambda a: a)
            steps = torch.full(x.shape[:2], k, dtype=torch.long, device=dev)
            if clean:  # the network reads the observed rows clean, as step-0 tokens
                x = x.clone()
                x[:, :n_known] = rep(run.clean_values)
                steps[:, :n_known] = 0
            context = None
            if run.contexts is not None:
                idx = rep(run.contexts[step]).to(dev)
                ctx_states = torch.gather(x, 1, idx.unsqueeze(-1).expand(-1, -1, x.shape[-1]))
                context = (ctx_states, torch.gather(rep(run.pos), 1, idx),
                           torch.gather(steps, 1, idx))  # fmt: skip
            with torch.no_grad():
                return model.eps(x, model(x, steps, rep(run.pos), rep(run.tau_n), context), steps)

        return denoise

    def _problem(self, request: SampleRequest, run: _RunInputs) -> GuidanceProblem:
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
        self._check(request)
        known = self._known_rows(request, prefix)
        strategy = resolve_guidance(guidance)
        run = self._inputs(request, known)
        # A network without the sampling cache (one swapped in by a caller) takes the
        # reference path: the same ε̂, recomputed at every step.
        if self.fast and callable(getattr(self.model.net, "prepare", None)):
            denoise = self._fast_denoise(
                run.b, run.pos, run.tau_n, run.clean_values, self.model.clean_observed, run.contexts
            )
        else:
            denoise = self._reference_denoise(run)
        x = self.sampler.sample(
            denoise, run.x_init, strategy, run.noise_gen, run.observed,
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


@dataclass(frozen=True)
class _RunInputs:
    """The tensors one ``sample`` call builds before the DDIM loop."""

    b: int  # trajectories
    t: int  # requested rows (the network may generate more: a fixed-length trim)
    tau_phys: torch.Tensor  # [B, N, d] physical torques
    tau_n: torch.Tensor  # normalised
    pos: torch.Tensor  # [B, N] time positions
    s_first: torch.Tensor  # [B, S] the initial physical state
    n_known: int  # observed rows (1: the initial state; more with a prefix)
    x_init: torch.Tensor  # [B, N, S] the initial latent
    observed: Observed
    contexts: list[torch.Tensor] | None  # per DDIM step, the DPF's context indices
    clean_values: torch.Tensor  # what the network reads on the observed rows
    noise_gen: torch.Generator
    select_gen: torch.Generator
