"""Oracles that judge generated trajectories.

- :class:`MujocoOracle`: the simulator's rollout from the same initial state and torques.
- :class:`PinocchioHamiltonian`: the analytic H(q, p) = ½pᵀM(q)⁻¹p + V(q) with M from CRBA.

Both are imported lazily so ``import hamcheck.oracles`` costs nothing.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "MujocoOracle": "hamcheck.oracles.mujoco",
    "PinocchioHamiltonian": "hamcheck.oracles.pinocchio",
    "IllConditionedMassMatrix": "hamcheck.oracles.pinocchio",
}
__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hamcheck.oracles' has no attribute {name!r}")
