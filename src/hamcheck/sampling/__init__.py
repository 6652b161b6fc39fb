"""The sampling layer: the DDIM loop and what it shares with guidance, below both the
generators and the guidance strategies (arms → data → oracles/metrics → nn → **sampling** →
generators | guidance → train → ...). It imports only hamcheck's lower layers.

- :mod:`hamcheck.sampling.ddim`: ``ddim_timesteps``, ``ddim_sigma``, ``gaussian_smooth_rows``,
  :class:`DDIMSampler` (the loop and its clean / update / draw_noise pieces);
- :mod:`hamcheck.sampling.observed`: :class:`Observed`, the known pairs of a run;
- :mod:`hamcheck.sampling.steps`: :class:`DDIMStep`, :class:`StepResult`, :class:`StepContext`
  (what one ``sample`` call hands guidance at each step);
- :mod:`hamcheck.sampling.problem`: :class:`GuidanceProblem` (torques, Δt, un-normalisation);
- :mod:`hamcheck.sampling.guidance`: the :class:`Guidance` protocol, :class:`GuidanceOption`,
  :func:`declared_options`, :func:`resolve_guidance`.

The names are importable from here too; each submodule is imported on first use, so
``from hamcheck.sampling import Guidance`` does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DDIMSampler": "ddim",
    "ddim_sigma": "ddim",
    "ddim_timesteps": "ddim",
    "gaussian_smooth_rows": "ddim",
    "Observed": "observed",
    "DDIMStep": "steps",
    "Denoise": "steps",
    "StepContext": "steps",
    "StepResult": "steps",
    "Sweep": "guidance",
    "GuidanceProblem": "problem",
    "UNSET": "guidance",
    "Guidance": "guidance",
    "GuidanceOption": "guidance",
    "accepts_option": "guidance",
    "declared_options": "guidance",
    "declares_options": "guidance",
    "declared_sweep": "guidance",
    "resolve_guidance": "guidance",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
