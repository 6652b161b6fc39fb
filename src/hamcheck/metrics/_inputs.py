"""Input normalisation of the numpy metrics (trajectory-likes) and the checks of scale arguments.

Every public metric accepts a :class:`hamcheck.Trajectories` or anything with ``q``, ``p``,
``tau`` and ``dt`` attributes; the latter is validated by building a ``Trajectories`` from it,
so the numpy reference sees exactly the same checks whatever the caller passed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.types import Trajectories


def as_trajectories(obj: Any, name: str = "traj") -> Trajectories:
    if isinstance(obj, Trajectories):
        return obj
    missing = [a for a in ("q", "p", "tau", "dt") if not hasattr(obj, a)]
    if missing:
        raise InputError(
            f"{name} must be a hamcheck.Trajectories or have q, p, tau, dt; missing {missing}"
        )
    return Trajectories(q=obj.q, p=obj.p, tau=obj.tau, dt=obj.dt, f_arm=getattr(obj, "f_arm", None))


def as_states(obj: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(q, p) of a trajectory-like, for metrics that only compare states (no tau/dt needed)."""
    if isinstance(obj, Trajectories):
        return obj.q, obj.p
    if not (hasattr(obj, "q") and hasattr(obj, "p")):
        raise InputError(f"{name} must be a hamcheck.Trajectories or have q and p")
    q = np.asarray(obj.q, dtype=np.float64)
    p = np.asarray(obj.p, dtype=np.float64)
    if q.ndim != 3 or p.shape != q.shape:
        raise InputError(f"{name}: q and p must both be [N, T, d], got {q.shape} and {p.shape}")
    return q, p


def require_derivable(traj: Trajectories) -> None:
    """Finite differences need two samples; the residual needs one torque per coordinate."""
    if traj.length < 2:
        raise InputError("time derivatives need trajectories of at least 2 steps")
    if traj.tau.shape[2] != traj.dof:
        raise InputError(
            f"tau has {traj.tau.shape[2]} components but q has {traj.dof}: the residual "
            "r_p = dH/dq - (tau - p_dot) needs one generalised force per coordinate"
        )


def per_dim_scale(scale: Any, floor: float, dof: int, name: str) -> np.ndarray:
    """max(scale, floor) per dimension; ``None`` means 1 (the default)."""
    if not (np.isfinite(floor) and floor > 0):
        raise InputError(f"floor must be a positive finite number, got {floor}")
    s = np.ones(dof) if scale is None else np.asarray(scale, dtype=np.float64)
    if s.ndim > 1 or (s.ndim == 1 and s.shape[0] != dof):
        raise InputError(f"{name} must be a scalar or have {dof} entries, got shape {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError(f"{name} must be finite and non-negative, got {s}")
    return np.maximum(np.broadcast_to(s, (dof,)), floor)


def normalised_hamres_form(scale_q: Any, scale_p: Any) -> bool:
    """Whether ``hamres`` takes the normalised form: both scales given; eq. 18 when neither."""
    if (scale_q is None) != (scale_p is None):
        raise InputError("give both scale_q and scale_p (the normalised form) or neither (eq. 18)")
    return scale_q is not None
