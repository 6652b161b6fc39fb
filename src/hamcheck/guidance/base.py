"""What the energy-based strategies share: :class:`EnergyGuidance` and its option declarations.

A strategy implements the :class:`hamcheck.sampling.guidance.Guidance` protocol,
``step(step, context) -> StepResult``. The generator builds a
:class:`~hamcheck.sampling.problem.GuidanceProblem` per run, which reaches guidance as
``context.problem``: the request's physical torques and Δt and the map from the network's
normalised states to physical (q, p), so energies are always physical (eq. 11-12).

The strategy modules import torch (and the energy sources) only where they compute, so their
classes and declarations import without it: ``hamcheck eval --help`` reads the declarations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hamcheck.errors import InputError
from hamcheck.guidance.forms import RESIDUAL_FORMS, check_form
from hamcheck.sampling.guidance import UNSET, GuidanceOption

if TYPE_CHECKING:
    import torch

    from hamcheck.guidance.sources import NumpyEnergy, TorchEnergy
    from hamcheck.sampling.problem import GuidanceProblem

#: ``energy``: filled in by the pipeline (``--energy pinocchio``, else the ``--hnn`` path).
ENERGY_OPTION = GuidanceOption(
    "energy",
    None,
    object,
    default=None,
    help="the energy E of eq. 11-12: 'pinocchio', an HNN checkpoint path, a torch H(q, p) or "
    "a numpy Hamiltonian (hamcheck eval passes --energy pinocchio, else --hnn)",
    pipeline=True,
)

#: ``form``: the units of the energy's position half (hamcheck.guidance.energy).
FORM_OPTION = GuidanceOption(
    "form",
    "--energy-form",
    str,
    default="state",
    help="units of the energy's position half: 'state' compares radians (eq. 11), 'momentum' "
    'compares M(q)·Δq/(lag·Δt) with p (docs/diffusion.md, "The energy\'s form")',
    choices=RESIDUAL_FORMS,
)


def lag_option(eval_default: Any = UNSET) -> GuidanceOption:
    """``lag`` (--lag; class default 1, the paper's eq. 11) with hamcheck eval's default; the
    strategy's declaration says why it is what it is."""
    return GuidanceOption(
        "lag",
        "--lag",
        int,
        default=1,
        eval_default=eval_default,
        help="energy lag in rows: each row against one Euler step of lag·Δt from the row lag "
        "rows earlier (1 is eq. 11; hamcheck.guidance.energy)",
    )


class EnergyGuidance:
    """Base for strategies with an energy: resolves the spec once per arm.

    Subclasses declare their options (``options``, :mod:`hamcheck.sampling.guidance`).

    ``lag`` (default 1, the paper's eq. 11) predicts each row from the row ``lag`` steps
    earlier with one Euler step of lag·Δt; ``form`` (default ``"state"``, eq. 11) or
    ``"momentum"`` compares the position half in momentum units
    (:mod:`hamcheck.guidance.energy`).
    """

    name = "energy"
    options: tuple[GuidanceOption, ...] = (ENERGY_OPTION, lag_option(), FORM_OPTION)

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
        from hamcheck.guidance.sources import resolve_energy

        if self._source is None or self._source_arm is not problem.arm:
            self._source = resolve_energy(self.energy_spec, problem.arm)
            self._source_arm = problem.arm
        return self._source

    def energy(self, problem: GuidanceProblem, x0: torch.Tensor) -> torch.Tensor:
        """E [r·B] of the clean estimates x0 under this strategy's source, lag and form."""
        return problem.energy(self.source(problem), x0, lag=self.lag, form=self.form)
