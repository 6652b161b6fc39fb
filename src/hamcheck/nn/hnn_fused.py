"""∂H/∂q and ∂H/∂p of a :class:`~hamcheck.nn.hnn.SeparableHNN` without autograd, and the
rollout loops built on them.

Autograd rebuilds a graph of a few dozen nodes for every gradient, which at batch 1 costs far
more than the arithmetic of networks of some ten thousand parameters. Here each CELU MLP runs
forward and then its analytic backward to the input, for
y = W_L celu(W_{L-1} ... celu(W_1 x + b_1) ...) + b_L:

    g_L = s W_L,   g_{k-1} = W_kᵀ (celu'(z_k) ⊙ g_k),   ∂y/∂x = g_0

(s the energy scale, z_k the pre-activations), with the "quadratic" kinetic energy's
K = ½ |Lᵀ ẑ_p|² differentiated by hand in front of its MLP. Every step calls the ATen kernel
that autograd's backward of that step calls (``addmm``/``mm``, ``elu_backward``,
``softplus_backward``, the same products and sums in the same order), so the gradients, and
the trajectories of :func:`hamcheck.generators.hnn_rollout.rollout`, are bit-for-bit those of
:func:`~hamcheck.nn.hnn.hamiltonian_grad` (tests/test_hnn_rollout.py checks it in float32 and
float64). All intermediate tensors are buffers allocated once per rollout and written with
``out=`` and in-place ops, under ``torch.inference_mode()``; the states go straight into the
rows of the [N, T, d] output.

:class:`_FusedCore` keeps the normalised state it was last given and caches what depends on
q alone (the potential's gradient; for "quadratic", the factor L(q) and its network's
activations), so a step that changes only p pays for K alone. Only the kinetic forms "mlp"
and "quadratic" are fused (:func:`fused_model`); the rollout falls back to autograd for
anything else ("mass" needs a triangular solve's backward; "trig" position features, the chain
rule through sin and cos).

**Two routes, one source.** :func:`_run` and :func:`_grad` (and the class) are written in the
subset of Python that TorchScript compiles. The "torchscript" route compiles them once per
process (``torch.jit.script``, about 0.13 s) and runs them unoptimised
(``torch.jit.optimized_execution(False)``: no profiling pass, no fusion, the very same ATen
calls) in TorchScript's interpreter, which dispatches an op for about half the Python
interpreter's cost: at batch 1 a symplectic-Euler step takes about 0.065 ms there against
0.11 ms for the same code run by Python (docs/hnn.md, "hnn-rollout"). TorchScript is
deprecated in recent torch; where it is missing or fails to compile, the same functions run
as Python (the "eager" route), with the same results.
"""

from __future__ import annotations

import contextlib
import warnings
from typing import Any

import torch
from torch import Tensor, nn

from hamcheck.nn.hnn import CholeskyKinetic, HNNHamiltonian, SeparableHNN

FUSED_KINETIC = ("mlp", "quadratic")
ROUTES = ("torchscript", "eager")

# The overloads themselves: ``torch.ops.aten.elu_backward(...)`` resolves its overload on every
# call (about 7 µs against 2.6 µs). TorchScript resolves the packet once, at compile time.
_elu_backward = torch.ops.aten.elu_backward.grad_input
_softplus_backward = torch.ops.aten.softplus_backward.grad_input


def _plain_mlp(seq: Any) -> bool:
    """Linear, CELU(1), ..., Linear: what :func:`hamcheck.nn.hnn._mlp` builds."""
    if not isinstance(seq, nn.Sequential) or len(seq) % 2 != 1:
        return False
    for i, mod in enumerate(seq):
        if i % 2 == 0 and type(mod) is not nn.Linear:
            return False
        if i % 2 == 1 and (type(mod) is not nn.CELU or float(mod.alpha) != 1.0):
            return False
    return True


