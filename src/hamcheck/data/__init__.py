"""Datasets: torque policies, batched MuJoCo simulation and HDF5 dataset I/O.

>>> tau = hamcheck.data.torques("gp", "2dof", n=100, length=1000, dt=2e-4, seed=0)
>>> traj = hamcheck.data.simulate("2dof", "sinusoidal", n=100, length=1000, seed=0)
>>> hamcheck.data.save(traj, "test.h5"); traj = hamcheck.data.load("test.h5")

Names are re-exported lazily (PEP 562): ``import hamcheck.data`` imports neither mujoco, scipy
nor h5py. Modules: ``policies`` (torques), ``simulation``, ``rollout``, ``filters``, ``io``.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "torques": "hamcheck.data.policies",
    "sample_policy": "hamcheck.data.policies",
    "amplitude_reference": "hamcheck.data.policies",
    "POLICIES": "hamcheck.data.policies",
    "save": "hamcheck.data.io",
    "load": "hamcheck.data.io",
    "simulate": "hamcheck.data.simulation",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hamcheck.data' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
