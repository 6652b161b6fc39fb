"""The units the energy's position half is compared in (:mod:`hamcheck.guidance.energy`).

Apart from the energy itself, which needs torch: the strategies' declarations name these
forms, and ``hamcheck eval --help`` reads the declarations without importing torch.
"""

from __future__ import annotations

#: ``"state"``: radians, eq. 11; ``"momentum"``: M(q)·Δq/(lag·Δt) against p.
RESIDUAL_FORMS = ("state", "momentum")


def check_form(form: str) -> str:
    """``form`` if it is one of RESIDUAL_FORMS, else a ValueError."""
    if form not in RESIDUAL_FORMS:
        raise ValueError(
            f"the energy form must be one of {', '.join(RESIDUAL_FORMS)}, got {form!r}"
        )
    return form
