"""A trained diffusion generator's model: network + normalisation + schedule, one module.

Everything a checkpoint must carry to sample lives here as parameters or buffers (state and
torque statistics) or in :meth:`DiffusionModel.config` (kind, architecture, Δt of the
training data), so ``DiffusionModel.from_config(config)`` + ``load_state_dict`` rebuilds it.

Three representations of a trajectory in the diffusion latent (``representation``):
"absolute", "offset" and "velocity", the last optionally measured from a learnt velocity
prior; :mod:`hamcheck.nn.diffusion_latent` defines them and says why each exists.

Two targets of the network (``prediction``): ``"epsilon"`` (the paper: the noise) and
``"v"`` (Salimans & Ho's v = √ᾱ ε - √(1-ᾱ) s_0). The sampler always receives ε̂
(:meth:`DiffusionModel.eps`). With ε-prediction the clean estimate at the first DDIM step
(√ᾱ ≈ 5e-5) is ε̂'s error x 2·10⁴, i.e. whatever the clip allows; v-prediction gives the
clean estimate directly there (x̂0 ≈ -v̂), with no amplification.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from hamcheck.nn.diffusion_core import CosineSchedule, SamplingCache, StateNormaliser
from hamcheck.nn.diffusion_latent import LATENTS, REPRESENTATIONS
from hamcheck.nn.perceiver import PerceiverConfig, PerceiverDenoiser
from hamcheck.nn.transformer import TransformerConfig, TransformerDenoiser
from hamcheck.nn.velocity_prior import VelocityPrior

PREDICTIONS = ("epsilon", "v")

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
        representation: str = "absolute",
        prediction: str = "epsilon",
        velocity_prior: bool = False,
    ) -> None:
        """``clean_observed``: the network was trained to read the observed rows (the
        initial state) clean, as tokens of diffusion step 0; sampling then feeds them so.
        ``representation``: "absolute", "offset" or "velocity"; ``prediction``: "epsilon"
        or "v"; ``velocity_prior``: the velocity latent's learnt baseline
        (:mod:`hamcheck.nn.diffusion_latent`)."""
        super().__init__()
        _check_options(kind, clean_observed, representation, prediction, velocity_prior)
        self.clean_observed = bool(clean_observed)
        self.representation = representation
        self.prediction = prediction
        # The representation's maps, stateless: the latent's statistics stay this module's
        # buffers, under the checkpoint keys they always had.
        self._latent_codec = LATENTS[representation]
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
        # "offsets" / "velocities" only for their representation: the others load strictly.
        if self._latent_codec.normaliser != "states":
            setattr(self, self._latent_codec.normaliser, StateNormaliser(self.arch.state_dim))
        # Only when on: checkpoints without a prior load strictly.
        self.prior = VelocityPrior(self.dof) if velocity_prior else None
        self.schedule = CosineSchedule(self.arch.diffusion_steps)

    def config(self) -> dict[str, Any]:
        return {
            "network": self.kind,
            "architecture": self.arch.to_dict(),
            "dof": self.dof,
            "dt_train": self.dt_train,
            "clean_observed": self.clean_observed,
            "representation": self.representation,
            "prediction": self.prediction,
            "velocity_prior": self.prior is not None,
        }

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> DiffusionModel:
        return cls(
            config["network"],
            config["architecture"],
            config["dof"],
            config["dt_train"],
            config.get("clean_observed", False),
            config.get("representation", "absolute"),
            config.get("prediction", "epsilon"),
            config.get("velocity_prior", False),
        )

    def fit_normalisation(self, q: torch.Tensor, p: torch.Tensor, tau: torch.Tensor) -> None:
        """Statistics of training trajectories q, p [B, T, d] and tau [B, T, dτ]; a velocity
        prior must be fitted first (the latent is what it leaves)."""
        s = torch.cat([q, p], dim=-1)
        self.states.fit(s)
        self.torques.fit(tau)
        self._latent_codec.fit(self.latent, s, self.baseline)

    @property
    def latent(self) -> StateNormaliser:
        """The normaliser of the diffusion latent (its low/high are the sampler's clip)."""
        return getattr(self, self._latent_codec.normaliser)

    def baseline(self, s0: torch.Tensor) -> torch.Tensor:
        """b(s_0) [B, S]: the average velocity per training step that the latent is measured
        from (the prior's A(q_0)p_0·Δt_train on the q rows, 0 on the p rows); 0 without a
        prior."""
        if self.prior is None:
            return torch.zeros_like(s0)
        with torch.no_grad():  # a constant of the latent: guidance differentiates through z only
            qdot = self.prior(s0[..., : self.dof], s0[..., self.dof :]).to(s0.dtype)
        return torch.cat([qdot * self.dt_train, torch.zeros_like(qdot)], dim=-1)

    def encode(
        self, s: torch.Tensor, s0: torch.Tensor, pos: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Physical states s [B, N, S] of trajectories starting at s0 [B, S] -> latent.
        ``pos``: the rows' time positions (``positions``); None = the training spacing."""
        return self._latent_codec.encode(self.latent, s, s0, pos, self.baseline)

    def decode(
        self, z: torch.Tensor, s0: torch.Tensor, pos: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Latent z [r·B, N, S] (r copies of each of the B trajectories) -> physical states."""
        return self._latent_codec.decode(self.latent, z, s0, pos, self.baseline)

    def step_scale(self, pos: torch.Tensor | None = None) -> torch.Tensor | None:
        """∂z/∂a: latent z against the absolutely normalised state a, per dimension [S]
        (per row [N, S] for "velocity", 0 on row 0, at positions ``pos`` [N]); None when
        they are the same."""
        return self._latent_codec.step_scale(self.states, self.latent, pos)

    def condition(self, s0: torch.Tensor) -> torch.Tensor:
        """The clean row-0 token [B, S] the network reads: the normalised absolute s0, in
        both representations (in "absolute" it equals the latent row 0)."""
        return self.states.normalise(s0)

    def positions(self, length: int, dt: float, device: Any = None) -> torch.Tensor:
        """Time positions of rows 0..length-1 at spacing ``dt``, in training steps."""
        return torch.arange(length, device=device, dtype=torch.float32) * (dt / self.dt_train)

    def forward(self, x, k, pos, tau_normalised, context=None, cache=None) -> torch.Tensor:
        """The network's raw output (ε̂ or v̂, per ``prediction``) for tokens x at steps k;
        ``cache`` (sampling): :meth:`prepare` of these positions and torques."""
        if cache is None:  # the training call: a network need not know the sampling cache
            return self.net(x, k, pos, tau_normalised, context)
        return self.net(x, k, pos, tau_normalised, context, cache=cache)

    def prepare(
        self, pos: torch.Tensor, tau_normalised: torch.Tensor, first: torch.Tensor | None = None
    ) -> SamplingCache:
        """The network's per-run constants of sampling (:class:`SamplingCache`): every DDIM
        step reads the same positions pos [B, N] and torques [B, N, dτ]; ``first`` [B, 1, S]
        is the clean row-0 token when the network reads row 0 clean (``clean_observed``)."""
        return self.net.prepare(pos, tau_normalised, first)

    def target(self, s0: torch.Tensor, eps: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """What the network is trained to output for clean latents s0 [B, N, S] noised with
        eps at steps k [B]."""
        if self.prediction == "epsilon":
            return eps
        alpha_bar = self.schedule.alpha_bar(k, like=s0).reshape(-1, *([1] * (s0.ndim - 1)))
        return alpha_bar.sqrt() * eps - (1 - alpha_bar).sqrt() * s0

    def eps(self, x: torch.Tensor, out: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """ε̂ from the network's output ``out`` on tokens x [B, N, S] at per-token steps
        k [B, N] (ε = √ᾱ v + √(1-ᾱ) x for v-prediction)."""
        if self.prediction == "epsilon":
            return out
        alpha_bar = self.schedule.alpha_bar(k, like=x).unsqueeze(-1)
        return alpha_bar.sqrt() * out + (1 - alpha_bar).sqrt() * x


def _check_options(
    kind: str, clean_observed: bool, representation: str, prediction: str, velocity_prior: bool
) -> None:
    """A ValueError for a combination :class:`DiffusionModel` cannot build."""
    if representation not in REPRESENTATIONS:
        raise ValueError(
            f"unknown representation {representation!r}; known: {', '.join(REPRESENTATIONS)}"
        )
    if representation != "absolute" and not clean_observed:
        raise ValueError(f"the {representation} representation needs clean_observed (row 0 is s_0)")
    if prediction not in PREDICTIONS:
        raise ValueError(f"unknown prediction {prediction!r}; known: {', '.join(PREDICTIONS)}")
    if velocity_prior and representation != "velocity":
        raise ValueError("a velocity prior needs the velocity representation")
    if kind not in NETWORKS:
        raise ValueError(f"unknown diffusion network {kind!r}; known: {', '.join(NETWORKS)}")


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
