"""The ``denoise(x, k, step) -> ε̂`` callables a diffusion run hands the DDIM loop.

:func:`fast_denoiser` (the generators' default) calls the network under
``torch.inference_mode``, with what does not change between DDIM steps computed once per run
(time encodings, the torque embedding, the initial conditioning, the step encodings as a
table; :class:`hamcheck.nn.diffusion_core.SamplingCache`), the DPF's context tokens gathered from
the query tokens, and the batch split into chunks of about ``chunk_tokens`` query tokens (the
per-trajectory cost of these small networks rises once a batch's activations outgrow the
CPU's caches: docs/benchmarks.md). It returns the same ε̂, bit for bit, as
:func:`reference_denoiser`, which recomputes everything at every step as the network is
called in training (tests/test_sampler_fast.py).
"""

from __future__ import annotations

from typing import Any

import torch

from hamcheck.generators.diffusion_inputs import RunInputs
from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.sampling.steps import Denoise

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


def fast_denoiser(
    model: DiffusionModel, run: RunInputs, device: torch.device, chunk_tokens: int
) -> Denoise:
    """The ``denoise(x, k, step)`` of one run: the reference denoiser's ε̂, with the run's
    constants made once per number of copies r of each trajectory (1, or SNIS's M)."""
    b, pos, tau_n, contexts = run.b, run.pos, run.tau_n, run.contexts
    clean, n_known = model.clean_observed, run.clean_values.shape[1]
    runs: dict[int, dict[str, Any]] = {}

    def run_for(reps: int) -> dict[str, Any]:
        if reps not in runs:
            rep = (lambda a: a.repeat_interleave(reps, 0)) if reps > 1 else (lambda a: a)
            pos_r, tau_r, clean_r = rep(pos), rep(tau_n), rep(run.clean_values)
            runs[reps] = {
                "pos": pos_r,
                "tau": tau_r,
                "clean": clean_r,
                "cache": model.prepare(pos_r, tau_r, clean_r[:, :1] if clean else None),
                "contexts": None if contexts is None else [rep(c).to(device) for c in contexts],
                "chunks": chunk_bounds(b * reps, pos.shape[1], chunk_tokens),
            }
        return runs[reps]

    def denoise(x: torch.Tensor, k: int, step: int) -> torch.Tensor:
        with torch.inference_mode():
            consts = run_for(x.shape[0] // b)
            steps = torch.full(x.shape[:2], k, dtype=torch.long, device=device)
            if clean:  # the network reads the observed rows clean, as step-0 tokens
                x = torch.cat([consts["clean"], x[:, n_known:]], dim=1)
                steps[:, :n_known] = 0
            index = None if consts["contexts"] is None else consts["contexts"][step]
            pos_r, tau_r, cache = consts["pos"], consts["tau"], consts["cache"]
            outs = []
            for lo, hi in consts["chunks"]:
                ctx = None if index is None else index[lo:hi]
                rows = (x[lo:hi], steps[lo:hi], pos_r[lo:hi], tau_r[lo:hi], ctx)
                outs.append(model(*rows, cache=cache.rows(lo, hi)))
            out = outs[0] if len(outs) == 1 else torch.cat(outs)
            return model.eps(x, out, steps)

    return denoise


def reference_denoiser(model: DiffusionModel, run: RunInputs, device: torch.device) -> Denoise:
    """ε̂ recomputed at every step, as the network is called in training."""
    n_known, clean = run.n_known, model.clean_observed

    def denoise(x: torch.Tensor, k: int, step: int) -> torch.Tensor:
        reps = x.shape[0] // run.b
        rep = (lambda a: a.repeat_interleave(reps, 0)) if reps > 1 else (lambda a: a)
        steps = torch.full(x.shape[:2], k, dtype=torch.long, device=device)
        if clean:  # the network reads the observed rows clean, as step-0 tokens
            x = x.clone()
            x[:, :n_known] = rep(run.clean_values)
            steps[:, :n_known] = 0
        context = None
        if run.contexts is not None:
            idx = rep(run.contexts[step]).to(device)
            ctx_states = torch.gather(x, 1, idx.unsqueeze(-1).expand(-1, -1, x.shape[-1]))
            context = (ctx_states, torch.gather(rep(run.pos), 1, idx),
                       torch.gather(steps, 1, idx))  # fmt: skip
        with torch.no_grad():
            return model.eps(x, model(x, steps, rep(run.pos), rep(run.tau_n), context), steps)

    return denoise
