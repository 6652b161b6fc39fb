"""The rollout loops on :class:`~hamcheck.nn.hnn_fused_gradient.FusedGradient`: the step
functions of :mod:`hamcheck.generators.hnn_rollout`, op for op (TorchScript-compatible), and
the two entry points :mod:`hamcheck.nn.hnn_fused` compiles, :func:`run` and :func:`grad`.

A loop's ``q_rows``, ``p_rows`` are the [n, d] rows of the [n, T, d] output, row 0 set and the
gradient's state set to it; every other row is written in place.
"""

from __future__ import annotations

import torch
from torch import Tensor

from hamcheck.nn.hnn_fused_gradient import FusedGradient, scalar


def _cast_buffer(g: FusedGradient, like: Tensor) -> Tensor | None:
    """Where the states' dtype is not the model's, a buffer for the step functions'
    ``.to(state dtype)`` of ∂H/∂q: a mixed-dtype op would cast into a temporary every step."""
    if like.dtype == g.q_mean.dtype:
        return None
    return torch.empty_like(like)


def _as_state(gq: Tensor, cast: Tensor | None) -> Tensor:  # ∂H/∂q.to(state dtype)
    if cast is None:
        return gq
    return cast.copy_(gq)


def euler(
    g: FusedGradient, q_rows: list[Tensor], p_rows: list[Tensor], mids: list[Tensor], dt: float
) -> None:
    # p' = p + dt * (tau_mid - dH/dq(q, p));  q' = q + dt * dH/dp(q, p')
    t = torch.empty_like(q_rows[0])
    cast = _cast_buffer(g, t)
    dt_t = scalar(dt, t)
    for i in range(len(q_rows) - 1):
        torch.sub(mids[i], _as_state(g.grad_q(), cast), out=t)
        t.mul_(dt_t)
        torch.add(p_rows[i], t, out=p_rows[i + 1])
        g.set_p(p_rows[i + 1])
        t.copy_(g.grad_p())  # .to(q.dtype)
        t.mul_(dt_t)
        torch.add(q_rows[i], t, out=q_rows[i + 1])
        g.set_q(q_rows[i + 1])


def leapfrog(
    g: FusedGradient,
    q_rows: list[Tensor],
    p_rows: list[Tensor],
    tau_a: list[Tensor],
    tau_b: list[Tensor],
    dt: float,
) -> None:
    # half kick at (q, p), drift at (q, p_half), half kick at (q', p_half)
    t = torch.empty_like(q_rows[0])
    cast = _cast_buffer(g, t)
    p_half = torch.empty_like(p_rows[0])
    h = scalar(0.5 * dt, t)
    dt_t = scalar(dt, t)
    for i in range(len(q_rows) - 1):
        torch.sub(tau_a[i], _as_state(g.grad_q(), cast), out=t)
        t.mul_(h)
        torch.add(p_rows[i], t, out=p_half)
        g.set_p(p_half)
        t.copy_(g.grad_p())
        t.mul_(dt_t)
        torch.add(q_rows[i], t, out=q_rows[i + 1])
        g.set_q(q_rows[i + 1])
        torch.sub(tau_b[i], _as_state(g.grad_q(), cast), out=t)
        t.mul_(h)
        torch.add(p_half, t, out=p_rows[i + 1])
        g.set_p(p_rows[i + 1])


def _rk4_k(g: FusedGradient, kq: Tensor, kp: Tensor, tau: Tensor, cast: Tensor | None) -> None:
    # k = (dH/dp, tau - dH/dq) at the current state
    gq, gp = g.grad_qp()
    kq.copy_(gp)  # .to(q.dtype)
    torch.sub(tau, _as_state(gq, cast), out=kp)


def _rk4_stage(
    g: FusedGradient,
    kq: Tensor,
    kp: Tensor,
    c: Tensor,
    q: Tensor,
    p: Tensor,
    sq: Tensor,
    sp: Tensor,
) -> None:
    # the state (q + c * kq, p + c * kp); c a 0-dim tensor of the step's Python float
    torch.mul(kq, c, out=sq)
    sq.add_(q)
    torch.mul(kp, c, out=sp)
    sp.add_(p)
    g.set_state(sq, sp)


