"""∂H/∂q and ∂H/∂p of a :class:`~hamcheck.nn.hnn.SeparableHNN` by each network's analytic
backward, on buffers allocated once (TorchScript-compatible; :mod:`hamcheck.nn.hnn_fused`
says why and how it is bit for bit autograd's).

Four classes, one per piece of the Hamiltonian's gradient:

- :class:`FusedMlp`: one CELU MLP's hidden layers, its forward pass and its backward to the
  input, each step the ATen kernel autograd's backward of that step calls;
- :class:`FusedCholesky`: the "quadratic" kinetic energy's head, L(q) from the last hidden
  layer and K = ½ |Lᵀ ẑ_p|² differentiated by hand;
- :class:`FusedPositionFeatures`: the position features (ẑ_q, or "trig"'s [ẑ_q, sin q,
  cos q]) and the chain rule back to q, through sin and cos for "trig";
- :class:`FusedGradient`: the normalisation and both networks, with what depends on q alone
  cached until q changes.
"""

from __future__ import annotations

import torch
from torch import Tensor

# The overloads themselves: ``torch.ops.aten.elu_backward(...)`` resolves its overload on every
# call (about 7 µs against 2.6 µs). TorchScript resolves the packet once, at compile time.
_elu_backward = torch.ops.aten.elu_backward.grad_input
_softplus_backward = torch.ops.aten.softplus_backward.grad_input


def scalar(x: float, like: Tensor) -> Tensor:
    """A Python float as a 0-dim tensor of ``like``'s dtype, rounded as an op on ``like``
    rounds the number: ops given a Python number wrap it into a new tensor on every call (an
    allocation per step), and a 0-dim tensor of another dtype is cast on every call."""
    return torch.full([], x, dtype=like.dtype, device=like.device)


class FusedMlp:
    """The hidden layers of one CELU MLP (weights ``w`` [out, in], biases ``b``) and their
    buffers for ``n`` states: pre-activations, activations and the backward's gradients."""

    def __init__(self, w: list[Tensor], b: list[Tensor], n: int) -> None:
        self.w = w
        self.wt = [x.t() for x in w]
        self.b = b
        self.z = [x.new_empty([n, x.shape[0]]) for x in w]
        self.h = [x.new_empty([n, x.shape[0]]) for x in w]
        self.gz = [x.new_empty([n, x.shape[0]]) for x in w]
        self.gin = [x.new_empty([n, x.shape[1]]) for x in w]

    # The lists bound to locals first: an attribute read per layer would cost a lookup per
    # step in either interpreter.
    def forward(self, x: Tensor) -> Tensor:
        """Hidden activations from input ``x``; returns the last one."""
        wt, b, z, h = self.wt, self.b, self.z, self.h
        act = x
        for k in range(len(wt)):
            torch.addmm(b[k], act, wt[k], out=z[k])  # = F.linear(act, W, b)
            torch._C._nn.elu(z[k], 1.0, 1.0, 1.0, out=h[k])  # = celu(z), alpha 1
            act = h[k]
        return act

    def backward(self, g: Tensor) -> Tensor:
        """dL/dinput (into ``gin[0]``) from dL/d(last hidden activation) ``g``, at the
        pre-activations of the last :meth:`forward`."""
        w, z, gz, gin = self.w, self.z, self.gz, self.gin
        for k in range(len(w) - 1, -1, -1):
            if torch.jit.is_scripting():
                torch.ops.aten.elu_backward(g, 1.0, 1, 1.0, False, z[k], grad_input=gz[k])
            else:
                _elu_backward(g, 1.0, 1, 1.0, False, z[k], grad_input=gz[k])  # celu'(z) ⊙ g
            torch.mm(gz[k], w[k], out=gin[k])
            g = gin[k]
        return g


