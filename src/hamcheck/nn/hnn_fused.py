"""∂H/∂q and ∂H/∂p of a :class:`~hamcheck.nn.hnn.SeparableHNN` without autograd, and the
rollout loops built on them.

Autograd rebuilds a graph of a few dozen nodes for every gradient, which at batch 1 costs far
more than the arithmetic of networks of some ten thousand parameters. Here each CELU MLP runs
forward and then its analytic backward to the input, for
y = W_L celu(W_{L-1} ... celu(W_1 x + b_1) ...) + b_L:

    g_L = s W_L,   g_{k-1} = W_kᵀ (celu'(z_k) ⊙ g_k),   ∂y/∂x = g_0

(s the energy scale, z_k the pre-activations), with the "quadratic" kinetic energy's
K = ½ |Lᵀ ẑ_p|² differentiated by hand in front of its MLP and, for "trig" position features
[ẑ_q, sin q, cos q], the chain rule through them by hand behind both networks: from the parts
g_z, g_s, g_c of the features' gradient, ∂H/∂q = (g_c ⊙ (−sin q) + g_s ⊙ cos q) + g_z / σ_q,
summed in the order autograd's engine sums them. Every step calls the ATen kernel that
autograd's backward of that step calls (``addmm``/``mm``, ``elu_backward``,
``softplus_backward``, ``sin``/``cos``, the same products and sums in the same order), so the
gradients, and the trajectories of :func:`hamcheck.generators.hnn_rollout.rollout`, are
bit-for-bit those of :func:`~hamcheck.nn.hnn.hamiltonian_grad` (tests/test_hnn_rollout.py
and tests/test_hnn_fused_trig.py check it in float32 and float64). All intermediate
tensors are buffers allocated once per rollout and written with ``out=`` and in-place ops,
under ``torch.inference_mode()``; the states go straight into the rows of the [N, T, d]
output.

Three modules, one job each. :mod:`hamcheck.nn.hnn_fused_gradient` holds the buffers and
computes the gradients: its :class:`~hamcheck.nn.hnn_fused_gradient.FusedGradient` keeps the
normalised state it was last given and caches what depends on q alone (the potential's
gradient; for "quadratic", the factor L(q) and its network's activations), so a step that
changes only p pays for K alone. :mod:`hamcheck.nn.hnn_fused_loops` runs the integrators on
it. This module decides which models are fused, packs a model's tensors and picks the route.
The kinetic forms "mlp" and "quadratic" are fused, with either position features (ẑ_q or
"trig"; :func:`fused_model`); the rollout falls back to autograd for anything else ("mass"
needs a triangular solve's backward).

**Two routes, one source.** :func:`~hamcheck.nn.hnn_fused_loops.run` and
:func:`~hamcheck.nn.hnn_fused_loops.grad` (and all they call) are written in the subset of
Python that TorchScript compiles. The "torchscript" route compiles them once per process
(``torch.jit.script``, about 0.13 s) and runs them unoptimised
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

from hamcheck.nn import hnn_fused_loops
from hamcheck.nn.hnn import CholeskyKinetic, HNNHamiltonian, SeparableHNN

FUSED_KINETIC = ("mlp", "quadratic")
FUSED_FEATURES = ("normalised", "trig")
ROUTES = ("torchscript", "eager")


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
    if model.arch.features not in FUSED_FEATURES:
        return None
    net = model.kinetic.net if isinstance(model.kinetic, CholeskyKinetic) else model.kinetic
    if not (_plain_mlp(net) and _plain_mlp(model.potential)):
        return None
    return model


_ENTRY_POINTS = {"run": hnn_fused_loops.run, "grad": hnn_fused_loops.grad}
_SCRIPTED: dict[str, Any] = {}  # name -> the compiled function, or None once compiling failed


def scripted(name: str) -> Any:
    """:func:`~hamcheck.nn.hnn_fused_loops.run` or ``grad`` compiled by TorchScript (once per
    process), or None where TorchScript is missing or cannot compile it (the callers then run
    the Python function)."""
    if name not in _SCRIPTED:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # torch.jit.script is deprecated (torch ≥ 2.10)
                _SCRIPTED[name] = torch.jit.script(_ENTRY_POINTS[name])
        except Exception:  # any failure: run the same code as Python
            _SCRIPTED[name] = None
    return _SCRIPTED[name]


def model_args(model: SeparableHNN) -> tuple[Any, ...]:
    """The leading arguments of ``run`` and ``grad`` for ``model`` (its tensors, detached)."""
    if fused_model(model) is None:
        raise ValueError(
            f"no fused gradient for this model (kinetic {model.arch.kinetic!r}, features "
            f"{model.arch.features!r}; fused: kinetic {', '.join(FUSED_KINETIC)} with "
            f"features {', '.join(FUSED_FEATURES)})"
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
    trig = model.arch.features == "trig"
    return k_w, k_b, v_w, v_b, norm, below, quadratic, trig, eps


def available_route() -> str:
    """The route ``route="torchscript"`` takes in this process: "torchscript" or "eager"."""
    return "torchscript" if scripted("run") is not None else "eager"


def _route_fn(name: str, route: str) -> tuple[Any, Any]:
    """The function to call for ``route`` and the context to call it in."""
    if route not in ROUTES:
        raise ValueError(f"unknown fused route {route!r}; choose one of {', '.join(ROUTES)}")
    fn = scripted(name) if route == "torchscript" else None
    if fn is None:
        return _ENTRY_POINTS[name], contextlib.nullcontext()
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
