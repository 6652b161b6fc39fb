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

from hamcheck.errors import InputError
from hamcheck.guidance.energy import check_form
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

    def energy(
        self,
        source: TorchEnergy | NumpyEnergy,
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
        # A source written before the lag and the form existed still works at their defaults.
        options = {"lag": lag} if lag != 1 else {}
        if form != "state":
            options["form"] = form
        return source.energy(q, p, tau.to(s.dtype), self.dt, **options)


class EnergyGuidance:
    """Base for strategies with an energy: resolves the spec once per arm.

    ``lag`` (default 1, the paper's eq. 11) predicts each row from the row ``lag`` steps
    earlier with one Euler step of lag·Δt; ``form`` (default ``"state"``, eq. 11) or
    ``"momentum"`` compares the position half in momentum units
    (:mod:`hamcheck.guidance.energy`).
    """

    name = "energy"

    def __init__(self, energy: Any = None, lag: int = 1, form: str = "state") -> None:
        if isinstance(lag, bool) or not isinstance(lag, int) or lag < 1:
            raise InputError(f"the energy lag must be an integer >= 1, got {lag!r}")
        try:
            check_form(form)
        except ValueError as err:
            raise InputError(str(err)) from None
        self.energy_spec = energy
        self.lag = lag
        self.form = form
        self._source: TorchEnergy | NumpyEnergy | None = None
        self._source_arm: Any = None

    def source(self, problem: GuidanceProblem) -> TorchEnergy | NumpyEnergy:
        if self._source is None or self._source_arm is not problem.arm:
            self._source = resolve_energy(self.energy_spec, problem.arm)
            self._source_arm = problem.arm
        return self._source

    def energy(self, problem: GuidanceProblem, x0: torch.Tensor) -> torch.Tensor:
        """E [r·B] of the clean estimates x0 under this strategy's source, lag and form."""
        return problem.energy(self.source(problem), x0, lag=self.lag, form=self.form)