class FusedCholesky:
    """The "quadratic" kinetic energy K = ½ |u|², u = L(ẑ_q)ᵀ ẑ_p, after its network's hidden
    layers: the output layer ``out_w``, ``out_b`` (diagonal entries first, then those below
    it at the flat indices ``below``), softplus + ``eps`` on the diagonal, and the buffers of
    L, u and their gradients for ``n`` states of ``d`` dimensions."""

    def __init__(
        self, out_w: Tensor, out_b: Tensor, below: Tensor, eps: float, n: int, d: int
    ) -> None:
        m = d * (d + 1) // 2
        new = out_w.new_empty
        self.out_w = out_w
        self.out_wt = out_w.t()
        self.out_b = out_b
        self.below = below
        self.eps_t = scalar(eps, out_w)
        self.zp = new([n, d])  # ẑ_p = p / p_std
        self.zp_col = self.zp.unsqueeze(-1)  # [n, d, 1]
        self.out = new([n, m])
        self.out_diag = self.out.narrow(1, 0, d)
        self.out_below = self.out.narrow(1, d, m - d)
        self.sp = new([n, d])
        self.lower = torch.zeros([n, d, d], dtype=out_w.dtype, device=out_w.device)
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
        self.gh_top = new([n, out_w.shape[1]])

    def factor(self, h: Tensor) -> None:
        """L into ``lower`` from the last hidden activation ``h``, as CholeskyKinetic.factor
        builds it."""
        torch.addmm(self.out_b, h, self.out_wt, out=self.out)
        torch._C._nn.softplus(self.out_diag, 1.0, 20.0, out=self.sp)
        torch.add(self.sp, self.eps_t, out=self.diag)
        self.lower_flat.index_copy_(1, self.below, self.out_below)

    def energy_grad_u(self, s: Tensor) -> None:
        """u = Lᵀ ẑ_p and d(sK)/du = s u (K = ½ |u|², s the energy scale [n, 1])."""
        torch.mul(self.lower, self.zp_col, out=self.prod)
        torch.sum(self.prod, -2, out=self.u)
        torch.mul(self.u, s, out=self.gu)

    def grad_zp(self, out: Tensor) -> Tensor:
        """d(sK)/dẑ_p = L (s u) into ``out``."""
        torch.mul(self.gu_row, self.lower, out=self.prod)
        return torch.sum(self.prod, -1, out=out)

    def grad_hidden(self) -> Tensor:
        """d(sK)/d(last hidden activation): d(sK)/dL_ij = (s u_j) ẑ_p,i on and below the
        diagonal, then back through softplus + eps (diagonal), the scatter (below) and the
        output layer."""
        torch.mul(self.gu_row, self.zp_col, out=self.gl)
        if torch.jit.is_scripting():
            torch.ops.aten.softplus_backward(
                self.gl_diag, self.out_diag, 1, 20, grad_input=self.gout_diag
            )
        else:
            _softplus_backward(self.gl_diag, self.out_diag, 1, 20, grad_input=self.gout_diag)
        torch.index_select(self.gl_flat, 1, self.below, out=self.gout_below)
        return torch.mm(self.gout, self.out_w, out=self.gh_top)


