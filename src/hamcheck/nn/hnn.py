"""Separable Hamiltonian neural network (paper Appendix A): H(q, p) = K([p, q]) + V(q).

K and V are MLPs of CELU layers ending in a linear map to a scalar (``kinetic="mlp"``, the
paper's). ``kinetic="quadratic"`` gives K the form of every mechanical kinetic energy instead,
K = ½ pᵀ A(q) p with A = L Lᵀ positive definite and L an MLP of q (a Cholesky factor): a
plain MLP of [p, q] learns ½ pᵀ M(q)⁻¹ p poorly when M is badly conditioned and its stiff
direction turns with q (the 3dof arm's spin about the capsule's axis). ``kinetic="mass"``
learns M(q) = L Lᵀ instead and solves for M⁻¹ p (docs/hnn.md compares the three). The
networks see
normalised inputs (training statistics stored as buffers, so they travel with the weights),
but :meth:`SeparableHNN.forward` takes and returns *physical* quantities: autograd through the
normalisation gives the gradient of the physical H w.r.t. physical q and p.

Two adapters expose a trained model:

- :class:`HNNHamiltonian` satisfies hamcheck's numpy Hamiltonian protocol (``energy``, ``grad``
  on arrays [..., d]) for the metrics and oracle comparisons;
- :func:`hamiltonian_grad` is the torch-facing, differentiable gradient used by training,
  the rollout and the guidance energy (``create_graph=True`` where a caller differentiates
  through it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from hamcheck.errors import InputError
from hamcheck.metrics.scales import recorded_scales
from hamcheck.nn.checkpoint import Checkpoint, load_checkpoint

TorchEnergy = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
KIND = "hnn"  # the checkpoint kind
KINETIC_FORMS = ("mlp", "quadratic", "mass")
POSITION_FEATURES = ("normalised", "trig")


@dataclass(frozen=True)
class HNNArchitecture:
    """Shape of the two MLPs: ``depth`` hidden layers of ``width`` units each."""

    dof: int
    width: int
    depth: int
    activation: str = "celu"
    # "mlp": K([p, q]) (paper); "quadratic": ½ pᵀ L(q) L(q)ᵀ p; "mass": ½ pᵀ (L(q) L(q)ᵀ)⁻¹ p
    kinetic: str = "mlp"
    # What the networks see of q: "normalised", ẑ_q; "trig", [ẑ_q, sin q, cos q]. A revolute
    # arm's M(q) and V(q) are sums of sines and cosines of its angles, which a CELU MLP of ẑ_q
    # has to build and extrapolates poorly to angles the training states rarely reach.
    features: str = "normalised"

    def __post_init__(self) -> None:
        if self.kinetic not in KINETIC_FORMS:
            raise InputError(
                f"unknown HNN kinetic form {self.kinetic!r}; choose one of "
                f"{', '.join(KINETIC_FORMS)}"
            )
        if self.features not in POSITION_FEATURES:
            raise InputError(
                f"unknown HNN position features {self.features!r}; choose one of "
                f"{', '.join(POSITION_FEATURES)}"
            )

    @property
    def position_width(self) -> int:
        """Width of the networks' position input (:meth:`SeparableHNN.position_features`)."""
        return self.dof if self.features == "normalised" else 3 * self.dof

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _mlp(n_in: int, width: int, depth: int, n_out: int = 1) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(depth):
        layers += [nn.Linear(n_in if i == 0 else width, width), nn.CELU()]
    layers.append(nn.Linear(width, n_out))
    return nn.Sequential(*layers)


