"""The tensors of one diffusion sampling run, and its random draws in their fixed order.

Randomness is a function of ``request.seed`` only: one torch generator for the initial noise
and the DDIM / SNIS candidate noise, one for the DPF context subsets, one for SNIS choices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.sampling.observed import Observed
from hamcheck.types import SampleRequest

#: The generator's context hook: (trajectories, rows, observed rows, generator) -> per DDIM
#: step the context query indices [B, Nc], or None for a network that reads no context.
Contexts = Callable[[int, int, int, torch.Generator], list[torch.Tensor] | None]

# The context and selection generators are seeded with the request's seed plus these: each
# stream its own generator, so what one consumer draws never shifts another's draws.
CONTEXT_SEED_OFFSET = 1_000_003
SELECT_SEED_OFFSET = 2_000_006


@dataclass(frozen=True)
class RunInputs:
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


def run_inputs(
    model: DiffusionModel,
    request: SampleRequest,
    known: np.ndarray,
    rows: int,
    contexts: Contexts,
    device: torch.device,
) -> RunInputs:
    """The run of ``request`` on a network generating ``rows`` rows, the known rows ``known``
    [B, P, S] imposed: the initial latent, then the observed rows' noise, from the noise
    generator; the DPF's context subsets (``contexts``) from their own."""
    b, t, dev = request.n, request.length, device
    dtype = next(model.parameters()).dtype
    tau_phys = torch.as_tensor(request.tau, dtype=dtype, device=dev)
    if rows > t:  # fixed-length network: hold the last torque over the rows to be trimmed
        tau_phys = torch.cat([tau_phys, tau_phys[:, -1:].expand(-1, rows - t, -1)], dim=1)
    pos = model.positions(rows, request.dt, dev).expand(b, -1)
    s_known = torch.as_tensor(known, dtype=dtype, device=dev)  # [B, P, S] physical
    n_known, s_first = s_known.shape[1], s_known[:, 0]
    seed = request.seed
    noise_gen = torch.Generator().manual_seed(seed)
    context_gen = torch.Generator().manual_seed(seed + CONTEXT_SEED_OFFSET)
    select_gen = torch.Generator().manual_seed(seed + SELECT_SEED_OFFSET)
    state_dim = model.arch.state_dim
    x_init = torch.randn((b, rows, state_dim), generator=noise_gen).to(dev, dtype)
    observed = Observed(
        index=torch.arange(n_known, device=dev),
        values=model.encode(s_known, s_first, pos[0]),
        noise=torch.randn((b, n_known, state_dim), generator=noise_gen).to(dev, dtype),
    )
    context_indices = contexts(b, rows, n_known, context_gen)
    # What the network reads on the observed rows: row 0 as the condition token.
    clean_values = observed.values.clone()
    clean_values[:, 0] = model.condition(s_first)
    return RunInputs(
        b, t, tau_phys, model.torques.normalise(tau_phys), pos, s_first, n_known, x_init,
        observed, context_indices, clean_values, noise_gen, select_gen,
    )  # fmt: skip
