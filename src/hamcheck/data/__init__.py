"""Datasets: torque policies, batched MuJoCo simulation and HDF5 dataset I/O.

>>> tau = hamcheck.data.torques("gp", "2dof", n=100, length=1000, dt=2e-4, seed=0)
>>> hamcheck.data.save(traj, "test.h5"); traj = hamcheck.data.load("test.h5")

Names are re-exported lazily (PEP 562): ``import hamcheck.data`` imports neither mujoco, scipy
nor h5py. ``torques`` and ``simulate`` are functions named like the submodules that hold them;
import the submodules with ``from hamcheck.data.torques import ...`` or ``importlib``.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

_LAZY = {
    "torques": "hamcheck.data.torques",
    "sample_policy": "hamcheck.data.torques",
    "amplitude_reference": "hamcheck.data.torques",
    "POLICIES": "hamcheck.data.torques",
    "save": "hamcheck.data.io",
    "load": "hamcheck.data.io",
    "simulate": "hamcheck.data.simulate",
}
# Functions that share their submodule's name: when Python first imports such a submodule it
# binds it as an attribute of this package, which would hide the function (and PEP 562's
# __getattr__) for good, depending on who imported what first. The package class below binds
# the function instead, whatever the import order.
_SAME_NAMED = {"torques", "simulate"}

__all__ = sorted(_LAZY)


class _DataPackage(types.ModuleType):
    def __setattr__(self, name: str, value: Any) -> None:
        if name in _SAME_NAMED and isinstance(value, types.ModuleType):
            value = getattr(value, name, value)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _DataPackage


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hamcheck.data' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
