"""The diffusion latent: three representations of a trajectory's states
(:class:`~hamcheck.nn.diffusion_model.DiffusionModel`'s ``representation``).

- ``"absolute"``: each row's state normalised by the training states' mean and std.
- ``"offset"``: each row's deviation s_t - s_0 from the initial state, scaled per dimension
  by the deviations' RMS (zero mean, so row 0 is exactly 0). The network still reads the
  absolute initial state: the clean row-0 token carries s_0 normalised as in "absolute".
  Within a trajectory the arm moves little compared with the spread of initial states, so
  in "absolute" the dynamics are a small signal on a large offset that the network must
  copy exactly; in "offset" holding still is the zero latent and the scale is the motion's.
- ``"velocity"``: each row's average velocity (s_t - s_0) / t since the initial state (t in
  training steps), normalised by its mean and std. In "offset" the deviation grows with t,
  so early rows are a ~1 % signal under the same noise as late ones; the average velocity is
  of one size at every row, and near t = 0 it is the instantaneous rate (M⁻¹p0, τ0 - ∂H/∂q),
  a function of the initial state the network reads clean. Row 0 decodes to s_0 exactly.
  With a velocity prior the latent is that average velocity minus a baseline b(s_0): the
  initial velocity A(q_0)p_0 of :class:`hamcheck.nn.velocity_prior.VelocityPrior` on the q
  rows, 0 on the p rows. The prior is fitted to the training data before the network; the
  network then models what it leaves (the torques' and forces' effect), and a latent of its
  mean decodes to constant velocity with the learnt velocity.

Each representation is a stateless object given the normalisers and the baseline by the
model: the statistics stay buffers of the model, under the checkpoint keys they always had.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from hamcheck.nn.diffusion_core import StateNormaliser

#: b(s_0) [B, S] of initial states s_0 [B, S] (:meth:`DiffusionModel.baseline`).
Baseline = Callable[[torch.Tensor], torch.Tensor]


def elapsed(pos: torch.Tensor | None, s: torch.Tensor) -> torch.Tensor:
    """Time since row 0 in training steps, [N] or [B, N], for rows of s [B, N, S];
    ``pos`` None means the training spacing (row i at i)."""
    if pos is None:
        return torch.arange(s.shape[1], device=s.device, dtype=s.dtype)
    return pos[..., : s.shape[1]].to(device=s.device, dtype=s.dtype)


def _initial_rows(s0: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """s0 [B, S] -> [r·B, 1, S] in z's dtype, for latents z of r copies of each trajectory."""
    reps = z.shape[0] // s0.shape[0]
    return (s0.repeat_interleave(reps, 0) if reps > 1 else s0).unsqueeze(1).to(z.dtype)


class Latent:
    """One representation: the map between physical states and the latent, given the model's
    normaliser of the latent (``latent``) and its baseline."""

    #: The model's attribute holding the latent's statistics (their checkpoint key prefix).
    normaliser = "states"

    def fit(self, latent: StateNormaliser, s: torch.Tensor, baseline: Baseline) -> None:
        """Fit ``latent`` to training trajectories s [B, T, S] (physical)."""
        raise NotImplementedError

    def encode(
        self,
        latent: StateNormaliser,
        s: torch.Tensor,
        s0: torch.Tensor,
        pos: torch.Tensor | None,
        baseline: Baseline,
    ) -> torch.Tensor:
        """Physical states s [B, N, S] of trajectories starting at s0 [B, S] -> latent."""
        raise NotImplementedError

    def decode(
        self,
        latent: StateNormaliser,
        z: torch.Tensor,
        s0: torch.Tensor,
        pos: torch.Tensor | None,
        baseline: Baseline,
    ) -> torch.Tensor:
        """Latent z [r·B, N, S] (r copies of each of the B trajectories) -> physical states."""
        raise NotImplementedError

    def step_scale(
        self, states: StateNormaliser, latent: StateNormaliser, pos: torch.Tensor | None
    ) -> torch.Tensor | None:
        """∂z/∂a against the absolutely normalised state a; None where they are the same."""
        raise NotImplementedError


class AbsoluteLatent(Latent):
    """z = the normalised state; its normaliser is the model's ``states``."""

    def fit(self, latent, s, baseline):
        return None  # the states' statistics, which the model fits whatever the latent

    def encode(self, latent, s, s0, pos, baseline):
        return latent.normalise(s)

    def decode(self, latent, z, s0, pos, baseline):
        return latent.unnormalise(z)

    def step_scale(self, states, latent, pos):
        return None


class OffsetLatent(Latent):
    """z = (s_t - s_0) / RMS of the training deviations."""

    normaliser = "offsets"

    def fit(self, latent, s, baseline):
        latent.fit(s - s[:, :1], centred=False)

    def encode(self, latent, s, s0, pos, baseline):
        return latent.normalise(s - s0.unsqueeze(1).to(s.dtype))

    def decode(self, latent, z, s0, pos, baseline):
        return latent.unnormalise(z) + _initial_rows(s0, z)

    def step_scale(self, states, latent, pos):
        return states.std / latent.std


class VelocityLatent(Latent):
    """z = the normalised average velocity (s_t - s_0) / t less the baseline b(s_0)."""

    normaliser = "velocities"

    def fit(self, latent, s, baseline):
        t = elapsed(None, s)[1:]
        average = (s[:, 1:] - s[:, :1]) / t.unsqueeze(-1)
        latent.fit(average - baseline(s[:, 0]).unsqueeze(1))

    def encode(self, latent, s, s0, pos, baseline):
        delta = s - s0.unsqueeze(1).to(s.dtype)
        t = elapsed(pos, s).unsqueeze(-1)
        average = delta / torch.where(t > 0, t, torch.ones_like(t))  # row 0: 0 / 1
        return latent.normalise(average - baseline(s0).unsqueeze(1).to(s.dtype))

    def decode(self, latent, z, s0, pos, baseline):
        s0 = _initial_rows(s0, z)
        if pos is not None and pos.ndim == 2 and pos.shape[0] != z.shape[0]:
            pos = pos.repeat_interleave(z.shape[0] // pos.shape[0], 0)
        t = elapsed(pos, z).unsqueeze(-1)
        average = latent.unnormalise(z) + baseline(s0[:, 0]).unsqueeze(1)
        return average * t + s0

    def step_scale(self, states, latent, pos):
        if pos is None:
            raise ValueError("the velocity latent's step scale depends on the rows' positions")
        t = pos.to(states.std).unsqueeze(-1)
        ratio = states.std / latent.std
        return torch.where(t > 0, ratio / torch.where(t > 0, t, 1), torch.zeros_like(t))


LATENTS: dict[str, Latent] = {
    "absolute": AbsoluteLatent(),
    "offset": OffsetLatent(),
    "velocity": VelocityLatent(),
}
REPRESENTATIONS = tuple(LATENTS)
