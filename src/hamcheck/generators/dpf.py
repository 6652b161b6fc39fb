"""``dpf``: the diffusion probabilistic field generator (paper §3.1, Algorithm 2).

Queries are the request's rows t_i = i·Δt (any length: the network sees absolute time
positions, not a fixed grid). At each DDIM step the context set is a fresh random subset of
N_c = max(1, ⌊r_c·N_q⌋) current noisy queries (r_c = ``context_ratio``, default 0.5) plus the
observed pairs (the initial state, and an optional prefix), which the sampler keeps imposed.
"""

from __future__ import annotations

from typing import Any

import torch

from hamcheck.errors import InputError
from hamcheck.generators.diffusion_generator import DiffusionGenerator


class DPF(DiffusionGenerator):
    name = "dpf"
    kind = "dpf"
    extra_options = frozenset({"context_ratio"})

    def __init__(self, model: Any, *args: Any, context_ratio: float = 0.5, **kwargs: Any) -> None:
        if not 0 < context_ratio <= 1:
            raise InputError(f"context_ratio must be in (0, 1], got {context_ratio}")
        super().__init__(model, *args, **kwargs)
        self.context_ratio = float(context_ratio)

    def _context(
        self, n: int, length: int, observed: int, gen: torch.Generator
    ) -> list[torch.Tensor]:
        count = max(1, int(self.context_ratio * length))
        known = torch.arange(observed).expand(n, -1)  # the observed pairs, always
        contexts = []
        for _ in self.sampler.timesteps:
            subset = torch.rand((n, length), generator=gen).argsort(dim=1)[:, :count]
            contexts.append(torch.cat([known, subset], dim=1))
        return contexts