class CholeskyKinetic(nn.Module):
    """K = ½ ẑ_pᵀ A ẑ_p from a lower-triangular L(ẑ_q) whose diagonal is softplus(·) + ``eps``.

    ``inverse=False`` ("quadratic"): A = L Lᵀ, so K = ½ |Lᵀ ẑ_p|² (the network learns M⁻¹).
    ``inverse=True`` ("mass"): L Lᵀ is the mass matrix, K = ½ |L⁻¹ ẑ_p|² by a triangular
    solve: M(q) stays smooth (trigonometric in q) where M⁻¹ blows up near a singularity.
    The MLP emits d diagonal entries, then the d(d−1)/2 below the diagonal (row-major).
    K is exactly quadratic in ẑ_p and zero at p = 0, so ẑ_p here is p / p_std, unshifted.
    """

    def __init__(
        self, dof: int, width: int, depth: int, inverse: bool = False, n_in: int | None = None
    ) -> None:
        super().__init__()
        self.dof, self.inverse = dof, inverse
        # The floor keeps L invertible; for "mass" it caps the normalised M⁻¹ at 1/eps².
        self.eps = 1e-4 if inverse else 1e-3
        self.net = _mlp(n_in or dof, width, depth, n_out=dof * (dof + 1) // 2)
        rows, cols = torch.tril_indices(dof, dof, offset=-1)
        self.register_buffer("_below", rows * dof + cols, persistent=False)

    def factor(self, zq: torch.Tensor) -> torch.Tensor:
        """L [..., d, d] at position features ẑ_q [..., n_in] (normalised positions, or those
        and their sines and cosines)."""
        d = self.dof
        out = self.net(zq)
        diag = nn.functional.softplus(out[..., :d]) + self.eps
        flat = torch.zeros(*out.shape[:-1], d * d, dtype=out.dtype, device=out.device)
        flat = flat.scatter(-1, self._below.expand(*out.shape[:-1], -1), out[..., d:])
        return flat.reshape(*out.shape[:-1], d, d) + torch.diag_embed(diag)

    def forward(self, zq: torch.Tensor, zp: torch.Tensor) -> torch.Tensor:
        lower = self.factor(zq)
        if self.inverse:
            u = torch.linalg.solve_triangular(lower, zp.unsqueeze(-1), upper=False)[..., 0]
        else:
            u = (lower * zp.unsqueeze(-1)).sum(-2)  # Lᵀ ẑ_p
        return 0.5 * u.square().sum(-1, keepdim=True)


class SeparableHNN(nn.Module):
    """H(q, p) = scale * (K([ẑ_p, ẑ_q]) + V(ẑ_q)) with ẑ = (x - mean) / std (or, for the
    "quadratic" and "mass" kinetic forms, K = :class:`CholeskyKinetic` of ẑ_q and p / p_std).

    ``energy_scale`` puts the network's O(1) output into physical units (J) so that, at
    initialisation, the physical gradients already have the magnitude of the targets; the
    optimiser then learns shape, not scale.
    """

    def __init__(self, arch: HNNArchitecture) -> None:
        super().__init__()
        if arch.activation != "celu":
            raise ValueError(f"unsupported activation {arch.activation!r} (only 'celu')")
        self.arch = arch
        d, n_q = arch.dof, arch.position_width
        if arch.kinetic == "mlp":
            self.kinetic = _mlp(d + n_q, arch.width, arch.depth)
        else:  # "quadratic" or "mass"
            self.kinetic = CholeskyKinetic(
                d, arch.width, arch.depth, arch.kinetic == "mass", n_in=n_q
            )
        self.potential = _mlp(n_q, arch.width, arch.depth)
        self.register_buffer("q_mean", torch.zeros(d))
        self.register_buffer("q_std", torch.ones(d))
        self.register_buffer("p_mean", torch.zeros(d))
        self.register_buffer("p_std", torch.ones(d))
        self.register_buffer("energy_scale", torch.ones(()))

    def set_normalisation(
        self, q: torch.Tensor, p: torch.Tensor, qdot: torch.Tensor, force: torch.Tensor
    ) -> dict[str, Any]:
        """Set input statistics from training states (q, p [n, d]) and targets q̇, F = τ − ṗ.

        ``energy_scale`` is then chosen so that, with the current (freshly initialised)
        weights, the physical gradients have the targets' RMS (geometric mean of the two
        ratios ‖q̇‖/‖∂H/∂p‖ and ‖F‖/‖∂H/∂q‖): a CELU MLP's input gradients start orders of
        magnitude below the targets, and Adam would otherwise spend many epochs on scale.
        """
        eps = torch.finfo(q.dtype).eps ** 0.5  # a constant coordinate must not divide by 0
        with torch.no_grad():
            self.q_mean.copy_(q.mean(0))
            self.q_std.copy_(q.std(0).clamp_min(eps))
            self.p_mean.copy_(p.mean(0))
            self.p_std.copy_(p.std(0).clamp_min(eps))
            self.energy_scale.fill_(1.0)
        n = min(q.shape[0], 4096)
        dh_dq, dh_dp = hamiltonian_grad(self, q[:n], p[:n])

        def rms(x: torch.Tensor) -> torch.Tensor:
            return x.square().mean().sqrt().clamp_min(eps)

        ratio = (rms(qdot[:n]) / rms(dh_dp)) * (rms(force[:n]) / rms(dh_dq))
        with torch.no_grad():
            self.energy_scale.fill_(float(ratio.sqrt()))
        return self.normalisation()

    def normalisation(self) -> dict[str, Any]:
        return {
            "q_mean": self.q_mean.tolist(),
            "q_std": self.q_std.tolist(),
            "p_mean": self.p_mean.tolist(),
            "p_std": self.p_std.tolist(),
            "energy_scale": float(self.energy_scale),
        }

    @property
    def dtype(self) -> torch.dtype:
        return self.q_mean.dtype

    def position_features(self, q: torch.Tensor) -> torch.Tensor:
        """What both networks see of positions q [..., d] (``arch.features``)."""
        q = q.to(self.dtype)
        zq = (q - self.q_mean) / self.q_std
        if self.arch.features == "normalised":
            return zq
        return torch.cat([zq, torch.sin(q), torch.cos(q)], dim=-1)

    def forward(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        """Physical H for states q, p [..., d] -> [...] (computed in the model's dtype)."""
        zq = self.position_features(q)
        if self.arch.kinetic == "mlp":
            zp = (p.to(self.dtype) - self.p_mean) / self.p_std
            k = self.kinetic(torch.cat([zp, zq], dim=-1))
        else:
            k = self.kinetic(zq, p.to(self.dtype) / self.p_std)
        v = self.potential(zq)
        return self.energy_scale * (k + v).squeeze(-1)

    # Protocol helpers on torch tensors (physical units).
    def energy(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        return self(q, p)

    def grad(
        self, q: torch.Tensor, p: torch.Tensor, create_graph: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        return hamiltonian_grad(self, q, p, create_graph=create_graph)


def as_torch_energy(hamiltonian: Any) -> TorchEnergy:
    """A torch energy function from an HNN, an object with ``torch_energy``, or a callable."""
    fn = getattr(hamiltonian, "torch_energy", None)
    if callable(fn):
        return fn
    if callable(hamiltonian):
        return hamiltonian
    raise TypeError(
        f"{type(hamiltonian).__name__} is not a differentiable torch Hamiltonian: pass a "
        "SeparableHNN, a callable H(q, p) -> [...] on tensors, or an object with torch_energy"
    )


def hamiltonian_grad(
    energy: TorchEnergy | Any,
    q: torch.Tensor,
    p: torch.Tensor,
    create_graph: bool = False,
    wrt: str = "qp",
) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """(∂H/∂q, ∂H/∂p) at states q, p [..., d] by autograd.

    States that already require grad are used as they are, so the result stays connected to
    the caller's graph (guidance); others get a detached leaf. ``create_graph=True`` keeps the
    graph of the gradient itself (training loss, guidance energy). ``wrt`` = "q", "p" or "qp"
    skips the partial a caller does not need (the rollout's half steps).
    """
    fn = as_torch_energy(energy)
    with torch.enable_grad():
        q_in = q if q.requires_grad else q.detach().requires_grad_(True)
        p_in = p if p.requires_grad else p.detach().requires_grad_(True)
        inputs = {"q": (q_in,), "p": (p_in,), "qp": (q_in, p_in)}[wrt]
        # Each state's H depends on that state only, so the gradient of the sum is per state.
        total = fn(q_in, p_in).sum()
        grads = torch.autograd.grad(total, inputs, create_graph=create_graph, allow_unused=True)
    grads = [torch.zeros_like(x) if g is None else g for g, x in zip(grads, inputs, strict=True)]
    if wrt == "q":
        return grads[0], None
    if wrt == "p":
        return None, grads[0]
    return grads[0], grads[1]


class HNNHamiltonian:
    """numpy adapter: the Hamiltonian protocol (``energy``, ``grad``) over a torch model.

    Inputs are arrays [..., d] (any float dtype); outputs are float64 numpy arrays. States are
    flattened and evaluated in chunks of ``chunk`` states, one vectorised call per chunk.
    """

    def __init__(
        self,
        model: SeparableHNN,
        chunk: int = 65536,
        residual_scales: dict[str, Any] | None = None,
        source: str = "HNN residual_scales",
    ) -> None:
        self.model = model.eval()
        self.dof = model.arch.dof
        self.chunk = int(chunk)
        # σ_q, σ_p for robust HamRes (hamres_robust(..., scale_q=h.scale_q, scale_p=h.scale_p)):
        # the std of q̇ and ṗ over the training states. A record of the old definition (σ_p from
        # τ − ṗ, no version) is refused with an OldScalesWarning and leaves both None.
        self.scale_q = self.scale_p = None
        if residual_scales is not None:
            sq, sp = recorded_scales(residual_scales, self.dof, source)
            if sq is not None:
                self.scale_q, self.scale_p = sq.tolist(), sp.tolist()

    @classmethod
    def from_checkpoint(cls, path: Any, arm: Any = None, chunk: int = 65536) -> HNNHamiltonian:
        """The numpy-protocol HNN of an ``hnn`` checkpoint, with its σ_q, σ_p attached (None
        when the checkpoint has none, or only old-definition ones: an OldScalesWarning)."""
        model, ckpt = load_hnn(path, arm=arm)
        return cls(model, chunk, ckpt.config.get("residual_scales"), source=str(path))

    def torch_energy(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        return self.model(q, p)

    def _flat(self, q: Any, p: Any) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
        q = np.asarray(q, dtype=np.float64)
        p = np.asarray(p, dtype=np.float64)
        if q.shape != p.shape or q.ndim < 1 or q.shape[-1] != self.dof:
            raise ValueError(
                f"q and p must both have shape [..., {self.dof}], got {q.shape} and {p.shape}"
            )
        lead = q.shape[:-1]
        return q.reshape(-1, self.dof), p.reshape(-1, self.dof), lead

    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(x).to(self.model.dtype)

    def energy(self, q: Any, p: Any) -> np.ndarray:
        qf, pf, lead = self._flat(q, p)
        out = np.empty(qf.shape[0])
        with torch.no_grad():
            for s in range(0, qf.shape[0], self.chunk):
                sl = slice(s, s + self.chunk)
                out[sl] = self.model(self._tensor(qf[sl]), self._tensor(pf[sl])).double().numpy()
        return out.reshape(lead)

    def grad(self, q: Any, p: Any) -> tuple[np.ndarray, np.ndarray]:
        qf, pf, lead = self._flat(q, p)
        dq = np.empty_like(qf)
        dp = np.empty_like(pf)
        for s in range(0, qf.shape[0], self.chunk):
            sl = slice(s, s + self.chunk)
            gq, gp = hamiltonian_grad(self.model, self._tensor(qf[sl]), self._tensor(pf[sl]))
            dq[sl] = gq.double().numpy()
            dp[sl] = gp.double().numpy()
        return dq.reshape(*lead, self.dof), dp.reshape(*lead, self.dof)


def load_state_checked(model: SeparableHNN, ckpt: Checkpoint) -> None:
    try:
        model.load_state_dict(ckpt.tensors, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise InputError(f"{ckpt.path} does not match its own architecture: {first}") from None


def load_hnn(path: Any, arm: Any = None) -> tuple[SeparableHNN, Checkpoint]:
    """A trained HNN (eval mode, the saved dtype) and its checkpoint; checks kind and arm.
    ``path`` may be a :class:`Checkpoint` read already."""
    ckpt = load_checkpoint(path, kind=KIND, arm=arm)
    try:
        arch = HNNArchitecture(**ckpt.config["architecture"])
        dtype = ckpt.tensors["q_mean"].dtype
    except (KeyError, TypeError) as exc:
        raise InputError(f"{ckpt.path} has an incomplete hnn config: {exc}") from None
    model = SeparableHNN(arch).to(dtype)
    load_state_checked(model, ckpt)
    return model.eval(), ckpt
