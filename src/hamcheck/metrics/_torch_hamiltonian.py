"""Torch Hamiltonians: ∂H of a batched function by autograd, the one part of the torch
backend the formulas cannot share (JAX takes ∂H with ``jax.grad`` under ``vmap``, numpy is
given it), and the check that a Hamiltonian's output is a tensor."""

from __future__ import annotations

import torch

from hamcheck.errors import InputError


def tensor_from_hamiltonian(x, what: str) -> torch.Tensor:
    """What a torch Hamiltonian's ``grad`` or ``energy`` returned: it must be a tensor."""
    if not isinstance(x, torch.Tensor):
        raise InputError(
            f"hamiltonian.{what} returned {type(x).__name__}, not a tensor: gradients could "
            "not flow through it; pass a torch Hamiltonian"
        )
    return x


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
