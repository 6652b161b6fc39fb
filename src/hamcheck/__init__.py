"""hamcheck: generate rigid-arm trajectories and measure how physically consistent they are.

Importing ``hamcheck`` stays cheap: names are re-exported lazily (PEP 562), so
``import hamcheck`` pulls in neither torch, jax, mujoco nor pinocchio.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("hamcheck")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

_LAZY = {
    "Trajectories": "hamcheck.types",
    "SampleRequest": "hamcheck.types",
    "InputError": "hamcheck.errors",
}
_SUBMODULES = {
    "arms", "data", "oracles", "metrics", "registry", "types", "errors", "scoring", "evaluate",
    "report", "testing", "nn", "train", "generators", "guidance", "files", "sampling", "study",
}  # fmt: skip

__all__ = ["SampleRequest", "Trajectories", "__version__", *sorted(_SUBMODULES)]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    if name in _SUBMODULES:
        return importlib.import_module(f"hamcheck.{name}")
    raise AttributeError(f"module 'hamcheck' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