def _rk4_combine(k: list[Tensor], x: Tensor, sixth: Tensor, out: Tensor) -> None:
    # x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), k overwritten (k + k = 2 * k exactly)
    k[1].add_(k[1])
    k[0].add_(k[1])
    k[2].add_(k[2])
    k[0].add_(k[2])
    k[0].add_(k[3])
    k[0].mul_(sixth)
    torch.add(x, k[0], out=out)


def rk4(
    g: FusedGradient,
    q_rows: list[Tensor],
    p_rows: list[Tensor],
    tau_a: list[Tensor],
    mids: list[Tensor],
    tau_b: list[Tensor],
    dt: float,
) -> None:
    like = q_rows[0]
    cast = _cast_buffer(g, like)
    h = scalar(0.5 * dt, like)
    dt_t = scalar(dt, like)
    sixth = scalar(dt / 6, like)
    kq = [torch.empty_like(like) for _ in range(4)]  # k_j[0] = dH/dp
    kp = [torch.empty_like(like) for _ in range(4)]  # k_j[1] = tau - dH/dq
    sq = torch.empty_like(like)  # a stage's state
    sp = torch.empty_like(like)
    for i in range(len(q_rows) - 1):
        q = q_rows[i]
        p = p_rows[i]
        _rk4_k(g, kq[0], kp[0], tau_a[i], cast)
        _rk4_stage(g, kq[0], kp[0], h, q, p, sq, sp)
        _rk4_k(g, kq[1], kp[1], mids[i], cast)
        _rk4_stage(g, kq[1], kp[1], h, q, p, sq, sp)
        _rk4_k(g, kq[2], kp[2], mids[i], cast)
        _rk4_stage(g, kq[2], kp[2], dt_t, q, p, sq, sp)
        _rk4_k(g, kq[3], kp[3], tau_b[i], cast)
        _rk4_combine(kq, q, sixth, q_rows[i + 1])
        _rk4_combine(kp, p, sixth, p_rows[i + 1])
        g.set_state(q_rows[i + 1], p_rows[i + 1])


def run(
    k_w: list[Tensor],
    k_b: list[Tensor],
    v_w: list[Tensor],
    v_b: list[Tensor],
    norm: list[Tensor],
    below: Tensor,
    quadratic: bool,
    trig: bool,
    eps: float,
    integrator: str,
    q_rows: list[Tensor],
    p_rows: list[Tensor],
    tau_a: list[Tensor],
    mids: list[Tensor],
    tau_b: list[Tensor],
    dt: float,
) -> None:
    """A rollout from (q_rows[0], p_rows[0]) into the other rows."""
    g = FusedGradient(k_w, k_b, v_w, v_b, norm, below, q_rows[0].shape[0], quadratic, trig, eps)
    g.set_state(q_rows[0], p_rows[0])
    if integrator == "leapfrog":
        leapfrog(g, q_rows, p_rows, tau_a, tau_b, dt)
    elif integrator == "rk4":
        rk4(g, q_rows, p_rows, tau_a, mids, tau_b, dt)
    else:
        euler(g, q_rows, p_rows, mids, dt)


def grad(
    k_w: list[Tensor],
    k_b: list[Tensor],
    v_w: list[Tensor],
    v_b: list[Tensor],
    norm: list[Tensor],
    below: Tensor,
    quadratic: bool,
    trig: bool,
    eps: float,
    q: Tensor,
    p: Tensor,
) -> tuple[Tensor, Tensor]:
    """(∂H/∂q, ∂H/∂p) at q, p [n, d] as new tensors."""
    g = FusedGradient(k_w, k_b, v_w, v_b, norm, below, q.shape[0], quadratic, trig, eps)
    g.set_state(q, p)
    gq, gp = g.grad_qp()
    return gq.clone(), gp.clone()
