"""Training presets: ``tiny`` (tests, seconds), ``cpu`` (a 2-core machine, well under an hour)
and ``paper`` (Appendix A / Table 2 exactly, for a GPU).

Presets are plain frozen dataclasses, one table per model kind, so the DPF and Transformer
loops add their own dataclass and table to :data:`PRESETS` without touching the HNN's.
No torch import here: the CLI can list presets cheaply.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from hamcheck.errors import InputError


@dataclass(frozen=True)
class HNNPreset:
    """Everything that decides an HNN training run, besides the data and the seed.

    ``time_stride`` keeps every k-th interior state of each trajectory: at Δt = 2e-4 s
    neighbouring states are nearly identical, so striding buys epochs, not information loss.
    ``normalize_targets`` divides each dimension of both residuals of eq. 10 by the std of its
    target (q̇ or τ − ṗ), so joints and the two equations weigh the same; off = eq. 10 verbatim.
    ``scale_floor`` floors each of those stds at that fraction of the equation's largest one
    (a dimension whose target is identically zero must not be scaled by its noise), and
    likewise the robust-HamRes scales the checkpoint records (std of q̇ and of ṗ).
    """

    name: str
    width: int
    depth: int
    batch_size: int
    epochs: int
    lr: float
    min_lr: float = 1e-6
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    val_fraction: float = 0.1
    time_stride: int = 1
    normalize_targets: bool = True
    scale_floor: float = 0.1
    dtype: str = "float32"
    kinetic: str = "mlp"  # HNNArchitecture.kinetic: "mlp" (paper), "quadratic" or "mass"
    features: str = "normalised"  # HNNArchitecture.features: "normalised" (paper) or "trig"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# Sizes (timed on the 2-core CPU, one double-backprop step, batch B):
#   tiny 32x2, B=256: < 2 ms/step -> a few seconds per test run;
#   cpu 128x3, B=1024: ~14 ms/step (~70k states/s) -> 200 epochs over ~200k states in ~10 min;
#   paper 1024x4, B=8192: ~9 s/step on this CPU, i.e. a GPU job (Table 2: 1000 epochs).
HNN_PRESETS: dict[str, HNNPreset] = {
    "tiny": HNNPreset(
        name="tiny", width=32, depth=2, batch_size=256, epochs=30, lr=1e-2, time_stride=4
    ),
    "cpu": HNNPreset(
        name="cpu", width=128, depth=3, batch_size=1024, epochs=200, lr=1e-3, time_stride=4
    ),
    "paper": HNNPreset(
        name="paper",
        width=1024,
        depth=4,
        batch_size=8192,
        epochs=1000,
        lr=3e-4,
        time_stride=1,
        normalize_targets=False,
    ),
}

PRESETS: dict[str, dict[str, Any]] = {"hnn": HNN_PRESETS}


def get_preset(kind: str, name: str, **overrides: Any) -> Any:
    """The preset ``name`` for model ``kind``, with ``overrides`` (None values ignored)."""
    table = PRESETS.get(kind)
    if table is None:
        raise InputError(f"no presets for model kind {kind!r}; known: {', '.join(PRESETS)}")
    if name not in table:
        raise InputError(f"unknown {kind} preset {name!r}; choose one of {', '.join(table)}")
    changes = {k: v for k, v in overrides.items() if v is not None}
    return replace(table[name], **changes) if changes else table[name]


# The diffusion generators' tables live in their own module (no torch there either).
from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS  # noqa: E402

PRESETS.update({"dpf": DPF_PRESETS, "transformer": TRANSFORMER_PRESETS})
