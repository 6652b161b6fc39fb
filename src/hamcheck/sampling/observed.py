"""The observed pairs of one sampling run: the initial state, an optional prefix.

They are imposed on every latent at its noise level and on every clean estimate, and set
exactly on the result, so each sample starts at (q0, p0) to the last bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch


@dataclass
class Observed:
    """Known pairs: query positions ``index`` [n_obs] with normalised clean states ``values``
    [B, n_obs, S]; ``noise`` [B, n_obs, S] is the fixed ε that brings them to any level k."""

    index: torch.Tensor
    values: torch.Tensor
    noise: torch.Tensor
    # values and noise repeated r times (SNIS candidates), made once per r; treat the three
    # fields as read-only once imposing started.
    _repeated: dict[int, tuple[torch.Tensor, torch.Tensor]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _prefix: bool | None = field(default=None, init=False, repr=False, compare=False)

    def repeated(self, reps: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(values, noise) for r·B rows: each trajectory's r times in a row."""
        if reps == 1:
            return self.values, self.noise
        if reps not in self._repeated:
            self._repeated[reps] = (
                self.values.repeat_interleave(reps, 0),
                self.noise.repeat_interleave(reps, 0),
            )
        return self._repeated[reps]

    def impose(self, x: torch.Tensor, alpha_bar: float) -> torch.Tensor:
        """x [r·B, N, S] with the observed rows at noise level ᾱ = ``alpha_bar`` (1 = clean)."""
        values, noise = self.repeated(x.shape[0] // self.values.shape[0])
        known = (alpha_bar**0.5) * values + ((1 - alpha_bar) ** 0.5) * noise
        if self._prefix is None:  # rows 0..n-1, as the generators observe them
            first = torch.arange(self.index.numel(), device=self.index.device)
            self._prefix = torch.equal(self.index.reshape(-1).to(first.dtype), first)
        if self._prefix and known.dtype == x.dtype:
            return torch.cat([known, x[:, known.shape[1] :]], dim=1)  # the same values, one op
        x = x.clone()
        x[:, self.index] = known
        return x