def fused_model(hamiltonian: Any) -> SeparableHNN | None:
    """The :class:`SeparableHNN` behind ``hamiltonian`` (the model itself or an
    :class:`HNNHamiltonian`) when the fused gradient computes its gradient, else None."""
    model = hamiltonian.model if isinstance(hamiltonian, HNNHamiltonian) else hamiltonian
    if type(model) is not SeparableHNN or model.arch.kinetic not in FUSED_KINETIC:
        return None
    if model.arch.features != "normalised":  # the backward below starts at ẑ_q
        return None
    net = model.kinetic.net if isinstance(model.kinetic, CholeskyKinetic) else model.kinetic
    if not (_plain_mlp(net) and _plain_mlp(model.potential)):
        return None
    return model


def _scalar(x: float, like: Tensor) -> Tensor:
    """A Python float as a 0-dim tensor of ``like``'s dtype, rounded as an op on ``like``
    rounds the number: ops given a Python number wrap it into a new tensor on every call (an
    allocation per step), and a 0-dim tensor of another dtype is cast on every call."""
    return torch.full([], x, dtype=like.dtype, device=like.device)


# Long because TorchScript compiles one class: the buffers and both rollout loops must share
# it to run without Python between steps.
class _FusedCore:
    """Buffers, gradients and rollout loops for ``n`` states (TorchScript-compatible).

    ``k_w``, ``k_b`` / ``v_w``, ``v_b``: weights and biases of the kinetic (for "quadratic",
    its Cholesky network) and potential MLPs, output layer last; ``norm``: q_mean, q_std,
    p_mean, p_std, energy_scale; ``state``: a tensor of the rollout states' dtype.
    """

    def __init__(
        self,
        k_w: list[Tensor],
        k_b: list[Tensor],
        v_w: list[Tensor],
        v_b: list[Tensor],
        norm: list[Tensor],
        below: Tensor,
        n: int,
        quadratic: bool,
        eps: float,
        state: Tensor,
    ) -> None:
        q_mean = norm[0]
        d = q_mean.shape[0]
        m = d * (d + 1) // 2
        self.quadratic = quadratic
        self.q_mean = q_mean
        self.q_std = norm[1]
        self.p_mean = norm[2]
        self.p_std = norm[3]
        # dH/d(K + V) = s for every state: the [n, 1] gradient autograd feeds each network
        self.s = torch.ones([n, 1], dtype=q_mean.dtype, device=q_mean.device) * norm[4]
        self.k_w = k_w[:-1]
        self.k_wt = [w.t() for w in self.k_w]
        self.k_b = k_b[:-1]
        self.k_z = [w.new_empty([n, w.shape[0]]) for w in self.k_w]
        self.k_h = [w.new_empty([n, w.shape[0]]) for w in self.k_w]
        self.k_gz = [w.new_empty([n, w.shape[0]]) for w in self.k_w]
        self.k_gin = [w.new_empty([n, w.shape[1]]) for w in self.k_w]
        self.v_w = v_w[:-1]
        self.v_wt = [w.t() for w in self.v_w]
        self.v_b = v_b[:-1]
        self.v_z = [w.new_empty([n, w.shape[0]]) for w in self.v_w]
        self.v_h = [w.new_empty([n, w.shape[0]]) for w in self.v_w]
        self.v_gz = [w.new_empty([n, w.shape[0]]) for w in self.v_w]
        self.v_gin = [w.new_empty([n, w.shape[1]]) for w in self.v_w]
        # d(sV)/d(last hidden) = s W_out: autograd's mm of the [n, 1] gradient with W_out
        self.v_top = torch.mm(self.s, v_w[-1])
        # "mlp": d(sK)/d(last hidden); unused by "quadratic"
        self.k_top = self.s.new_empty([0]) if quadratic else torch.mm(self.s, k_w[-1])
        self.k_out_w = k_w[-1]  # "quadratic": the Cholesky network's output layer
        self.k_out_wt = k_w[-1].t()
        self.k_out_b = k_b[-1]
        new = q_mean.new_empty
        self.zq = new([n, d])
        self.gq = new([n, d])
        self.gp = new([n, d])
        self.gv = self.v_gin[0]  # d(sV)/dẑ_q, written by the potential's backward
        self.v_ok = False  # self.gv is that of the current q
        # "mlp": the kinetic network's input [ẑ_p, ẑ_q] and d(sK)/d[ẑ_p, ẑ_q]
        self.x = new([n, 2 * d])
        self.x_p = self.x.narrow(1, 0, d)
        self.x_q = self.x.narrow(1, d, d)
        self.gx_p = self.k_gin[0].narrow(1, 0, d)
        self.gx_q = self.k_gin[0].narrow(1, d, d) if not quadratic else self.gx_p
        # "quadratic": ẑ_p = p / p_std, L [n, d, d], u = Lᵀ ẑ_p and their gradients
        self.below = below  # flat indices of L's entries below the diagonal
        self.zp = new([n, d])
        self.zp_col = self.zp.unsqueeze(-1)  # [n, d, 1]
        self.out = new([n, m])
        self.out_diag = self.out.narrow(1, 0, d)
        self.out_below = self.out.narrow(1, d, m - d)
        self.sp = new([n, d])
        self.lower = torch.zeros([n, d, d], dtype=q_mean.dtype, device=q_mean.device)
        self.lower_flat = self.lower.view([n, d * d])
        self.diag = self.lower.diagonal(0, -2, -1)
        self.prod = new([n, d, d])
        self.u = new([n, d])
        self.gu = new([n, d])
        self.gu_row = self.gu.unsqueeze(-2)  # [n, 1, d]
        self.gl = new([n, d, d])
        self.gl_flat = self.gl.view([n, d * d])
        self.gl_diag = self.gl.diagonal(0, -2, -1)
        self.gout = new([n, m])
        self.gout_diag = self.gout.narrow(1, 0, d)
        self.gout_below = self.gout.narrow(1, d, m - d)
        self.gh_top = new([n, k_w[-1].shape[1]])
        self.l_ok = False  # L (and its network's activations) are those of the current q
        # the step functions' ``.to(state dtype)`` of ∂H/∂q, into a buffer: a mixed-dtype op
        # would cast into a temporary at every step
        self.same_dtype = state.dtype == q_mean.dtype
        self.gq_s = state.new_empty([n, d])
        self.eps_t = _scalar(eps, q_mean)

    # -- state ------------------------------------------------------------------------------
    def set_q(self, q: Tensor) -> None:
        """Positions q [n, d] (physical, any float dtype): ẑ_q = (q - mean) / std."""
        self.zq.copy_(q)
        self.zq.sub_(self.q_mean)
        self.zq.div_(self.q_std)
        if not self.quadratic:
            self.x_q.copy_(self.zq)
        self.v_ok = False
        self.l_ok = False

    def set_p(self, p: Tensor) -> None:
        """Momenta p [n, d]: ẑ_p = (p - mean) / std, or p / std ("quadratic")."""
        if self.quadratic:
            self.zp.copy_(p)
            self.zp.div_(self.p_std)
        else:
            self.x_p.copy_(p)
            self.x_p.sub_(self.p_mean)
            self.x_p.div_(self.p_std)

    def set_state(self, q: Tensor, p: Tensor) -> None:
        self.set_q(q)
        self.set_p(p)

    # -- networks ---------------------------------------------------------------------------
    def _forward(
        self, x: Tensor, wt: list[Tensor], b: list[Tensor], z: list[Tensor], h: list[Tensor]
    ) -> Tensor:
        """Hidden activations from input ``x``; returns the last one."""
        act = x
        for k in range(len(wt)):
            torch.addmm(b[k], act, wt[k], out=z[k])  # = F.linear(act, W, b)
            torch._C._nn.elu(z[k], 1.0, 1.0, 1.0, out=h[k])  # = celu(z), alpha 1
            act = h[k]
        return act

    def _backward(
        self, g: Tensor, w: list[Tensor], z: list[Tensor], gz: list[Tensor], gin: list[Tensor]
    ) -> Tensor:
        """dL/dinput from dL/d(last hidden activation) ``g``."""
        for k in range(len(w) - 1, -1, -1):
            if torch.jit.is_scripting():
                torch.ops.aten.elu_backward(g, 1.0, 1, 1.0, False, z[k], grad_input=gz[k])
            else:
                _elu_backward(g, 1.0, 1, 1.0, False, z[k], grad_input=gz[k])  # celu'(z) ⊙ g
            torch.mm(gz[k], w[k], out=gin[k])
            g = gin[k]
        return g

    def _grad_v(self) -> Tensor:
        """d(sV)/dẑ_q at the current q (cached until the next :meth:`set_q`)."""
        if not self.v_ok:
            self._forward(self.zq, self.v_wt, self.v_b, self.v_z, self.v_h)
            self._backward(self.v_top, self.v_w, self.v_z, self.v_gz, self.v_gin)
            self.v_ok = True
        return self.gv

    def _kinetic_mlp(self) -> None:
        """d(sK)/d[ẑ_p, ẑ_q] into self.gx_p, self.gx_q ("mlp")."""
        self._forward(self.x, self.k_wt, self.k_b, self.k_z, self.k_h)
        self._backward(self.k_top, self.k_w, self.k_z, self.k_gz, self.k_gin)

    def _factor(self) -> None:
        """L(ẑ_q) into self.lower, as CholeskyKinetic.factor builds it (cached per q)."""
        if self.l_ok:
            return
        h = self._forward(self.zq, self.k_wt, self.k_b, self.k_z, self.k_h)
        torch.addmm(self.k_out_b, h, self.k_out_wt, out=self.out)
        torch._C._nn.softplus(self.out_diag, 1.0, 20.0, out=self.sp)
        torch.add(self.sp, self.eps_t, out=self.diag)
        self.lower_flat.index_copy_(1, self.below, self.out_below)
        self.l_ok = True

    def _quadratic_u(self) -> None:
        """u = Lᵀ ẑ_p and d(sK)/du = s u (K = ½ |u|²)."""
        self._factor()
        torch.mul(self.lower, self.zp_col, out=self.prod)
        torch.sum(self.prod, -2, out=self.u)
        torch.mul(self.u, self.s, out=self.gu)

    def _quadratic_grad_p(self) -> Tensor:
        # d(sK)/dẑ_p = L (s u), then / p_std (ẑ_p = p / p_std)
        torch.mul(self.gu_row, self.lower, out=self.prod)
        torch.sum(self.prod, -1, out=self.gp)
        return self.gp.div_(self.p_std)

    def _quadratic_grad_zq(self) -> Tensor:
        # d(sK)/dL_ij = (s u_j) ẑ_p,i on and below the diagonal, then back through softplus +
        # eps (diagonal), the scatter (below) and the network
        torch.mul(self.gu_row, self.zp_col, out=self.gl)
        if torch.jit.is_scripting():
            torch.ops.aten.softplus_backward(
                self.gl_diag, self.out_diag, 1, 20, grad_input=self.gout_diag
            )
        else:
            _softplus_backward(self.gl_diag, self.out_diag, 1, 20, grad_input=self.gout_diag)
        torch.index_select(self.gl_flat, 1, self.below, out=self.gout_below)
        torch.mm(self.gout, self.k_out_w, out=self.gh_top)
        return self._backward(self.gh_top, self.k_w, self.k_z, self.k_gz, self.k_gin)

    # -- gradients (model dtype; internal buffers, overwritten by the next call) ------------
    def grad_q(self) -> Tensor:
        """∂H/∂q [n, d] at the current state."""
        if self.quadratic:
            self._quadratic_u()
            gk = self._quadratic_grad_zq()
        else:
            self._kinetic_mlp()
            gk = self.gx_q
        torch.add(gk, self._grad_v(), out=self.gq)
        return self.gq.div_(self.q_std)

    def grad_p(self) -> Tensor:
        """∂H/∂p [n, d] at the current state."""
        if self.quadratic:
            self._quadratic_u()
            return self._quadratic_grad_p()
        self._kinetic_mlp()
        return torch.div(self.gx_p, self.p_std, out=self.gp)

    def grad_qp(self) -> tuple[Tensor, Tensor]:
        """(∂H/∂q, ∂H/∂p) at the current state, one pass through each network."""
        if self.quadratic:
            self._quadratic_u()
            self._quadratic_grad_p()
            gk = self._quadratic_grad_zq()
        else:
            self._kinetic_mlp()
            torch.div(self.gx_p, self.p_std, out=self.gp)
            gk = self.gx_q
        torch.add(gk, self._grad_v(), out=self.gq)
        self.gq.div_(self.q_std)
        return self.gq, self.gp

    def _as_state(self, gq: Tensor) -> Tensor:  # ∂H/∂q.to(state dtype), as the steps cast it
        if self.same_dtype:
            return gq
        return self.gq_s.copy_(gq)

    # -- rollout loops: the step functions of hamcheck.generators.hnn_rollout, op for op ---
    # q_rows, p_rows: the [n, d] rows of the [n, T, d] output, row 0 set; the state set to it.
    def euler(self, q_rows: list[Tensor], p_rows: list[Tensor], mids: list[Tensor], dt: float):
        # p' = p + dt * (tau_mid - dH/dq(q, p));  q' = q + dt * dH/dp(q, p')
        t = torch.empty_like(q_rows[0])
        dt_t = _scalar(dt, t)
        for i in range(len(q_rows) - 1):
            torch.sub(mids[i], self._as_state(self.grad_q()), out=t)
            t.mul_(dt_t)
            torch.add(p_rows[i], t, out=p_rows[i + 1])
            self.set_p(p_rows[i + 1])
            t.copy_(self.grad_p())  # .to(q.dtype)
            t.mul_(dt_t)
            torch.add(q_rows[i], t, out=q_rows[i + 1])
            self.set_q(q_rows[i + 1])

    def leapfrog(
        self,
        q_rows: list[Tensor],
        p_rows: list[Tensor],
        tau_a: list[Tensor],
        tau_b: list[Tensor],
        dt: float,
    ):
        # half kick at (q, p), drift at (q, p_half), half kick at (q', p_half)
        t = torch.empty_like(q_rows[0])
        p_half = torch.empty_like(p_rows[0])
        h = _scalar(0.5 * dt, t)
        dt_t = _scalar(dt, t)
        for i in range(len(q_rows) - 1):
            torch.sub(tau_a[i], self._as_state(self.grad_q()), out=t)
            t.mul_(h)
            torch.add(p_rows[i], t, out=p_half)
            self.set_p(p_half)
            t.copy_(self.grad_p())
            t.mul_(dt_t)
            torch.add(q_rows[i], t, out=q_rows[i + 1])
            self.set_q(q_rows[i + 1])
            torch.sub(tau_b[i], self._as_state(self.grad_q()), out=t)
            t.mul_(h)
            torch.add(p_half, t, out=p_rows[i + 1])
            self.set_p(p_rows[i + 1])

    def _rk4_k(self, kq: Tensor, kp: Tensor, tau: Tensor) -> None:
        # k = (dH/dp, tau - dH/dq) at the current state
        gq, gp = self.grad_qp()
        kq.copy_(gp)  # .to(q.dtype)
        torch.sub(tau, self._as_state(gq), out=kp)

    def _rk4_stage(
        self, kq: Tensor, kp: Tensor, c: Tensor, q: Tensor, p: Tensor, sq: Tensor, sp: Tensor
    ) -> None:
        # the state (q + c * kq, p + c * kp); c a 0-dim tensor of the step's Python float
        torch.mul(kq, c, out=sq)
        sq.add_(q)
        torch.mul(kp, c, out=sp)
        sp.add_(p)
        self.set_state(sq, sp)

    def _rk4_combine(self, k: list[Tensor], x: Tensor, sixth: Tensor, out: Tensor) -> None:
        # x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), k overwritten (k + k = 2 * k exactly)
        k[1].add_(k[1])
        k[0].add_(k[1])
        k[2].add_(k[2])
        k[0].add_(k[2])
        k[0].add_(k[3])
        k[0].mul_(sixth)
        torch.add(x, k[0], out=out)

    def rk4(
        self,
        q_rows: list[Tensor],
        p_rows: list[Tensor],
        tau_a: list[Tensor],
        mids: list[Tensor],
        tau_b: list[Tensor],
        dt: float,
    ):
        like = q_rows[0]
        h = _scalar(0.5 * dt, like)
        dt_t = _scalar(dt, like)
        sixth = _scalar(dt / 6, like)
        kq = [torch.empty_like(like) for _ in range(4)]  # k_j[0] = dH/dp
        kp = [torch.empty_like(like) for _ in range(4)]  # k_j[1] = tau - dH/dq
        sq = torch.empty_like(like)  # a stage's state
        sp = torch.empty_like(like)
        for i in range(len(q_rows) - 1):
            q = q_rows[i]
            p = p_rows[i]
            self._rk4_k(kq[0], kp[0], tau_a[i])
            self._rk4_stage(kq[0], kp[0], h, q, p, sq, sp)
            self._rk4_k(kq[1], kp[1], mids[i])
            self._rk4_stage(kq[1], kp[1], h, q, p, sq, sp)
            self._rk4_k(kq[2], kp[2], mids[i])
            self._rk4_stage(kq[2], kp[2], dt_t, q, p, sq, sp)
            self._rk4_k(kq[3], kp[3], tau_b[i])
            self._rk4_combine(kq, q, sixth, q_rows[i + 1])
            self._rk4_combine(kp, p, sixth, p_rows[i + 1])
            self.set_state(q_rows[i + 1], p_rows[i + 1])


