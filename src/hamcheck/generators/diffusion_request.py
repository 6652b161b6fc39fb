"""What a diffusion generator checks of a request before it draws anything: the model's dof
and torques, and an observed prefix."""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.types import SampleRequest


def check_request(model: DiffusionModel, name: str, request: SampleRequest) -> None:
    """An InputError unless ``request`` has the dof and the torque count ``model`` was
    trained on (``name``: the generator, for the message)."""
    dof = model.dof
    if request.q0.shape[1] != dof:
        raise InputError(f"{name} model is for {dof} dof, the request has {request.q0.shape[1]}")
    if request.tau.shape[2] != model.arch.tau_dim:
        raise InputError(
            f"{name} model takes {model.arch.tau_dim} torques, "
            f"the request has {request.tau.shape[2]}"
        )


def known_rows(request: SampleRequest, prefix: Any) -> np.ndarray:
    """[B, P, 2d] float64 physical states of the known rows (P = 1: the initial state), from
    the request and an optional ``prefix`` = (q, p) [N, P, d] whose row 0 is (q0, p0)."""
    first = np.concatenate([request.q0, request.p0], -1)[:, None]
    if prefix is None:
        return first
    q, p = (np.asarray(a, dtype=np.float64) for a in prefix)
    want = (request.n, q.shape[1] if q.ndim == 3 else -1, request.q0.shape[1])
    if q.ndim != 3 or q.shape != want or p.shape != q.shape:
        raise InputError(f"prefix q, p must both be [N, P, d] = {want}, got {q.shape}, {p.shape}")
    if not 1 <= q.shape[1] <= request.length:
        raise InputError(f"prefix length must be in 1..{request.length}, got {q.shape[1]}")
    if not (np.isfinite(q).all() and np.isfinite(p).all()):
        raise InputError("prefix has non-finite values")
    if not (np.array_equal(q[:, 0], request.q0) and np.array_equal(p[:, 0], request.p0)):
        raise InputError("prefix row 0 must be the request's (q0, p0)")
    return np.concatenate([q, p], -1)
