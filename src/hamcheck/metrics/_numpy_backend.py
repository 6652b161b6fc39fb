"""The numpy backend: the reference the tensor backends are tested against.

Inputs are validated by building a :class:`hamcheck.Trajectories` (shapes, finiteness, dt),
everything is float64, and smoothing and the median are scipy's and numpy's own, the
definitions docs/metrics.md names. The formulas are :mod:`hamcheck.metrics._formulas`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics._backend import ArrayBackend
from hamcheck.metrics._inputs import as_states, as_trajectories, require_derivable
from hamcheck.metrics._kernels import GAUSSIAN_TRUNCATE, check_sigma


class NumpyBackend(ArrayBackend):
    @property
    def xp(self) -> Any:
        # deferred: array-api-compat's numpy namespace imports numpy.f2py and numpy.testing
        # (about 0.1 s), which `import hamcheck.metrics` need not pay
        import array_api_compat.numpy

        return array_api_compat.numpy

    def asarray(self, x: Any) -> np.ndarray:
        return np.asarray(x, dtype=np.float64)

    def like(self, x: Any, ref: Any) -> np.ndarray:
        return np.asarray(x, dtype=np.float64)

    def differentiable(self, x: Any) -> bool:
        return False  # numpy scales are validated, never kept as they are

    def host(self, x: Any) -> np.ndarray:
        return x

    def from_hamiltonian(self, x: Any, what: str) -> np.ndarray:
        return np.asarray(x, dtype=np.float64)

    def wrap(self, fn: Any) -> Any:
        raise InputError(
            f"{fn!r} has no grad: the numpy metrics need a Hamiltonian object (energy, grad); "
            "a plain function is a Hamiltonian only for the torch and JAX backends"
        )

    def quadratic(self, h: Any) -> Any:
        return h  # the numpy QuadraticHamiltonian itself

    def states(self, obj: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
        return as_states(obj, name)

    def trajectory(self, traj: Any, derivable: bool = True):
        traj = as_trajectories(traj)  # validates shapes, finiteness and dt
        if derivable:
            require_derivable(traj)
        return traj.q, traj.p, traj.force, traj.dt

    def smooth(self, x: np.ndarray, sigma: float) -> np.ndarray:
        check_sigma(sigma)
        if sigma == 0:
            return x
        # deferred: keeps `import hamcheck.metrics` cheap
        from scipy.ndimage import gaussian_filter1d

        return gaussian_filter1d(x, sigma, axis=1, mode="nearest", truncate=GAUSSIAN_TRUNCATE)

    def median(self, x: np.ndarray, axis: int = 1) -> np.ndarray:
        return np.median(x, axis=axis)


NUMPY = NumpyBackend()
