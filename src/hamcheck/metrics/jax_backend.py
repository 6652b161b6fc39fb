"""The metrics on JAX arrays (jit- and grad-compatible), plus :class:`JaxHamiltonian`.

Same definitions, names and keyword arguments as the numpy reference; results are [N] arrays.
Trajectories: anything with ``q``, ``p``, ``tau`` [N, T, d] arrays and a float ``dt``
(:class:`JaxTrajectories` is a ready-made container). Precision follows JAX: enable float64
with ``jax.config.update("jax_enable_x64", True)`` for reference-grade numbers (this module
does not change global configuration).

A JAX Hamiltonian is an object with ``grad`` (and ``energy``) returning JAX arrays, a
:class:`hamcheck.metrics.QuadraticHamiltonian` (converted), or a plain function
``fn(q [d], p [d]) -> scalar`` for ONE state, wrapped in :class:`JaxHamiltonian` (which vmaps
it over the leading axes). Note the difference from the torch backend, whose callables are
batched: JAX idiom is a per-state function plus ``vmap``.

Inside ``jax.jit`` the NaN warnings of nmse and the energy checks are skipped (values are not
concrete there); the NaNs themselves are still returned.
"""

from __future__ import annotations

import warnings
import weakref
from typing import Any, NamedTuple

try:
    import jax
    import jax.numpy as jnp
