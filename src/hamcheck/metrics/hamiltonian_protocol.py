"""The Hamiltonian protocol and an analytic quadratic Hamiltonian (pure numpy).

A Hamiltonian is duck-typed: ``energy(q, p)`` returns H over the leading axes ``[...]`` and
``grad(q, p)`` returns ``(dH_dq, dH_dp)``, each ``[..., d]``, for ``q, p`` of shape ``[..., d]``.
The Pinocchio oracle, the HNN and :class:`hamcheck.metrics.jax_backend.JaxHamiltonian`
satisfy it.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from hamcheck.errors import InputError


@runtime_checkable
class Hamiltonian(Protocol):
    def energy(self, q: Any, p: Any) -> Any: ...

    def grad(self, q: Any, p: Any) -> tuple[Any, Any]: ...


def _square_matrix(name: str, value: Any, dof: int | None) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:  # a scalar means the same value on every (1-dof if dof unknown) diagonal
        a = a * np.eye(dof or 1)
    elif a.ndim == 1:
        a = np.diag(a)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise InputError(f"{name} must be a scalar, a diagonal or a square matrix, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} has non-finite entries")
    if not np.allclose(a, a.T, rtol=1e-12, atol=0):
        raise InputError(f"{name} must be symmetric")
    return a


class QuadraticHamiltonian:
    """H(q, p) = ½ pᵀ M⁻¹ p + ½ qᵀ K q: a harmonic oscillator, or any linear conservative system.

    ``mass_matrix`` (M, symmetric positive definite) and ``stiffness`` (K, symmetric) may each be
    a scalar, a diagonal vector or a full matrix. With M = m and K = k in one dimension this is
    H = p²/2m + kq²/2 with angular frequency ω = √(k/m). Works on any leading axes.
    """

    def __init__(self, mass_matrix: Any = 1.0, stiffness: Any = 1.0):
        m = np.asarray(mass_matrix, dtype=np.float64)
        k = np.asarray(stiffness, dtype=np.float64)
        dof = next((a.shape[0] for a in (m, k) if a.ndim >= 1), 1)
        self.mass_matrix = _square_matrix("mass_matrix", m, dof)
        self.stiffness = _square_matrix("stiffness", k, dof)
        if self.mass_matrix.shape != self.stiffness.shape:
            raise InputError(
                f"mass_matrix {self.mass_matrix.shape} and stiffness {self.stiffness.shape} differ"
            )
        try:
            np.linalg.cholesky(self.mass_matrix)
        except np.linalg.LinAlgError:
            raise InputError("mass_matrix must be positive definite") from None
        self.inv_mass = np.linalg.inv(self.mass_matrix)
        self.inv_mass = 0.5 * (self.inv_mass + self.inv_mass.T)  # exact symmetry for grad

    @property
    def dof(self) -> int:
        return self.mass_matrix.shape[0]

    def _check(self, q: Any, p: Any) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=np.float64)
        p = np.asarray(p, dtype=np.float64)
        if q.shape != p.shape or q.shape[-1:] != (self.dof,):
            raise InputError(f"q {q.shape} and p {p.shape} must both be [..., {self.dof}]")
        return q, p

    def energy(self, q: Any, p: Any) -> np.ndarray:
        q, p = self._check(q, p)
        kinetic = 0.5 * np.einsum("...i,ij,...j->...", p, self.inv_mass, p)
        potential = 0.5 * np.einsum("...i,ij,...j->...", q, self.stiffness, q)
        return kinetic + potential

    def grad(self, q: Any, p: Any) -> tuple[np.ndarray, np.ndarray]:
        q, p = self._check(q, p)
        return q @ self.stiffness, p @ self.inv_mass  # both matrices are symmetric

    def __repr__(self) -> str:
        return f"QuadraticHamiltonian(dof={self.dof})"
