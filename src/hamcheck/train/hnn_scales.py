"""Rewriting an HNN checkpoint's robust-HamRes scales (``hamcheck train hnn-scales``) from its
training data, for checkpoints whose ``residual_scales`` have the old definition (σ_p = std
of τ − ṗ): only that config entry changes, the weights stay as they are."""

from __future__ import annotations

from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hamcheck.errors import InputError
from hamcheck.files import data_sha256, file_sha256, hamcheck_version
from hamcheck.nn.checkpoint import load_checkpoint, save_checkpoint
from hamcheck.nn.hnn import KIND
from hamcheck.train.hnn import (
    LOSS_SCALE_DEFINITION,
    SIGMA_DEFINITION,
    central_difference_targets,
    hamres_scales,
    target_scales,
)
from hamcheck.train.presets import HNNPreset


def recompute_residual_scales(
    path: str | Path, traj: Any, command: str | None = None, arm: Any = None
) -> dict[str, Any]:
    """Rewrite the ``residual_scales`` of HNN checkpoint ``path`` from its training data.

    For checkpoints written before the scales had a ``version`` (σ_p from τ − ṗ). ``traj``
    must be the data the checkpoint was trained on (its recorded hash is checked); the
    training states are rebuilt from the recorded held-out indices and the preset's stride,
    and an old record must be reproduced from them exactly before it is replaced. Only the
    config's ``residual_scales`` (and a ``loss_scales`` entry, the old values, which were the
    loss's weights) change: the tensors and the optimizer state are written back untouched.
    The new record keeps the old one and the previous file's sha256 under ``recomputed``.
    Returns the new record.
    """
    from hamcheck.metrics.scales import is_current

    ckpt = load_checkpoint(path, kind=KIND, arm=arm)
    cfg = ckpt.config
    if cfg["data"]["sha256"] != data_sha256(traj):
        raise InputError(f"{ckpt.path} was not trained on this data (data hash differs)")
    defaults = {f.name: f.default for f in fields(HNNPreset) if f.default is not MISSING}
    preset = HNNPreset(**{**defaults, **cfg["preset"]})
    val = np.asarray(cfg["data"]["val_indices"], dtype=int)
    train_idx = np.setdiff1d(np.arange(traj.n), val)
    targets = central_difference_targets(traj.select(train_idx), preset.time_stride)
    if len(targets) != cfg["data"]["n_train_states"]:
        raise InputError(f"{ckpt.path}: the rebuilt training set has {len(targets)} states, "
                         f"the checkpoint records {cfg['data']['n_train_states']}")  # fmt: skip
    old = cfg.get("residual_scales") or {}
    has_old = isinstance(old, dict) and {"sigma_q", "sigma_p"} <= old.keys()
    if has_old and not is_current(old):  # the old definition, the loss's weights: reproduce
        dtype = {"float32": torch.float32, "float64": torch.float64}[preset.dtype]
        qdot, force = (torch.from_numpy(x).to(dtype) for x in (targets.qdot, targets.force))
        again = {"sigma_q": target_scales(qdot, preset.scale_floor).tolist(),
                 "sigma_p": target_scales(force, preset.scale_floor).tolist()}  # fmt: skip
        for key, values in again.items():
            if not np.allclose(values, old[key], rtol=1e-6, atol=0):
                raise InputError(
                    f"{ckpt.path}: its recorded {key} {old[key]} is not reproduced from this "
                    f"data ({values}); not rewritten"
                )
        if "loss_scales" not in cfg:
            ones = [1.0] * traj.dof
            cfg["loss_scales"] = {
                "q": old["sigma_q"] if preset.normalize_targets else ones,
                "p": old["sigma_p"] if preset.normalize_targets else ones,
                "definition": LOSS_SCALE_DEFINITION,
            }
    record = {**hamres_scales(targets, preset.scale_floor), "definition": SIGMA_DEFINITION}
    record["recomputed"] = {
        "previous": old,
        "previous_file_sha256": file_sha256(ckpt.path),
        "command": command,
        "hamcheck": hamcheck_version(),
    }
    cfg["residual_scales"] = record
    save_checkpoint(ckpt.path, KIND, cfg, ckpt.tensors, ckpt.optimizer)
    return record
