"""The metrics on JAX arrays (jit- and grad-compatible), plus :class:`JaxHamiltonian`.

The formulas are the numpy reference's (:mod:`hamcheck.metrics._formulas`); results are [N]
arrays. Trajectories: ``q``, ``p``, ``tau`` [N, T, d] (and an optional ``f_arm``) and a float
``dt``: :class:`JaxTrajectories` is a ready-made container. Precision follows JAX: enable
float64 with ``jax.config.update("jax_enable_x64", True)`` for reference-grade numbers (this
module does not change global configuration). A Hamiltonian is an object whose ``grad``
(and ``energy``) return JAX arrays, a :class:`hamcheck.metrics.QuadraticHamiltonian`
(converted), or a plain function ``fn(q [d], p [d]) -> scalar`` for ONE state, wrapped in
:class:`JaxHamiltonian` (which vmaps it; torch's callables are batched instead). Inside
``jax.jit`` the NaN warnings are skipped (values are not concrete); the NaNs are returned.
"""

from __future__ import annotations

from typing import Any, NamedTuple

try:
    import jax
    import jax.numpy as jnp
except ImportError as exc:  # pragma: no cover - exercised in a subprocess test
    raise ImportError(
        "hamcheck.metrics.jax_backend needs JAX: pip install 'hamcheck[jax]'"
    ) from exc

import numpy as np

from hamcheck.metrics._backend import ArrayBackend, ArrayQuadratic
from hamcheck.metrics._jax_hamiltonian import JaxHamiltonian, wrapped

__all__ = ["JaxHamiltonian", "JaxQuadratic", "JaxTrajectories", "as_hamiltonian"]
__all__ += ["energy_drift", "gaussian_filter1d", "gradient", "hamres", "hamres_robust"]
__all__ += ["median", "nmse", "power_residual", "pseudo_huber", "rmse"]


class JaxTrajectories(NamedTuple):
    q: Any
    p: Any
    tau: Any
    dt: float


class JaxQuadratic(ArrayQuadratic):
    """H = ½ pᵀM⁻¹p + ½ qᵀKq on JAX arrays (the JAX twin of QuadraticHamiltonian)."""


class JaxBackend(ArrayBackend):
    xp = jnp  # jax.numpy is an array API namespace itself
    Quadratic = JaxQuadratic
    wrap = staticmethod(wrapped)  # one cached JaxHamiltonian per function

    def asarray(self, x: Any) -> jax.Array:
        return jnp.asarray(x)

    def like(self, x: Any, ref: jax.Array) -> jax.Array:
        return jnp.asarray(x, ref.dtype)

    def differentiable(self, x: Any) -> bool:
        return isinstance(x, jax.Array)  # a traced one too

    def host(self, x: jax.Array) -> np.ndarray | None:
        return None if isinstance(x, jax.core.Tracer) else np.asarray(x)

    def from_hamiltonian(self, x: Any, what: str) -> jax.Array:
        return jnp.asarray(x)


_JAX = JaxBackend()
rmse, nmse, hamres, hamres_robust = _JAX.rmse, _JAX.nmse, _JAX.hamres, _JAX.hamres_robust
power_residual, energy_drift = _JAX.power_residual, _JAX.energy_drift
as_hamiltonian, pseudo_huber, median = _JAX.as_hamiltonian, _JAX.pseudo_huber, _JAX.median
#: numpy.gradient(x, dt, axis=1) and scipy's gaussian_filter1d(x, sigma, axis=1, mode="nearest")
gradient, gaussian_filter1d = _JAX.time_derivative, _JAX.smooth