class FusedPositionFeatures:
    """The position features the networks see, written into ``zq``: ẑ_q [n, d], or for
    "trig" [ẑ_q, sin q, cos q] [n, 3d]; and the chain rule from their gradient back to q (the
    trig buffers have no rows where ``trig`` is false)."""

    def __init__(self, zq: Tensor, d: int, trig: bool, q_mean: Tensor, q_std: Tensor) -> None:
        self.trig, self.zq, self.q_mean, self.q_std = trig, zq, q_mean, q_std
        if not trig:
            zq = zq.new_empty([0, 3 * d])
        n = zq.shape[0]
        new = zq.new_empty
        self.z = zq.narrow(1, 0, d)
        self.sin = zq.narrow(1, d, d)
        self.cos = zq.narrow(1, 2 * d, d)
        self.qm = new([n, d])  # q in the model's dtype, as the model's sin and cos see it
        self.deriv = new([n, 2 * d])  # [cos q, −sin q], d/dq of the features [sin q, cos q]
        self.deriv_cos = self.deriv.narrow(1, 0, d)
        self.deriv_nsin = self.deriv.narrow(1, d, d)
        self.grad = new([n, 3 * d])  # d(sK + sV)/d[ẑ_q, sin q, cos q], set by the caller
        self.grad_z = self.grad.narrow(1, 0, d)
        self.grad_trig = self.grad.narrow(1, d, 2 * d)
        self.chain = new([n, 2 * d])  # the sin and cos features' parts of ∂H/∂q
        self.chain_sin = self.chain.narrow(1, 0, d)
        self.chain_cos = self.chain.narrow(1, d, d)

    def set_q(self, q: Tensor) -> None:
        """The features of positions q [n, d] (any float dtype), and for "trig" their
        derivatives; sin and cos are of q in the model's dtype, as the model casts it first."""
        if not self.trig:
            self.zq.copy_(q)
            self.zq.sub_(self.q_mean)
            self.zq.div_(self.q_std)
            return
        self.qm.copy_(q)
        torch.sub(self.qm, self.q_mean, out=self.z)
        self.z.div_(self.q_std)
        torch.sin(self.qm, out=self.sin)
        torch.cos(self.qm, out=self.cos)
        self.deriv_cos.copy_(self.cos)
        torch.neg(self.sin, out=self.deriv_nsin)

    def grad_q(self, gk: Tensor, gv: Tensor, out: Tensor) -> Tensor:
        """∂H/∂q into ``out`` from the kinetic and potential energies' gradients ``gk``, ``gv``
        with respect to the features: g = gk + gv, and ∂H/∂q = g / std, or for "trig", with
        g = [g_z, g_s, g_c], (g_c (−sin q) + g_s cos q) + g_z / std. Autograd's engine runs
        the backward of cos, of sin, then of the normalisation (the reverse of the forward's
        order) and adds each result to the sum so far; another order rounds differently."""
        if not self.trig:
            torch.add(gk, gv, out=out)
            return out.div_(self.q_std)
        torch.add(gk, gv, out=self.grad)
        torch.mul(self.grad_trig, self.deriv, out=self.chain)
        self.chain_cos.add_(self.chain_sin)
        torch.div(self.grad_z, self.q_std, out=out)
        return out.add_(self.chain_cos)


