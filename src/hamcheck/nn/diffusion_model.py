"""A trained diffusion generator's model: network + normalisation + schedule, one module.

Everything a checkpoint must carry to sample lives here as parameters or buffers (state and
torque statistics) or in :meth:`DiffusionModel.config` (kind, architecture, Δt of the
training data), so ``DiffusionModel.from_config(config)`` + ``load_state_dict`` rebuilds it.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from hamcheck.nn.diffusion import CosineSchedule, StateNormaliser
from hamcheck.nn.perceiver import PerceiverConfig, PerceiverDenoiser
from hamcheck.nn.transformer import TransformerConfig, TransformerDenoiser

NETWORKS = {
    "dpf": (PerceiverConfig, PerceiverDenoiser),
    "transformer": (TransformerConfig, TransformerDenoiser),
}


class DiffusionModel(nn.Module):
    """ε_θ over normalised states s = [q, p]; time positions are t / Δt_train."""

    def __init__(
        self,
        kind: str,
        architecture: dict[str, Any],
        dof: int,
        dt_train: float,
        clean_observed: bool = True,
    ) -> None:
        """``clean_observed``: the network was trained to read the observed rows (the
        initial state) clean, as tokens of diffusion step 0; sampling then feeds them so."""
        super().__init__()
        self.clean_observed = bool(clean_observed)
        if kind not in NETWORKS:
            raise ValueError(f"unknown diffusion network {kind!r}; known: {', '.join(NETWORKS)}")
        config_cls, net_cls = NETWORKS[kind]
        self.kind = kind
        self.dof = int(dof)
        self.dt_train = float(dt_train)
        self.arch = config_cls(**architecture)
        if self.arch.state_dim != 2 * self.dof:
            raise ValueError(f"state_dim {self.arch.state_dim} != 2 x dof {self.dof}")
        self.net = net_cls(self.arch)
        self.states = StateNormaliser(self.arch.state_dim)
        self.torques = StateNormaliser(self.arch.tau_dim)
        self.schedule = CosineSchedule(self.arch.diffusion_steps)

    def config(self) -> dict[str, Any]:
        return {
            "network": self.kind,
            "architecture": self.arch.to_dict(),
            "dof": self.dof,
            "dt_train": self.dt_train,
            "clean_observed": self.clean_observed,
        }

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> DiffusionModel:
        return cls(
            config["network"],
            config["architecture"],
            config["dof"],
            config["dt_train"],
            config.get("clean_observed", False),
        )

    def fit_normalisation(self, q: torch.Tensor, p: torch.Tensor, tau: torch.Tensor) -> None:
        self.states.fit(torch.cat([q, p], dim=-1))
        self.torques.fit(tau)

    def positions(self, length: int, dt: float, device: Any = None) -> torch.Tensor:
        """Time positions of rows 0..length-1 at spacing ``dt``, in training steps."""
        return torch.arange(length, device=device, dtype=torch.float32) * (dt / self.dt_train)

    def forward(self, x, k, pos, tau_normalised, context=None) -> torch.Tensor:
        return self.net(x, k, pos, tau_normalised, context)


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
