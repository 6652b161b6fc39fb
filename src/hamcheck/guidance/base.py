"""What every guidance strategy shares: the problem it is solving and its energy source.

A strategy implements ``step(step, sampler) -> StepResult`` (see
:mod:`hamcheck.generators.ddim`). The generator attaches a :class:`GuidanceProblem` to the
sampler (``sampler.problem``): the request's physical torques and Δt and the map from the
network's normalised states to physical (q, p), so energies are always physical (eq. 11-12).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from hamcheck.guidance.sources import NumpyEnergy, TorchEnergy, resolve_energy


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

    def energy(self, source: TorchEnergy | NumpyEnergy, x0: torch.Tensor) -> torch.Tensor:
        """E [r·B] of normalised clean estimates x0 [r·B, N, S] (r copies per trajectory)."""
        reps = x0.shape[0] // self.tau.shape[0]
        tau = self.tau.repeat_interleave(reps, 0) if reps > 1 else self.tau
        s = self.unnormalise(x0[:, : self.rows] if self.rows is not None else x0)
        tau = tau[:, : s.shape[1]]
        q, p = s[..., : self.dof], s[..., self.dof :]
        return source.energy(q, p, tau.to(s.dtype), self.dt)


class EnergyGuidance:
    """Base for strategies with an energy: resolves the spec once per arm."""

    name = "energy"

    def __init__(self, energy: Any = None) -> None:
        self.energy_spec = energy
        self._source: TorchEnergy | NumpyEnergy | None = None
        self._source_arm: Any = None

    def source(self, problem: GuidanceProblem) -> TorchEnergy | NumpyEnergy:
        if self._source is None or self._source_arm is not problem.arm:
            self._source = resolve_energy(self.energy_spec, problem.arm)
            self._source_arm = problem.arm
        return self._source