def _run(
    k_w: list[Tensor],
    k_b: list[Tensor],
    v_w: list[Tensor],
    v_b: list[Tensor],
    norm: list[Tensor],
    below: Tensor,
    quadratic: bool,
    eps: float,
    integrator: str,
    q_rows: list[Tensor],
    p_rows: list[Tensor],
    tau_a: list[Tensor],
    mids: list[Tensor],
    tau_b: list[Tensor],
    dt: float,
) -> None:
    """A rollout from (q_rows[0], p_rows[0]) into the other rows (TorchScript-compatible)."""
    n = q_rows[0].shape[0]
    core = _FusedCore(k_w, k_b, v_w, v_b, norm, below, n, quadratic, eps, q_rows[0])
    core.set_state(q_rows[0], p_rows[0])
    if integrator == "leapfrog":
        core.leapfrog(q_rows, p_rows, tau_a, tau_b, dt)
    elif integrator == "rk4":
        core.rk4(q_rows, p_rows, tau_a, mids, tau_b, dt)
    else:
        core.euler(q_rows, p_rows, mids, dt)


def _grad(
    k_w: list[Tensor],
    k_b: list[Tensor],
    v_w: list[Tensor],
    v_b: list[Tensor],
    norm: list[Tensor],
    below: Tensor,
    quadratic: bool,
    eps: float,
    q: Tensor,
    p: Tensor,
) -> tuple[Tensor, Tensor]:
    """(∂H/∂q, ∂H/∂p) at q, p [n, d] as new tensors (TorchScript-compatible)."""
    core = _FusedCore(k_w, k_b, v_w, v_b, norm, below, q.shape[0], quadratic, eps, q)
    core.set_state(q, p)
    gq, gp = core.grad_qp()
    return gq.clone(), gp.clone()


