"""The metrics on torch tensors, differentiable end to end (a training loss, a guidance energy).

The numpy reference's formulas (:mod:`hamcheck.metrics._formulas`) on this adapter; results
are [N] tensors on the input's device and dtype. Trajectories: ``q``, ``p``, ``tau`` [N, T, d]
(an optional ``f_arm``) and a float ``dt``: :class:`TensorTrajectories`, or a numpy
:class:`hamcheck.Trajectories` (float64 tensors); finiteness is not checked (it would sync the
device). Scales may be tensors (kept in the graph). A Hamiltonian: an object whose ``grad``
returns tensors (``create_graph=True`` for gradients to flow), a batched callable
``H(q, p) -> energy [...]`` (an :class:`AutogradHamiltonian`) or a QuadraticHamiltonian
(a :class:`TorchQuadratic`). ``rmse`` has an infinite derivative at an exact match (√0).
"""

from __future__ import annotations

from typing import Any, NamedTuple

try:
    import torch
except ImportError as exc:  # pragma: no cover - exercised in a subprocess test
    raise ImportError(
        "hamcheck.metrics.torch_backend needs PyTorch: pip install 'hamcheck[torch]'"
    ) from exc

import array_api_compat.torch as xp_torch
import numpy as np

from hamcheck.metrics._backend import ArrayBackend, ArrayQuadratic
from hamcheck.metrics._torch_hamiltonian import AutogradHamiltonian, tensor_from_hamiltonian

__all__ = ["AutogradHamiltonian", "TensorTrajectories", "TorchQuadratic", "as_hamiltonian"]
__all__ += ["energy_drift", "gaussian_filter1d", "gradient", "hamres", "hamres_robust"]
__all__ += ["median", "nmse", "power_residual", "pseudo_huber", "rmse"]


class TensorTrajectories(NamedTuple):
    q: torch.Tensor
    p: torch.Tensor
    tau: torch.Tensor
    dt: float


class TorchQuadratic(ArrayQuadratic):
    """H = ½ pᵀM⁻¹p + ½ qᵀKq on tensors (the torch twin of QuadraticHamiltonian)."""


class TorchBackend(ArrayBackend):
    xp = xp_torch
    Quadratic = TorchQuadratic
    wrap = staticmethod(AutogradHamiltonian)
    from_hamiltonian = staticmethod(tensor_from_hamiltonian)  # numpy output is refused

    def asarray(self, x: Any) -> torch.Tensor:
        return x if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x, dtype=float))

    def like(self, x: Any, ref: torch.Tensor) -> torch.Tensor:
        return (x if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x))).to(ref)

    def differentiable(self, x: Any) -> bool:
        return isinstance(x, torch.Tensor)

    def host(self, x: torch.Tensor) -> np.ndarray:
        return x.detach().cpu().numpy()


_TORCH = TorchBackend()
rmse, nmse, hamres, hamres_robust = _TORCH.rmse, _TORCH.nmse, _TORCH.hamres, _TORCH.hamres_robust
power_residual, energy_drift = _TORCH.power_residual, _TORCH.energy_drift
as_hamiltonian, pseudo_huber = _TORCH.as_hamiltonian, _TORCH.pseudo_huber
#: numpy.gradient(x, dt, axis=1) and scipy's gaussian_filter1d(x, sigma, axis=1, mode="nearest")
gradient, gaussian_filter1d = _TORCH.time_derivative, _TORCH.smooth


def median(x: torch.Tensor, dim: int = 1) -> torch.Tensor:
    """numpy's median (the mean of the two middles for an even count), not torch.median's."""
    return _TORCH.median(x, dim)
