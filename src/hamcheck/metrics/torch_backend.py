"""The metrics on torch tensors, differentiable end to end (a training loss, a guidance energy).

Same definitions as the numpy reference (:mod:`hamcheck.metrics`), same names and keyword
arguments; results are tensors of shape [N] on the input's device and dtype. Agreement with
numpy is tested to 1e-6 relative in float64.

Trajectories: anything with ``q``, ``p`` [N, T, d], ``tau`` [N, T, d] tensors and a float ``dt``
(:class:`TensorTrajectories`, or a numpy :class:`hamcheck.Trajectories`, converted to float64).
Unlike the numpy core, values are not checked for finiteness (that would sync the device).

A torch Hamiltonian is one of:
  * an object with ``grad(q, p) -> (dH_dq, dH_dp)`` returning tensors (and ``energy`` for the
    energy checks), e.g. an HNN. For gradients to reach its parameters or the states, ``grad``
    must build a graph (``create_graph=True``);
  * a callable ``H(q, p) -> energy`` over leading axes [...] (an ``nn.Module`` is fine):
    wrapped in :class:`AutogradHamiltonian`, which takes ∂H by autograd, keeping the graph
    whenever grad mode is on;
  * a :class:`hamcheck.metrics.QuadraticHamiltonian`, converted to :class:`TorchQuadratic`.
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

try:
    import torch
except ImportError as exc:  # pragma: no cover - exercised in a subprocess test
    raise ImportError(
        "hamcheck.metrics.torch_backend needs PyTorch: pip install 'hamcheck[torch]'"
    ) from exc

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics._inputs import normalised_hamres_form, per_dim_scale
from hamcheck.metrics._kernels import (
    check_block_shapes,
    check_sigma_delta,
    gaussian_weights,
    nearest_pad_index,
)
from hamcheck.metrics.accuracy import (
    MIN_REFERENCE_VARIANCE,
    DegenerateReferenceWarning,
    check_normalise,
)
from hamcheck.metrics.energy import UndefinedNormalisationWarning
from hamcheck.metrics.hamiltonian_protocol import QuadraticHamiltonian
from hamcheck.metrics.residuals import DELTA, FLOOR, MIN_SCALE, SMOOTH_SIGMA

__all__ = [
    "AutogradHamiltonian",
    "TensorTrajectories",
    "TorchQuadratic",
    "as_hamiltonian",
    "energy_drift",
    "gaussian_filter1d",
    "gradient",
    "hamres",
    "hamres_robust",
    "median",
    "nmse",
    "power_residual",
    "pseudo_huber",
    "rmse",
]


class TensorTrajectories(NamedTuple):
    q: torch.Tensor
    p: torch.Tensor
    tau: torch.Tensor
    dt: float


# ---------------------------------------------------------------- Hamiltonians


class AutogradHamiltonian:
    """Wraps ``fn(q, p) -> energy [...]`` (or its sum); ``grad`` by autograd.

    With grad mode on, the returned ∂H carries a graph (``create_graph=True``), so a metric
    built on it can be backpropagated to the states and to ``fn``'s parameters. With grad mode
    off (``torch.no_grad``) ∂H is still computed, then detached: cheap evaluation.
    """

    def __init__(self, fn):
        self.fn = fn

    def energy(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        return self.fn(q, p)

    def grad(self, q: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        keep_graph = torch.is_grad_enabled()
        with torch.enable_grad():
            # reuse the caller's tensors when they are part of a graph we must extend
            qq = q if keep_graph and q.requires_grad else q.detach().requires_grad_(True)
            pp = p if keep_graph and p.requires_grad else p.detach().requires_grad_(True)
            e = self.fn(qq, pp)
            dq, dp = torch.autograd.grad(
                e.sum(), (qq, pp), create_graph=keep_graph, allow_unused=True
            )
        dq = torch.zeros_like(q) if dq is None else dq
        dp = torch.zeros_like(p) if dp is None else dp
        return dq, dp


class TorchQuadratic:
    """H = ½ pᵀM⁻¹p + ½ qᵀKq on tensors (the torch twin of QuadraticHamiltonian)."""

    def __init__(self, inv_mass: Any, stiffness: Any):
        self.inv_mass = torch.as_tensor(np.asarray(inv_mass, dtype=np.float64))
        self.stiffness = torch.as_tensor(np.asarray(stiffness, dtype=np.float64))

    def energy(self, q, p):
        a, k = self.inv_mass.to(q), self.stiffness.to(q)
        return 0.5 * torch.einsum("...i,ij,...j->...", p, a, p) + 0.5 * torch.einsum(
            "...i,ij,...j->...", q, k, q
        )

    def grad(self, q, p):
        return q @ self.stiffness.to(q), p @ self.inv_mass.to(q)


def as_hamiltonian(hamiltonian: Any):
    """The torch Hamiltonian the metrics use for ``hamiltonian`` (see the module docstring)."""
    if isinstance(hamiltonian, QuadraticHamiltonian):
        return TorchQuadratic(hamiltonian.inv_mass, hamiltonian.stiffness)
    if hasattr(hamiltonian, "grad"):
        return hamiltonian
    if callable(hamiltonian):
        return AutogradHamiltonian(hamiltonian)
    raise InputError(f"{hamiltonian!r} is neither a Hamiltonian (grad/energy) nor callable")


def _grad(hamiltonian, q, p):
    dq, dp = hamiltonian.grad(q, p)
    for name, g in (("dH_dq", dq), ("dH_dp", dp)):
        if not isinstance(g, torch.Tensor):
            raise InputError(
                f"hamiltonian.grad returned {type(g).__name__} for {name}, not a tensor: "
                "gradients could not flow through it; pass a torch Hamiltonian"
            )
        if g.shape != q.shape:
            raise InputError(f"hamiltonian.grad returned {name} of shape {tuple(g.shape)}")
    return dq, dp


def _energy(hamiltonian, q, p):
    e = hamiltonian.energy(q, p)
    if not isinstance(e, torch.Tensor) or e.shape != q.shape[:2]:
        raise InputError(f"hamiltonian.energy must return a tensor of shape {tuple(q.shape[:2])}")
    return e


# ---------------------------------------------------------------- numerics


def gradient(x: torch.Tensor, dt: float) -> torch.Tensor:
    """numpy.gradient(x, dt, axis=1) (edge_order=1) on a tensor: central inside, one-sided ends."""
    first = (x[:, 1:2] - x[:, 0:1]) / dt
    inner = (x[:, 2:] - x[:, :-2]) / (2.0 * dt)
    last = (x[:, -1:] - x[:, -2:-1]) / dt
    return torch.cat([first, inner, last], dim=1)


def gaussian_filter1d(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """scipy.ndimage.gaussian_filter1d(x, sigma, axis=1, mode="nearest"); sigma 0 = identity."""
    if sigma == 0:
        return x
    w = gaussian_weights(sigma)
    radius = (w.size - 1) // 2
    length = x.shape[1]
    idx = torch.as_tensor(nearest_pad_index(length, radius), device=x.device)
    padded = x.index_select(1, idx)
    weights = torch.as_tensor(w, dtype=x.dtype, device=x.device)
    out = weights[0] * padded[:, 0:length]
    for k in range(1, w.size):  # a few shifted adds: exact, differentiable, no conv reshapes
        out = out + weights[k] * padded[:, k : k + length]
    return out


def median(x: torch.Tensor, dim: int = 1) -> torch.Tensor:
    """numpy's median: the middle value, or the mean of the two middles for an even count.

    (torch.median returns the lower middle for even counts, which is not the reference.)
    """
    s, _ = torch.sort(x, dim=dim)
    n = x.shape[dim]
    upper = s.narrow(dim, n // 2, 1)
    if n % 2:
        return upper.squeeze(dim)
    return (0.5 * (s.narrow(dim, n // 2 - 1, 1) + upper)).squeeze(dim)


def pseudo_huber(x: torch.Tensor, delta: float) -> torch.Tensor:
    """δ²(√(1+(x/δ)²) - 1) as x²/(√(1+(x/δ)²) + 1): no cancellation for tiny residuals."""
    return x * x / (torch.sqrt(1.0 + (x / delta) ** 2) + 1.0)


# ---------------------------------------------------------------- inputs


def _tensors(traj: Any, need_tau: bool = True, need_derivative: bool = True):
    for a in ("q", "p") + (("tau", "dt") if need_tau else ()):
        if not hasattr(traj, a):
            raise InputError(f"a trajectory needs attribute {a!r} (q, p, tau, dt)")
    q = traj.q if isinstance(traj.q, torch.Tensor) else torch.as_tensor(np.asarray(traj.q, float))
    p = traj.p if isinstance(traj.p, torch.Tensor) else torch.as_tensor(np.asarray(traj.p, float))
    p = p.to(q)
    if not need_tau:
        check_block_shapes(q.shape, p.shape, None, False)
        return q, p
    tau = traj.tau if isinstance(traj.tau, torch.Tensor) else torch.as_tensor(np.asarray(traj.tau))
    tau = tau.to(q)
    check_block_shapes(q.shape, p.shape, tau.shape, need_derivative)
    f_arm = getattr(traj, "f_arm", None)  # the arm's own force (port-Hamiltonian form)
    if f_arm is not None:
        f_arm = f_arm if isinstance(f_arm, torch.Tensor) else torch.as_tensor(np.asarray(f_arm))
        tau = tau + f_arm.to(q)
    dt = float(traj.dt)
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a positive finite number of seconds, got {dt}")
    return q, p, tau, dt


def _scale(scale, floor, like: torch.Tensor) -> torch.Tensor:
    if isinstance(scale, torch.Tensor):  # may carry a graph (learned scales): keep it
        return torch.clamp(scale.to(like), min=floor).expand(like.shape[-1])
    return torch.as_tensor(per_dim_scale(scale, floor, like.shape[-1], "scale")).to(like)


# ---------------------------------------------------------------- metrics


def _pair(pred, ref):
    pq, pp = _tensors(pred, need_tau=False)
    rq, rp = _tensors(ref, need_tau=False)
    if pq.shape != rq.shape:
        raise InputError(f"pred has shape {tuple(pq.shape)} but ref has shape {tuple(rq.shape)}")
    return {"q": (pq, rq.to(pq)), "p": (pp, rp.to(pq))}


def rmse(pred: Any, ref: Any) -> dict[str, torch.Tensor]:
    """Per-dimension RMSE over time, mean over the block's dimensions: {"q": [N], "p": [N]}.

    Note: √ has an infinite derivative at an exact match; add a tiny epsilon in a loss.
    """
    return {
        b: torch.sqrt(torch.mean((x - xr) ** 2, dim=1)).mean(dim=1)
        for b, (x, xr) in _pair(pred, ref).items()
    }


def nmse(
    pred: Any,
    ref: Any,
    *,
    min_variance: float = MIN_REFERENCE_VARIANCE,
    with_mask: bool = False,
    normalise: str = "reference",
) -> dict[str, torch.Tensor]:
    """mean over used dims of MSE_t / Var_t(ref) (population variance); see the numpy nmse.

    ``normalise="generated"`` divides by Var_t(pred) instead (the paper authors' NMSE).
    """
    check_normalise(normalise)
    out = {}
    for b, (x, xr) in _pair(pred, ref).items():
        v = xr if normalise == "reference" else x
        mse = torch.mean((x - xr) ** 2, dim=1)
        var = torch.mean((v - v.mean(dim=1, keepdim=True)) ** 2, dim=1)
        used = var >= min_variance
        ratio = torch.where(used, mse / torch.where(used, var, torch.ones_like(var)), 0.0)
        count = used.sum(dim=1)
        value = ratio.sum(dim=1) / count  # 0/0 -> NaN where nothing is used
        if bool((count == 0).any()):
            rows = torch.nonzero(count == 0).flatten().tolist()[:10]
            warnings.warn(
                f"nmse[{b!r}] is NaN for trajectories {rows}: every {normalise} dimension has "
                f"variance below {min_variance:g}",
                DegenerateReferenceWarning,
                stacklevel=2,
            )
        out[b] = value
        if with_mask:
            out[f"{b}_used"] = used
    return out


def _residuals(q, p, tau, dt, H):
    dh_dq, dh_dp = _grad(H, q, p)
    return dh_dp - gradient(q, dt), dh_dq - (tau - gradient(p, dt))


def hamres(
    traj: Any, hamiltonian: Any, *, scale_q: Any = None, scale_p: Any = None
) -> torch.Tensor:
    """mean_t ‖r_q‖² + ‖r_p‖² (eq. 18), [N]; with both scales the paper authors' normalised
    mean_{t,j} (r_q/σ_q)² + mean_{t,j} (r_p/σ_p)². See :func:`hamcheck.metrics.hamres`."""
    normalised = normalised_hamres_form(scale_q, scale_p)
    q, p, tau, dt = _tensors(traj)
    r_q, r_p = _residuals(q, p, tau, dt, as_hamiltonian(hamiltonian))
    if not normalised:
        return torch.mean((r_q**2).sum(dim=2) + (r_p**2).sum(dim=2), dim=1)
    sq, sp = _scale(scale_q, MIN_SCALE, q), _scale(scale_p, MIN_SCALE, q)
    return torch.mean((r_q / sq) ** 2, dim=(1, 2)) + torch.mean((r_p / sp) ** 2, dim=(1, 2))


def hamres_robust(
    traj: Any,
    hamiltonian: Any,
    *,
    scale_q: Any = None,
    scale_p: Any = None,
    smooth_sigma: float = SMOOTH_SIGMA,
    delta: float = DELTA,
    floor: float = FLOOR,
) -> torch.Tensor:
    """Robust HamRes (Appendix C), [N]; see :func:`hamcheck.metrics.hamres_robust`.

    Scales may also be tensors (kept in the graph).
    """
    check_sigma_delta(smooth_sigma, delta)
    q, p, tau, dt = _tensors(traj)
    sq, sp = _scale(scale_q, floor, q), _scale(scale_p, floor, q)
    q, p = gaussian_filter1d(q, smooth_sigma), gaussian_filter1d(p, smooth_sigma)
    r_q, r_p = _residuals(q, p, tau, dt, as_hamiltonian(hamiltonian))
    e = pseudo_huber(r_q / sq, delta).mean(dim=2) + pseudo_huber(r_p / sp, delta).mean(dim=2)
    return median(e, dim=1)


def _unforced(tau, atol):
    return torch.all(torch.abs(tau) <= atol, dim=2).all(dim=1)


def _nan_where_zero(num, den, what):
    zero = den == 0
    if bool(zero.any()):
        warnings.warn(
            f"{what} is NaN for trajectories {torch.nonzero(zero).flatten().tolist()[:10]}: "
            "its normaliser is zero",
            UndefinedNormalisationWarning,
            stacklevel=3,
        )
    safe = torch.where(zero, torch.ones_like(den), den)  # no inf in the unused branch's grad
    return torch.where(zero, torch.full_like(num, float("nan")), num / safe)


def power_residual(traj: Any, hamiltonian: Any, *, unforced_atol: float = 0.0) -> torch.Tensor:
    """Work-energy balance residual, [N]; see :func:`hamcheck.metrics.power_residual`."""
    q, p, tau, dt = _tensors(traj)
    h = _energy(as_hamiltonian(hamiltonian), q, p)
    h_dot = gradient(h.unsqueeze(-1), dt).squeeze(-1)
    power = (gradient(q, dt) * tau).sum(dim=2)
    mismatch = torch.mean(torch.abs(h_dot - power), dim=1)
    duration = (q.shape[1] - 1) * dt
    den = torch.where(
        _unforced(tau, unforced_atol),
        torch.mean(torch.abs(h), dim=1) / duration,
        torch.mean(torch.abs(power), dim=1),
    )
    return _nan_where_zero(mismatch, den, "power_residual")


def energy_drift(
    traj: Any, hamiltonian: Any, *, relative: bool = True, unforced_atol: float = 0.0
) -> torch.Tensor:
    """max_t |H_t - H_0| (/|H_0|) for unforced trajectories, NaN for forced ones, [N]."""
    q, p, tau, _ = _tensors(traj, need_derivative=False)
    h = _energy(as_hamiltonian(hamiltonian), q, p)
    drift = torch.amax(torch.abs(h - h[:, :1]), dim=1)
    unforced = _unforced(tau, unforced_atol)
    if relative:
        den = torch.where(unforced, torch.abs(h[:, 0]), torch.ones_like(drift))
        drift = _nan_where_zero(drift, den, "energy_drift")
    return torch.where(unforced, drift, torch.full_like(drift, float("nan")))
