"""∂H of a per-state JAX function by ``jax.grad`` under ``vmap`` and ``jit``: the one part of
the JAX backend that the formulas cannot share (torch takes ∂H by autograd of a batched
function, numpy is given it)."""

from __future__ import annotations

import weakref
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hamcheck.errors import InputError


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


_WRAPPED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def wrapped(fn: Any) -> JaxHamiltonian:
    """One JaxHamiltonian per function, so repeated metric calls reuse its compiled jit."""
    try:
        return _WRAPPED.setdefault(fn, JaxHamiltonian(fn))
    except TypeError:  # not weak-referenceable
        return JaxHamiltonian(fn)
