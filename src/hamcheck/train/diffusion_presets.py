"""Presets of the diffusion generators: ``tiny`` (tests, seconds), ``cpu`` (a 2-core machine,
under an hour) and ``paper`` (Tables 1-3 exactly, for a GPU). No torch import here.

Training length is in optimiser steps (``steps``), not epochs: the paper's 3000 epochs over
40k trajectories at batch 128 are ~940k steps. ``query_fractions`` scales the paper's
N_q ∈ {100, ..., 1000} to a dataset of any length T (N_q = round(f·T)).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

PAPER_QUERY_FRACTIONS = tuple(j / 10 for j in range(1, 11))  # N_q = 100..1000 of T = 1000


@dataclass(frozen=True)
class DiffusionTraining:
    """Optimisation settings shared by the DPF and the Transformer."""

    batch_size: int
    steps: int
    lr: float
    warmup: int
    min_lr: float = 1e-6
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    checkpoint_every: int = 1000
    diffusion_steps: int = 1000
    # Row 0 (the initial state, always known when sampling) enters clean, as a token of
    # diffusion step 0, in the queries and (DPF) the context, and is left out of the loss.
    # False = Algorithm 1 verbatim (row 0 noised like the rest).
    clean_observed: bool = True
    # How a trajectory sits in the latent (hamcheck.nn.diffusion_model): "velocity" = the
    # average velocity since the initial state, "offset" = the deviation from it,
    # "absolute" = the normalised state itself (the first shipped checkpoints; it follows
    # (q0, p0) poorly at the cpu scale, see docs/results.md). The paper says only
    # "normalized state". docs/diffusion.md, "Learning the motion at CPU scale", has the
    # ablation behind the default.
    representation: str = "velocity"
    # The network's target: "v" (v-prediction) or "epsilon" (the paper's noise prediction,
    # whose first DDIM clean estimate is only the clip; hamcheck.nn.diffusion_model).
    prediction: str = "v"
    # Steps of fitting the velocity prior (hamcheck.nn.velocity_prior) before the network:
    # the velocity latent is then measured from the learnt initial velocity A(q0)p0.
    # 0 = no prior (the latent is the average velocity itself).
    velocity_prior_steps: int = 0


@dataclass(frozen=True)
class DPFPreset:
    name: str
    training: DiffusionTraining
    latents: int
    dim: int
    encoder_self_blocks: int
    decoder_self_blocks: int
    heads: int
    head_dim: int
    ff_mult: int
    adaln_dim: int
    step_bands: int = 64
    time_bands: int = 32
    query_fractions: tuple[float, ...] = PAPER_QUERY_FRACTIONS
    # "independent": context noised with its own ε_c (eq. 6-7 as written); "shared": the
    # context pairs are the noisy queries themselves, as they are at sampling time.
    context_noise: str = "independent"
    # Every decoder block's AdaLN also reads the clean initial state and τ_0 (hamcheck.nn
    # .perceiver); the paper's conditioning is causal only.
    initial_conditioning: bool = False
    # Which N_q rows of a trajectory are the queries of a step: "prefix" (the first N_q,
    # Algorithm 1) or "random" (row 0 and N_q - 1 other rows drawn at random, in order):
    # a field can be queried anywhere, and short query sets then still cover every time.
    query_rows: str = "prefix"
    # Every decoder block's AdaLN also reads the query's own torque and time (hamcheck.nn
    # .perceiver): the causal path carries the previous query row's torque only.
    row_conditioning: bool = False

    kind = "dpf"

    def architecture(self, dof: int, tau_dim: int) -> dict[str, Any]:
        return {
            "state_dim": 2 * dof,
            "tau_dim": tau_dim,
            "latents": self.latents,
            "dim": self.dim,
            "encoder_self_blocks": self.encoder_self_blocks,
            "decoder_self_blocks": self.decoder_self_blocks,
            "heads": self.heads,
            "head_dim": self.head_dim,
            "ff_mult": self.ff_mult,
            "step_bands": self.step_bands,
            "time_bands": self.time_bands,
            "adaln_dim": self.adaln_dim,
            "diffusion_steps": self.training.diffusion_steps,
            "initial_conditioning": self.initial_conditioning,
            "row_conditioning": self.row_conditioning,
        }

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class TransformerPreset:
    name: str
    training: DiffusionTraining
    length: int
    dim: int
    layers: int
    heads: int
    head_dim: int
    ff_mult: int
    step_bands: int = 64
    time_bands: int = 32
    initial_conditioning: bool = False  # every token reads the initial state (nn.transformer)

    kind = "transformer"

    def architecture(self, dof: int, tau_dim: int) -> dict[str, Any]:
        return {
            "state_dim": 2 * dof,
            "tau_dim": tau_dim,
            "length": self.length,
            "dim": self.dim,
            "layers": self.layers,
            "heads": self.heads,
            "head_dim": self.head_dim,
            "ff_mult": self.ff_mult,
            "step_bands": self.step_bands,
            "time_bands": self.time_bands,
            "diffusion_steps": self.training.diffusion_steps,
            "initial_conditioning": self.initial_conditioning,
        }

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


_TINY_TRAINING = DiffusionTraining(
    batch_size=8, steps=20, lr=1e-3, warmup=5, ema_decay=0.9, checkpoint_every=10,
    velocity_prior_steps=20,
)  # fmt: skip
# The velocity prior of the cpu preset: 20000 steps of 4096 rows, 8 min on the idle 2-core
# machine; the shipped priors' median errors are 0.01 % (2dof) and 2.5 % (3dof).
CPU_PRIOR_STEPS = 20_000
# cpu: ~0.16 s (DPF, batch 48 of random query rows) / ~0.17 s (Transformer, batch 8) per
# step on the idle 2-core machine at 2 threads, so 6000 steps are ~17 min. The first
# shipped models' lr 5e-4 learnt 2-4x slower (docs/diffusion.md, "Learning the motion at
# CPU scale"); both take 2e-3.
_CPU_TRAINING = DiffusionTraining(
    batch_size=48, steps=6000, lr=2e-3, warmup=300, ema_decay=0.999, checkpoint_every=500,
    velocity_prior_steps=CPU_PRIOR_STEPS,
)  # fmt: skip
# Table 2: AdamW 1e-4, warmup 1000, batch 128, clip 1.0; the paper's own target and latent
# (noise prediction of the normalised state), plus the clean row-0 token.
_PAPER_TRAINING = DiffusionTraining(
    batch_size=128, steps=940_000, lr=1e-4, warmup=1000, ema_decay=0.9999,
    checkpoint_every=5000, representation="absolute", prediction="epsilon",
)  # fmt: skip
# N_q of a step for random query rows: 100-300 of T = 1000 rows, so a step costs about what
# the paper's prefixes of 100-1000 rows cost at a third of the batch.
CPU_QUERY_FRACTIONS = (0.1, 0.2, 0.3)

DPF_PRESETS: dict[str, DPFPreset] = {
    "tiny": DPFPreset(
        name="tiny", training=_TINY_TRAINING, latents=8, dim=32, encoder_self_blocks=1,
        decoder_self_blocks=1, heads=2, head_dim=16, ff_mult=2, adaln_dim=32,
        step_bands=8, time_bands=8, initial_conditioning=True, query_rows="random",
        query_fractions=CPU_QUERY_FRACTIONS, row_conditioning=True,
    ),
    "cpu": DPFPreset(
        name="cpu", training=_CPU_TRAINING, latents=32, dim=64, encoder_self_blocks=2,
        decoder_self_blocks=1, heads=4, head_dim=16, ff_mult=2, adaln_dim=64,
        initial_conditioning=True, query_rows="random", query_fractions=CPU_QUERY_FRACTIONS,
        row_conditioning=True,
    ),
    "paper": DPFPreset(  # Table 1
        name="paper", training=_PAPER_TRAINING, latents=256, dim=256, encoder_self_blocks=8,
        decoder_self_blocks=4, heads=8, head_dim=32, ff_mult=4, adaln_dim=256,
    ),
}  # fmt: skip

TRANSFORMER_PRESETS: dict[str, TransformerPreset] = {
    "tiny": TransformerPreset(
        name="tiny", training=_TINY_TRAINING, length=32, dim=32, layers=1, heads=2,
        head_dim=16, ff_mult=2, step_bands=8, time_bands=8, initial_conditioning=True,
    ),
    "cpu": TransformerPreset(
        name="cpu", training=replace(_CPU_TRAINING, batch_size=8), length=1000, dim=64,
        layers=2, heads=4, head_dim=16, ff_mult=2, initial_conditioning=True,
    ),
    "paper": TransformerPreset(  # Table 3
        name="paper", training=_PAPER_TRAINING, length=1000, dim=256, layers=4, heads=8,
        head_dim=32, ff_mult=4,
    ),
}  # fmt: skip

DIFFUSION_PRESETS = {"dpf": DPF_PRESETS, "transformer": TRANSFORMER_PRESETS}


def diffusion_preset(kind: str, name: str) -> DPFPreset | TransformerPreset:
    from hamcheck.errors import InputError

    table = DIFFUSION_PRESETS.get(kind)
    if table is None:
        raise InputError(
            f"no diffusion presets for {kind!r}; known: {', '.join(DIFFUSION_PRESETS)}"
        )
    if name not in table:
        raise InputError(f"unknown {kind} preset {name!r}; choose one of {', '.join(table)}")
    return table[name]