_SCRIPTED: dict[str, Any] = {}  # name -> the compiled function, or None once compiling failed


def scripted(name: str) -> Any:
    """``_run`` or ``_grad`` compiled by TorchScript (once per process), or None where
    TorchScript is missing or cannot compile it (the callers then run the Python function)."""
    if name not in _SCRIPTED:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # torch.jit.script is deprecated (torch ≥ 2.10)
                _SCRIPTED[name] = torch.jit.script({"run": _run, "grad": _grad}[name])
        except Exception:  # any failure: run the same code as Python
            _SCRIPTED[name] = None
    return _SCRIPTED[name]


def model_args(model: SeparableHNN) -> tuple[Any, ...]:
    """The leading arguments of ``_run`` and ``_grad`` for ``model`` (its tensors, detached)."""
    if fused_model(model) is None:
        raise ValueError(
            f"no fused gradient for this model (kinetic {model.arch.kinetic!r}, features "
            f"{model.arch.features!r}; fused: kinetic {', '.join(FUSED_KINETIC)} with "
            "features 'normalised')"
        )

    def linears(seq: nn.Sequential) -> tuple[list[Tensor], list[Tensor]]:
        mods = list(seq)[::2]
        return [m.weight.detach() for m in mods], [m.bias.detach() for m in mods]

    quadratic = model.arch.kinetic == "quadratic"
    kin = model.kinetic
    k_w, k_b = linears(kin.net if quadratic else kin)
    v_w, v_b = linears(model.potential)
    norm = [
        b.detach()
        for b in (model.q_mean, model.q_std, model.p_mean, model.p_std, model.energy_scale)
    ]
    below = kin._below if quadratic else torch.zeros(0, dtype=torch.long, device=norm[0].device)
    eps = float(kin.eps) if quadratic else 0.0
    return k_w, k_b, v_w, v_b, norm, below, quadratic, eps