except ImportError as exc:  # pragma: no cover - exercised in a subprocess test
    raise ImportError(
        "hamcheck.metrics.jax_backend needs JAX: pip install 'hamcheck[jax]'"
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
    "JaxHamiltonian",
    "JaxQuadratic",
    "JaxTrajectories",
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


class JaxTrajectories(NamedTuple):
    q: Any
    p: Any
    tau: Any
    dt: float


# ---------------------------------------------------------------- Hamiltonians


class JaxHamiltonian:
    """Wraps a user's ``fn(q, p) -> scalar`` (one state, q and p of shape [d]).

    ``energy`` and ``grad`` accept any leading axes [..., d]: the function is vmapped over the
    flattened leading axes, ∂H comes from ``jax.grad``, both jitted. On numpy input the
    computation runs in float64 (``jax.enable_x64`` locally) and numpy arrays come back, so
    a JaxHamiltonian plugs straight into the numpy reference metrics. On JAX input the result
    is a JAX array in the input's precision, differentiable and traceable.
    """

    def __init__(self, fn):
        self.fn = fn
        self._energy = jax.jit(jax.vmap(fn))
        self._grad = jax.jit(jax.vmap(jax.grad(fn, argnums=(0, 1))))

    def _apply(self, f, q, p):
        numpy_in = isinstance(q, np.ndarray | float | list) and not isinstance(q, jax.Array)
        if numpy_in:
            with jax.enable_x64(True):
                out = self._flat(f, jnp.asarray(q, jnp.float64), jnp.asarray(p, jnp.float64))
                return jax.tree_util.tree_map(np.asarray, out)
        return self._flat(f, jnp.asarray(q), jnp.asarray(p))

    @staticmethod
    def _flat(f, q, p):
        if q.shape != p.shape or q.ndim < 1:
            raise InputError(f"q {q.shape} and p {p.shape} must both be [..., d]")
        lead = q.shape[:-1]
        out = f(q.reshape(-1, q.shape[-1]), p.reshape(-1, p.shape[-1]))
        return jax.tree_util.tree_map(lambda a: a.reshape(lead + a.shape[1:]), out)

    def energy(self, q, p):
        return self._apply(self._energy, q, p)

    def grad(self, q, p):
        return tuple(self._apply(self._grad, q, p))


class JaxQuadratic:
    """H = ½ pᵀM⁻¹p + ½ qᵀKq on JAX arrays (the JAX twin of QuadraticHamiltonian)."""

    def __init__(self, inv_mass: Any, stiffness: Any):
        self.inv_mass = np.asarray(inv_mass, dtype=np.float64)
        self.stiffness = np.asarray(stiffness, dtype=np.float64)

    def energy(self, q, p):
        a, k = jnp.asarray(self.inv_mass, q.dtype), jnp.asarray(self.stiffness, q.dtype)
        return 0.5 * jnp.einsum("...i,ij,...j->...", p, a, p) + 0.5 * jnp.einsum(
            "...i,ij,...j->...", q, k, q
        )

    def grad(self, q, p):
        return q @ jnp.asarray(self.stiffness, q.dtype), p @ jnp.asarray(self.inv_mass, q.dtype)


_WRAPPED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def as_hamiltonian(hamiltonian: Any):
    """The JAX Hamiltonian the metrics use for ``hamiltonian`` (see the module docstring)."""
    if isinstance(hamiltonian, QuadraticHamiltonian):
        return JaxQuadratic(hamiltonian.inv_mass, hamiltonian.stiffness)
    if hasattr(hamiltonian, "grad"):
        return hamiltonian
    if callable(hamiltonian):
        # one wrapper per function, so repeated metric calls reuse its compiled jit
        try:
            return _WRAPPED.setdefault(hamiltonian, JaxHamiltonian(hamiltonian))
        except TypeError:  # not weak-referenceable
            return JaxHamiltonian(hamiltonian)
    raise InputError(f"{hamiltonian!r} is neither a Hamiltonian (grad/energy) nor callable")


def _grad(hamiltonian, q, p):
    dq, dp = hamiltonian.grad(q, p)
    dq, dp = jnp.asarray(dq), jnp.asarray(dp)
    if dq.shape != q.shape or dp.shape != q.shape:
        raise InputError(f"hamiltonian.grad returned shapes {dq.shape}, {dp.shape}; want {q.shape}")
    return dq, dp


def _energy(hamiltonian, q, p):
    e = jnp.asarray(hamiltonian.energy(q, p))
    if e.shape != q.shape[:2]:
        raise InputError(f"hamiltonian.energy returned shape {e.shape}; want {q.shape[:2]}")
    return e


# ---------------------------------------------------------------- numerics


def gradient(x, dt: float):
    """numpy.gradient(x, dt, axis=1) (edge_order=1): central inside, one-sided at the ends."""
    first = (x[:, 1:2] - x[:, 0:1]) / dt
    inner = (x[:, 2:] - x[:, :-2]) / (2.0 * dt)
    last = (x[:, -1:] - x[:, -2:-1]) / dt
    return jnp.concatenate([first, inner, last], axis=1)


def gaussian_filter1d(x, sigma: float):
    """scipy.ndimage.gaussian_filter1d(x, sigma, axis=1, mode="nearest"); sigma 0 = identity."""
    if sigma == 0:
        return x
    w = gaussian_weights(sigma)
    radius = (w.size - 1) // 2
    length = x.shape[1]
    padded = jnp.take(x, jnp.asarray(nearest_pad_index(length, radius)), axis=1)
    weights = jnp.asarray(w, x.dtype)
    out = weights[0] * padded[:, 0:length]
    for k in range(1, w.size):
        out = out + weights[k] * padded[:, k : k + length]
    return out


def median(x, axis: int = 1):
    """numpy's median (mean of the two middles for an even count), via a sort."""
    s = jnp.sort(x, axis=axis)
    n = x.shape[axis]
    upper = jnp.take(s, n // 2, axis=axis)
    if n % 2:
        return upper
    return 0.5 * (jnp.take(s, n // 2 - 1, axis=axis) + upper)


def pseudo_huber(x, delta: float):
    """δ²(√(1+(x/δ)²) - 1) as x²/(√(1+(x/δ)²) + 1): no cancellation for tiny residuals."""
    return x * x / (jnp.sqrt(1.0 + (x / delta) ** 2) + 1.0)


# ---------------------------------------------------------------- inputs


def _arrays(traj: Any, need_tau: bool = True, need_derivative: bool = True):
    for a in ("q", "p") + (("tau", "dt") if need_tau else ()):
        if not hasattr(traj, a):
            raise InputError(f"a trajectory needs attribute {a!r} (q, p, tau, dt)")
    q = jnp.asarray(traj.q)
    p = jnp.asarray(traj.p, q.dtype)
    if not need_tau:
        check_block_shapes(q.shape, p.shape, None, False)
        return q, p
    tau = jnp.asarray(traj.tau, q.dtype)
    check_block_shapes(q.shape, p.shape, tau.shape, need_derivative)
    f_arm = getattr(traj, "f_arm", None)  # the arm's own force (port-Hamiltonian form)
    if f_arm is not None:
        tau = tau + jnp.asarray(f_arm, q.dtype)
    dt = float(traj.dt)
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a positive finite number of seconds, got {dt}")
    return q, p, tau, dt


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _scale(scale, floor, like):
    if isinstance(scale, jax.Array):  # may be traced (learned scales): keep it differentiable
        return jnp.broadcast_to(jnp.maximum(scale.astype(like.dtype), floor), like.shape[-1:])
    return jnp.asarray(per_dim_scale(scale, floor, like.shape[-1], "scale"), like.dtype)


# ---------------------------------------------------------------- metrics


def _pair(pred, ref):
    pq, pp = _arrays(pred, need_tau=False)
    rq, rp = _arrays(ref, need_tau=False)
    if pq.shape != rq.shape:
        raise InputError(f"pred has shape {pq.shape} but ref has shape {rq.shape}")
    return {"q": (pq, rq), "p": (pp, rp)}


def rmse(pred: Any, ref: Any) -> dict:
    """Per-dimension RMSE over time, mean over the block's dimensions: {"q": [N], "p": [N]}."""
    return {
        b: jnp.sqrt(jnp.mean((x - xr) ** 2, axis=1)).mean(axis=1)
        for b, (x, xr) in _pair(pred, ref).items()
    }


def nmse(
    pred: Any,
    ref: Any,
    *,
    min_variance: float = MIN_REFERENCE_VARIANCE,
    with_mask: bool = False,
    normalise: str = "reference",
) -> dict:
    """mean over used dims of MSE_t / Var_t(ref) (population variance); see the numpy nmse.

    ``normalise="generated"`` divides by Var_t(pred) instead (the paper authors' NMSE).
    """
    check_normalise(normalise)
    out = {}
    for b, (x, xr) in _pair(pred, ref).items():
        v = xr if normalise == "reference" else x
        mse = jnp.mean((x - xr) ** 2, axis=1)
        var = jnp.mean((v - v.mean(axis=1, keepdims=True)) ** 2, axis=1)
        used = var >= min_variance
        ratio = jnp.where(used, mse / jnp.where(used, var, 1.0), 0.0)
        count = used.sum(axis=1)
        value = jnp.where(count > 0, ratio.sum(axis=1) / jnp.maximum(count, 1), jnp.nan)
        if _concrete(count) and bool((count == 0).any()):
            rows = np.flatnonzero(np.asarray(count) == 0)[:10].tolist()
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


def hamres(traj: Any, hamiltonian: Any, *, scale_q: Any = None, scale_p: Any = None):
    """mean_t ‖r_q‖² + ‖r_p‖² (eq. 18), [N]; with both scales the paper authors' normalised
    mean_{t,j} (r_q/σ_q)² + mean_{t,j} (r_p/σ_p)². See :func:`hamcheck.metrics.hamres`."""
    normalised = normalised_hamres_form(scale_q, scale_p)
    q, p, tau, dt = _arrays(traj)
    r_q, r_p = _residuals(q, p, tau, dt, as_hamiltonian(hamiltonian))
    if not normalised:
        return jnp.mean((r_q**2).sum(axis=2) + (r_p**2).sum(axis=2), axis=1)
    sq, sp = _scale(scale_q, MIN_SCALE, q), _scale(scale_p, MIN_SCALE, q)
    return jnp.mean((r_q / sq) ** 2, axis=(1, 2)) + jnp.mean((r_p / sp) ** 2, axis=(1, 2))


def hamres_robust(
    traj: Any,
    hamiltonian: Any,
    *,
    scale_q: Any = None,
    scale_p: Any = None,
    smooth_sigma: float = SMOOTH_SIGMA,
    delta: float = DELTA,
    floor: float = FLOOR,
):
    """Robust HamRes (Appendix C), [N]; see :func:`hamcheck.metrics.hamres_robust`."""
    check_sigma_delta(smooth_sigma, delta)
    q, p, tau, dt = _arrays(traj)
    sq, sp = _scale(scale_q, floor, q), _scale(scale_p, floor, q)
    q, p = gaussian_filter1d(q, smooth_sigma), gaussian_filter1d(p, smooth_sigma)
    r_q, r_p = _residuals(q, p, tau, dt, as_hamiltonian(hamiltonian))
    e = pseudo_huber(r_q / sq, delta).mean(axis=2) + pseudo_huber(r_p / sp, delta).mean(axis=2)
    return median(e, axis=1)


def _unforced(tau, atol):
    return jnp.all(jnp.abs(tau) <= atol, axis=(1, 2))


def _nan_where_zero(num, den, what):
    zero = den == 0
    if _concrete(zero) and bool(zero.any()):
        warnings.warn(
            f"{what} is NaN for trajectories {np.flatnonzero(np.asarray(zero))[:10].tolist()}: "
            "its normaliser is zero",
            UndefinedNormalisationWarning,
            stacklevel=3,
        )
    return jnp.where(zero, jnp.nan, num / jnp.where(zero, 1.0, den))


def power_residual(traj: Any, hamiltonian: Any, *, unforced_atol: float = 0.0):
    """Work-energy balance residual, [N]; see :func:`hamcheck.metrics.power_residual`."""
    q, p, tau, dt = _arrays(traj)
    h = _energy(as_hamiltonian(hamiltonian), q, p)
    h_dot = gradient(h[..., None], dt)[..., 0]
    power = (gradient(q, dt) * tau).sum(axis=2)
    mismatch = jnp.mean(jnp.abs(h_dot - power), axis=1)
    duration = (q.shape[1] - 1) * dt
    den = jnp.where(
        _unforced(tau, unforced_atol),
        jnp.mean(jnp.abs(h), axis=1) / duration,
        jnp.mean(jnp.abs(power), axis=1),
    )
    return _nan_where_zero(mismatch, den, "power_residual")


def energy_drift(traj: Any, hamiltonian: Any, *, relative: bool = True, unforced_atol: float = 0.0):
    """max_t |H_t - H_0| (/|H_0|) for unforced trajectories, NaN for forced ones, [N]."""
    q, p, tau, _ = _arrays(traj, need_derivative=False)
    h = _energy(as_hamiltonian(hamiltonian), q, p)
    drift = jnp.max(jnp.abs(h - h[:, :1]), axis=1)
    unforced = _unforced(tau, unforced_atol)
    if relative:
        drift = _nan_where_zero(drift, jnp.where(unforced, jnp.abs(h[:, 0]), 1.0), "energy_drift")
    return jnp.where(unforced, drift, jnp.nan)
