"""A diffusion generator's checkpoint: its model rebuilt from the recorded config and weights."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.nn.diffusion_model import DiffusionModel


def load_diffusion_checkpoint(
    path: str | Path | Any, kind: str, arm: Any, weights: str = "ema"
) -> tuple[DiffusionModel, Any]:
    """(model in eval mode, checkpoint); ``weights`` = "ema" (default) or "raw". ``path`` may
    be a :class:`~hamcheck.nn.checkpoint.Checkpoint` read already."""
    from hamcheck.nn.checkpoint import load_checkpoint

    ckpt = load_checkpoint(path, kind=kind, arm=arm)
    if weights not in ("ema", "raw"):
        raise InputError(f"weights must be 'ema' or 'raw', got {weights!r}")
    try:
        model = DiffusionModel.from_config(ckpt.config["model"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{ckpt.path} has an incomplete {kind} config: {exc}") from None
    # The training checkpoint keeps both weight sets, each under its own prefix.
    prefix = "ema." if weights == "ema" else "model."
    state = {k[len(prefix) :]: v for k, v in ckpt.tensors.items() if k.startswith(prefix)}
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise InputError(f"{ckpt.path} does not match its own architecture: {first}") from None
    return model.eval(), ckpt