def available_route() -> str:
    """The route ``route="torchscript"`` takes in this process: "torchscript" or "eager"."""
    return "torchscript" if scripted("run") is not None else "eager"


def _route_fn(name: str, route: str) -> tuple[Any, Any]:
    """The function to call for ``route`` and the context to call it in."""
    if route not in ROUTES:
        raise ValueError(f"unknown fused route {route!r}; choose one of {', '.join(ROUTES)}")
    fn = scripted(name) if route == "torchscript" else None
    if fn is None:
        return {"run": _run, "grad": _grad}[name], contextlib.nullcontext()
    # unoptimised: no profiling runs (a second compile of about 0.5 s) and no fusion
    return fn, torch.jit.optimized_execution(False)


def fused_rollout_rows(
    model: SeparableHNN,
    integrator: str,
    q_rows: list[Tensor],
    p_rows: list[Tensor],
    tau_a: list[Tensor],
    mids: list[Tensor],
    tau_b: list[Tensor],
    dt: float,
    route: str = "torchscript",
) -> None:
    """Fill ``q_rows[1:]``, ``p_rows[1:]`` from row 0 (call under ``torch.inference_mode()``).

    ``tau_a[i]``, ``tau_b[i]``: the torques at the start and end of step i; ``mids[i]`` their
    mean 0.5 * (tau_a + tau_b) (unused by leapfrog). ``route``: "torchscript" (compiled
    where possible, see :func:`available_route`) or "eager" (Python).
    """
    fn, context = _route_fn("run", route)
    with context:
        fn(*model_args(model), integrator, q_rows, p_rows, tau_a, mids, tau_b, float(dt))


def fused_grad(
    model: SeparableHNN, q: Tensor, p: Tensor, route: str = "torchscript"
) -> tuple[Tensor, Tensor]:
    """(∂H/∂q, ∂H/∂p) at q, p [n, d] (model dtype), bit for bit
    :func:`~hamcheck.nn.hnn.hamiltonian_grad`'s."""
    fn, context = _route_fn("grad", route)
    with torch.inference_mode(), context:
        gq, gp = fn(*model_args(model), q, p)
    return gq.clone(), gp.clone()  # outside inference mode: ordinary tensors
