"""Where a guidance energy comes from: an HNN, any torch Hamiltonian, or a numpy oracle.

Every source answers ``energy(q, p, tau, dt, lag=1, form="state") -> E [B]`` (eq. 11-12,
physical units; ``lag`` and ``form`` as in :mod:`hamcheck.guidance.energy`) on torch tensors
[B, T, d].
:class:`TorchEnergy` is differentiable (gradient guidance, SNIS); :class:`NumpyEnergy` wraps
an object with numpy ``energy/grad`` (the Pinocchio oracle) and is not, which SNIS does not
need. :func:`resolve_energy` turns a user's spec into a source.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hamcheck.errors import InputError
from hamcheck.nn.hamiltonian_choice import HamiltonianChoice, is_hamiltonian, resolve_hamiltonian


class TorchEnergy:
    """E from a differentiable torch Hamiltonian (SeparableHNN or H(q, p) callable)."""

    differentiable = True

    def __init__(self, hamiltonian: Any, label: str = "torch") -> None:
        self.hamiltonian = hamiltonian
        self.label = label

    def energy(
        self,
        q: torch.Tensor,
        p: torch.Tensor,
        tau: torch.Tensor,
        dt: float,
        lag: int = 1,
        form: str = "state",
    ) -> torch.Tensor:
        from hamcheck.guidance.energy import hamiltonian_prediction_energy

        return hamiltonian_prediction_energy(q, p, tau, dt, self.hamiltonian, lag=lag, form=form)


class NumpyEnergy:
    """E of eq. 11-12 from a numpy Hamiltonian's ``grad(q, p) -> (∂H/∂q, ∂H/∂p)``, float64.

    Not differentiable: its result is detached (gradient guidance refuses such a source).
    The ``momentum`` form needs the object's ``mass_matrix(q) -> [..., d, d]`` as well.
    """

    differentiable = False

    def __init__(self, hamiltonian: Any, label: str = "numpy") -> None:
        if not callable(getattr(hamiltonian, "grad", None)):
            raise InputError(f"{type(hamiltonian).__name__} has no grad(q, p): not a Hamiltonian")
        self.hamiltonian = hamiltonian
        self.label = label

    def energy(
        self,
        q: torch.Tensor,
        p: torch.Tensor,
        tau: torch.Tensor,
        dt: float,
        lag: int = 1,
        form: str = "state",
    ) -> torch.Tensor:
        from hamcheck.guidance.energy import effective_lag
        from hamcheck.guidance.forms import check_form

        check_form(form)
        if form == "momentum" and not callable(getattr(self.hamiltonian, "mass_matrix", None)):
            raise InputError(
                f"the momentum energy form needs {self.label}'s mass_matrix(q), which it lacks"
            )
        k = effective_lag(lag, q.shape[1])
        qn, pn, taun = (x.detach().cpu().double().numpy() for x in (q, p, tau))
        dh_dq, dh_dp = self.hamiltonian.grad(qn[:, :-k], pn[:, :-k])
        q_pred = qn[:, :-k] + k * dt * np.asarray(dh_dp)
        p_pred = pn[:, :-k] + k * dt * (taun[:, :-k] - np.asarray(dh_dq))
        r_q = qn[:, k:] - q_pred
        if form == "momentum":
            mass = np.asarray(self.hamiltonian.mass_matrix(qn[:, :-k]))
            r_q = np.einsum("btij,btj->bti", mass, r_q) / (k * dt)
        e = (r_q**2).sum((1, 2)) + ((pn[:, k:] - p_pred) ** 2).sum((1, 2))
        return torch.from_numpy(e).to(device=q.device, dtype=q.dtype)


def resolve_energy(spec: Any, arm: Any = None) -> TorchEnergy | NumpyEnergy:
    """A source from ``spec``: an existing source, ``"pinocchio"`` (needs ``arm``), a path to
    an HNN checkpoint, a Hamiltonian resolved already (a
    :class:`~hamcheck.nn.hamiltonian_choice.HamiltonianChoice`: ``hamcheck eval`` hands over
    the HNN it loaded), a torch module / callable H(q, p), or a numpy Hamiltonian object.

    ``"pinocchio"`` and paths go through the project's one Hamiltonian resolver,
    :func:`hamcheck.nn.hamiltonian_choice.resolve_hamiltonian`: an HNN checkpoint gives its torch
    model (differentiable), the oracle its numpy Hamiltonian."""
    if isinstance(spec, TorchEnergy | NumpyEnergy):
        return spec
    if spec is None:
        raise InputError(
            "this guidance needs an energy: pass energy='pinocchio', an HNN checkpoint path, "
            "or a Hamiltonian object"
        )
    if isinstance(spec, str | os.PathLike):
        return _from_choice(resolve_hamiltonian(str(spec), arm))
    if isinstance(spec, HamiltonianChoice):
        return _from_choice(spec)
    if isinstance(spec, torch.nn.Module) or callable(getattr(spec, "torch_energy", None)):
        return TorchEnergy(spec)
    if is_hamiltonian(spec):
        return NumpyEnergy(spec)
    if callable(spec):
        return TorchEnergy(spec)
    raise InputError(f"cannot use {type(spec).__name__} as a guidance energy")


def _from_choice(choice: HamiltonianChoice) -> TorchEnergy | NumpyEnergy:
    """An HNN's torch model (differentiable), else the numpy Hamiltonian."""
    if choice.model is not None:
        return TorchEnergy(choice.model, label=f"hnn:{Path(choice.name).name}")
    return NumpyEnergy(choice.hamiltonian, label="pinocchio" if choice.is_oracle else choice.name)
