"""Deprecated: the DDIM sampler moved to :mod:`hamcheck.sampling` (this alias goes in the next
release).

``hamcheck.generators.ddim.X`` still works for the names this module had (``DDIMSampler``,
``DDIMStep``, ``StepResult``, ``Observed``, ``Denoise``, ``ddim_timesteps``, ``ddim_sigma``,
``gaussian_smooth_rows``), with a ``DeprecationWarning``; import them from
:mod:`hamcheck.sampling.ddim` (or :mod:`hamcheck.sampling`) instead.
"""

from __future__ import annotations

import warnings
from typing import Any

from hamcheck.sampling import ddim as _ddim
from hamcheck.sampling import observed as _observed
from hamcheck.sampling import steps as _steps

_MOVED = {
    "DDIMSampler": _ddim,
    "ddim_sigma": _ddim,
    "ddim_timesteps": _ddim,
    "gaussian_smooth_rows": _ddim,
    "Observed": _observed,
    "DDIMStep": _steps,
    "Denoise": _steps,
    "StepResult": _steps,
}

__all__ = sorted(_MOVED)


def __getattr__(name: str) -> Any:
    module = _MOVED.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(
        f"hamcheck.generators.ddim.{name} is deprecated (it goes in the next release); "
        f"import it from {module.__name__}",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(module, name)
