"""The problem guidance solves in one sampling run: :class:`GuidanceProblem`.

The generator builds one per ``sample`` call and hands it to the sampler, which passes it to
guidance in the :class:`~hamcheck.sampling.steps.StepContext` (``context.problem``): the
request's physical torques and Δt and the map from the network's normalised states to
physical (q, p), so energies are always physical (eq. 11-12).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    import torch


class EnergySource(Protocol):
    """What :meth:`GuidanceProblem.energy` evaluates: E [B] of eq. 11-12 on physical q, p, tau
    [B, T, d] (``hamcheck.guidance.sources``' TorchEnergy and NumpyEnergy are two)."""

    def energy(
        self,
        q: torch.Tensor,
        p: torch.Tensor,
        tau: torch.Tensor,
        dt: float,
        lag: int = 1,
        form: str = "state",
    ) -> torch.Tensor: ...


@dataclass
class GuidanceProblem:
    """unnormalise: normalised [.., S] -> physical [.., S] = [q, p]; tau [B, N, d] physical."""

    unnormalise: Callable[[torch.Tensor], torch.Tensor]
    tau: torch.Tensor
    dt: float
    dof: int
    arm: Any = None
    rows: int | None = None  # only the first ``rows`` rows count (a fixed-length net's trim)
    # Per state dimension, ∂(latent)/∂(absolutely normalised state); None = 1. Gradient
    # guidance uses it so that its η means the same step for every latent representation.
    step_scale: torch.Tensor | None = None

    def energy(
        self,
        source: EnergySource,
        x0: torch.Tensor,
        lag: int = 1,
        form: str = "state",
    ) -> torch.Tensor:
        """E [r·B] of normalised clean estimates x0 [r·B, N, S] (r copies per trajectory);
        ``lag`` and ``form`` as in :mod:`hamcheck.guidance.energy`."""
        reps = x0.shape[0] // self.tau.shape[0]
        tau = self.tau.repeat_interleave(reps, 0) if reps > 1 else self.tau
        s = self.unnormalise(x0[:, : self.rows] if self.rows is not None else x0)
        tau = tau[:, : s.shape[1]]
        q, p = s[..., : self.dof], s[..., self.dof :]
        return source.energy(q, p, tau.to(s.dtype), self.dt, lag=lag, form=form)
