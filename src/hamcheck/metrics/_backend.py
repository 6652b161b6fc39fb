"""What a metrics backend is: an array namespace plus the few operations the formulas need
that the array API standard lacks or that each library does its own way.

:class:`ArrayBackend` binds the formulas of :mod:`hamcheck.metrics._formulas` as its methods
and implements, once, what the torch and JAX backends share: reading a trajectory-like into
arrays (f_arm included), the scales, the checks of a Hamiltonian's output, Gaussian smoothing
by shifted adds and numpy's median by a sort. A backend subclass names its namespace
(``xp``) and its quadratic twin (``Quadratic``), and says how to make an array (``asarray``,
``like``), how to read one back to the host (``host``), what a Hamiltonian returning foreign
arrays means (``from_hamiltonian``) and how to wrap a plain function (``wrap``); the numpy
backend also validates through ``Trajectories`` and keeps scipy's filter and ``numpy.median``.
"""

from __future__ import annotations

from typing import Any

import array_api_compat
import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics import _formulas as F
from hamcheck.metrics._inputs import per_dim_scale
from hamcheck.metrics._kernels import check_block_shapes, gaussian_weights, nearest_pad_index
from hamcheck.metrics.hamiltonian_protocol import QuadraticHamiltonian


class ArrayBackend:
    """The operations a backend provides; see the module docstring."""

    xp: Any  # the array API namespace
    Quadratic: type[ArrayQuadratic]  # the twin of QuadraticHamiltonian on this backend

    # the formulas, the same for every backend
    time_derivative = F.time_derivative
    pseudo_huber = F.pseudo_huber
    residuals = F.residuals
    rmse = F.rmse
    nmse = F.nmse
    hamres = F.hamres
    hamres_robust = F.hamres_robust
    power_residual = F.power_residual
    energy_drift = F.energy_drift

    # ------------------------------------------------ what each backend says
    def asarray(self, x: Any) -> Any:
        """``x`` as an array of this backend (arrays of it are kept as they are)."""
        raise NotImplementedError

    def like(self, x: Any, ref: Any) -> Any:
        """``x`` as an array with ``ref``'s float dtype and device (a graph is kept)."""
        raise NotImplementedError

    def differentiable(self, x: Any) -> bool:
        """Whether ``x`` is this backend's own array, which may carry a graph or be traced."""
        raise NotImplementedError

    def host(self, x: Any) -> np.ndarray | None:
        """``x`` as a numpy array, or None where its values are not concrete (traced)."""
        raise NotImplementedError

    def from_hamiltonian(self, x: Any, what: str) -> Any:
        """An array a Hamiltonian's ``what`` ("grad" or "energy") returned, as this backend's."""
        raise NotImplementedError

    def wrap(self, fn: Any) -> Any:
        """The Hamiltonian of a plain function ``fn(q, p)``."""
        raise NotImplementedError

    # ------------------------------------------------ shared by the tensor backends
    def quadratic(self, h: QuadraticHamiltonian) -> Any:
        """The twin of a numpy QuadraticHamiltonian on this backend's arrays."""
        return self.Quadratic(h.inv_mass, h.stiffness)

    def as_hamiltonian(self, hamiltonian: Any) -> Any:
        """The Hamiltonian the metrics use for ``hamiltonian``: a QuadraticHamiltonian becomes
        its twin, an object with ``grad`` is used as it is, a callable is wrapped."""
        if isinstance(hamiltonian, QuadraticHamiltonian):
            return self.quadratic(hamiltonian)
        if hasattr(hamiltonian, "grad"):
            return hamiltonian
        if callable(hamiltonian):
            return self.wrap(hamiltonian)
        raise InputError(f"{hamiltonian!r} is neither a Hamiltonian (grad/energy) nor callable")

    def grad(self, hamiltonian: Any, q: Any, p: Any) -> tuple[Any, Any]:
        out = hamiltonian.grad(q, p)
        try:
            dq, dp = out
        except (TypeError, ValueError):
            raise InputError("hamiltonian.grad(q, p) must return a pair (dH_dq, dH_dp)") from None
        dq, dp = self.from_hamiltonian(dq, "grad"), self.from_hamiltonian(dp, "grad")
        shape = tuple(q.shape)
        if tuple(dq.shape) != shape or tuple(dp.shape) != shape:
            raise InputError(
                f"hamiltonian.grad returned shapes {tuple(dq.shape)} and {tuple(dp.shape)}; "
                f"expected {shape} each"
            )
        return dq, dp

    def states(self, obj: Any, name: str) -> tuple[Any, Any]:
        """(q, p) of a trajectory-like, for the metrics that compare states only."""
        if not (hasattr(obj, "q") and hasattr(obj, "p")):
            raise InputError(f"{name} must be a hamcheck.Trajectories or have q and p")
        q = self.asarray(obj.q)
        p = self.like(obj.p, q)
        check_block_shapes(q.shape, p.shape, None, False)
        return q, p

    def trajectory(self, traj: Any, derivable: bool = True) -> tuple[Any, Any, Any, float]:
        """(q, p, force, dt) of a trajectory-like; force = τ + f_arm, the arm's own force
        (port-Hamiltonian form), or τ where there is none. ``derivable``: T >= 2 is needed."""
        missing = [a for a in ("q", "p", "tau", "dt") if not hasattr(traj, a)]
        if missing:
            raise InputError(f"a trajectory needs attributes q, p, tau, dt; missing {missing}")
        q = self.asarray(traj.q)
        p, tau = self.like(traj.p, q), self.like(traj.tau, q)
        check_block_shapes(q.shape, p.shape, tau.shape, derivable)
        f_arm = getattr(traj, "f_arm", None)
        force = tau if f_arm is None else tau + self.like(f_arm, q)
        dt = float(traj.dt)
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive finite number of seconds, got {dt}")
        return q, p, force, dt

    def scale(self, scale: Any, floor: float, like: Any, name: str) -> Any:
        """max(scale, floor) per dimension, [d]; ``None`` means 1."""
        d = like.shape[-1]
        if self.differentiable(scale):  # a learned scale may carry a graph: keep it
            return self.xp.broadcast_to(self.xp.clip(self.like(scale, like), min=floor), (d,))
        return self.like(per_dim_scale(scale, floor, d, name), like)

    def smooth(self, x: Any, sigma: float) -> Any:
        """scipy.ndimage.gaussian_filter1d(x, sigma, axis=1, mode="nearest", truncate=4);
        sigma 0 is the identity. A few shifted adds: exact, differentiable, traceable."""
        if sigma == 0:
            return x
        xp = self.xp
        w = gaussian_weights(sigma)
        radius, length = (w.size - 1) // 2, x.shape[1]
        idx = xp.asarray(nearest_pad_index(length, radius), device=array_api_compat.device(x))
        padded = xp.take(x, idx, axis=1)
        weights = self.like(w, x)
        out = weights[0] * padded[:, 0:length]
        for k in range(1, w.size):
            out = out + weights[k] * padded[:, k : k + length]
        return out

    def median(self, x: Any, axis: int = 1) -> Any:
        """numpy's median along ``axis``: the middle value, or the mean of the two middle
        values for an even count (torch.median returns the lower one)."""
        n = x.shape[axis]
        s = self.xp.moveaxis(self.xp.sort(x, axis=axis), axis, -1)
        upper = s[..., n // 2]
        return upper if n % 2 else 0.5 * (s[..., n // 2 - 1] + upper)


class ArrayQuadratic:
    """H = ½ pᵀM⁻¹p + ½ qᵀKq on the arrays it is given, in their dtype and on their device:
    the tensor twin of QuadraticHamiltonian."""

    def __init__(self, inv_mass: Any, stiffness: Any):
        self.inv_mass = np.asarray(inv_mass, dtype=np.float64)
        self.stiffness = np.asarray(stiffness, dtype=np.float64)

    def _matrices(self, q: Any) -> tuple[Any, Any, Any]:
        xp = array_api_compat.array_namespace(q)
        device = array_api_compat.device(q)
        a = xp.asarray(self.inv_mass, dtype=q.dtype, device=device)
        return xp, a, xp.asarray(self.stiffness, dtype=q.dtype, device=device)

    def energy(self, q: Any, p: Any) -> Any:
        xp, a, k = self._matrices(q)
        # einsum is not in the array API standard, but numpy, torch and jax.numpy all have it
        return 0.5 * xp.einsum("...i,ij,...j->...", p, a, p) + 0.5 * xp.einsum(
            "...i,ij,...j->...", q, k, q
        )

    def grad(self, q: Any, p: Any) -> tuple[Any, Any]:
        _, a, k = self._matrices(q)
        return q @ k, p @ a