class FusedGradient:
    """∂H/∂q, ∂H/∂p (model dtype) at the state last set, for ``n`` states.

    ``k_w``, ``k_b`` / ``v_w``, ``v_b``: weights and biases of the kinetic (for "quadratic",
    its Cholesky network) and potential MLPs, output layer last; ``norm``: q_mean, q_std,
    p_mean, p_std, energy_scale; ``below``, ``eps``: the Cholesky factor's (``quadratic``);
    ``trig``: the networks see [ẑ_q, sin q, cos q], not ẑ_q. The gradients are internal
    buffers, overwritten by the next call.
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
        trig: bool,
        eps: float,
    ) -> None:
        q_mean = norm[0]
        d = q_mean.shape[0]
        n_q = 3 * d if trig else d  # the width of the position features
        self.quadratic = quadratic
        self.q_mean = q_mean
        self.q_std = norm[1]
        self.p_mean = norm[2]
        self.p_std = norm[3]
        # dH/d(K + V) = s for every state: the [n, 1] gradient autograd feeds each network
        self.s = torch.ones([n, 1], dtype=q_mean.dtype, device=q_mean.device) * norm[4]
        self.kinetic = FusedMlp(k_w[:-1], k_b[:-1], n)
        self.potential = FusedMlp(v_w[:-1], v_b[:-1], n)
        # d(sV)/d(last hidden) = s W_out: autograd's mm of the [n, 1] gradient with W_out
        self.v_top = torch.mm(self.s, v_w[-1])
        # "mlp": d(sK)/d(last hidden); unused by "quadratic"
        self.k_top = self.s.new_empty([0]) if quadratic else torch.mm(self.s, k_w[-1])
        # "quadratic": the head after the Cholesky network (built small for "mlp", unused)
        self.cholesky = FusedCholesky(k_w[-1], k_b[-1], below, eps, n, d)
        new = q_mean.new_empty
        # The position features the networks see, ẑ_q or [ẑ_q, sin q, cos q], in a buffer of
        # their own: a network input of wider row stride can change addmm's rounding.
        self.zq = new([n, n_q])
        self.features = FusedPositionFeatures(self.zq, d, trig, q_mean, self.q_std)
        self.gq = new([n, d])
        self.gp = new([n, d])
        self.gv = self.potential.gin[0]  # d(sV)/dẑ_q, written by the potential's backward
        self.v_ok = False  # self.gv is that of the current q
        self.l_ok = False  # L (and its network's activations) are those of the current q
        # "mlp": the kinetic network's input [ẑ_p, features] and d(sK)/d[ẑ_p, features]
        self.x = new([n, d + n_q])
        self.x_p = self.x.narrow(1, 0, d)
        self.x_q = self.x.narrow(1, d, n_q)
        gin = self.kinetic.gin[0]
        self.gx_p = gin.narrow(1, 0, d)
        self.gx_q = gin.narrow(1, d, n_q) if not quadratic else self.gx_p

    # -- state ------------------------------------------------------------------------------
    def set_q(self, q: Tensor) -> None:
        """Positions q [n, d] (physical, any float dtype): their features
        (:class:`FusedPositionFeatures`)."""
        self.features.set_q(q)
        if not self.quadratic:
            self.x_q.copy_(self.zq)
        self.v_ok = False
        self.l_ok = False

    def set_p(self, p: Tensor) -> None:
        """Momenta p [n, d]: ẑ_p = (p - mean) / std, or p / std ("quadratic")."""
        if self.quadratic:
            self.cholesky.zp.copy_(p)
            self.cholesky.zp.div_(self.p_std)
        else:
            self.x_p.copy_(p)
            self.x_p.sub_(self.p_mean)
            self.x_p.div_(self.p_std)

    def set_state(self, q: Tensor, p: Tensor) -> None:
        self.set_q(q)
        self.set_p(p)

    # -- the energies' gradients ------------------------------------------------------------
    def _grad_v(self) -> Tensor:
        """d(sV)/dẑ_q at the current q (cached until the next :meth:`set_q`)."""
        if not self.v_ok:
            self.potential.forward(self.zq)
            self.potential.backward(self.v_top)
            self.v_ok = True
        return self.gv

    def _kinetic_mlp(self) -> None:
        """d(sK)/d[ẑ_p, ẑ_q] into self.gx_p, self.gx_q ("mlp")."""
        self.kinetic.forward(self.x)
        self.kinetic.backward(self.k_top)

    def _quadratic_u(self) -> None:
        """L(ẑ_q) (cached per q), then u and d(sK)/du ("quadratic")."""
        if not self.l_ok:
            self.cholesky.factor(self.kinetic.forward(self.zq))
            self.l_ok = True
        self.cholesky.energy_grad_u(self.s)

    def _quadratic_grad_p(self) -> Tensor:
        # d(sK)/dẑ_p, then / p_std (ẑ_p = p / p_std)
        return self.cholesky.grad_zp(self.gp).div_(self.p_std)

    def _quadratic_grad_zq(self) -> Tensor:
        return self.kinetic.backward(self.cholesky.grad_hidden())

    def _grad_q_from(self, gk: Tensor) -> Tensor:
        """∂H/∂q into self.gq from d(sK)/d(position features) ``gk`` and the potential's."""
        return self.features.grad_q(gk, self._grad_v(), self.gq)

    def grad_q(self) -> Tensor:
        """∂H/∂q [n, d] at the current state."""
        if self.quadratic:
            self._quadratic_u()
            gk = self._quadratic_grad_zq()
        else:
            self._kinetic_mlp()
            gk = self.gx_q
        return self._grad_q_from(gk)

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
        self._grad_q_from(gk)
        return self.gq, self.gp
