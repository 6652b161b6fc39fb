"""The whole ``hamcheck train dpf|transformer`` job: data -> training -> checkpoint -> the
training record beside it (``<checkpoint stem>.train.json``) and the summary line."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.files import atomic_write_text, machine
from hamcheck.train.diffusion_training import DiffusionTrainResult, train_diffusion
from hamcheck.train.throughput import describe


def train_diffusion_from_file(
    data: str | Path, out: str | Path, kind: str, preset_name: str, **kwargs: Any
) -> DiffusionTrainResult:
    """``hamcheck train dpf|transformer``: load the HDF5 dataset, train, write ``out``."""
    from hamcheck.data import load
    from hamcheck.train.diffusion_presets import diffusion_preset

    traj = load(data)
    arm = kwargs.pop("arm", None)
    if arm is None or isinstance(arm, str):  # the recorded arm, or --arm checked by hash
        from hamcheck.arms.record import resolve

        arm = resolve(traj.meta, arm, str(data))
    dof = getattr(arm, "dof", None)
    if dof is not None and dof != traj.dof:
        raise InputError(
            f"{data} holds {traj.dof}-dof trajectories; arm {arm.name!r} has {dof} dof"
        )
    result = train_diffusion(traj, diffusion_preset(kind, preset_name), out, arm=arm, **kwargs)
    if int(os.environ.get("RANK", "0")) == 0:
        write_record(result, out, traj.meta)
    return result


def record_path(checkpoint: str | Path) -> Path:
    """``<checkpoint stem>.train.json``: how a diffusion checkpoint was trained."""
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(f"{checkpoint.stem}.train.json")


def write_record(
    result: DiffusionTrainResult, checkpoint: str | Path, data_meta: dict[str, Any]
) -> Path:
    """The training record beside the checkpoint: commands, wall time, data identity, losses.
    The checkpoint holds the same facts; this file is for people and for the assets test."""
    cfg, training = result.config, result.config["training"]
    losses = np.asarray(result.losses[-50:]) if result.losses else np.asarray([np.nan])
    record = {
        "kind": cfg["model"]["network"],
        "train_command": (training["commands"] or [None])[0],
        "commands": training["commands"],
        "train_seconds": training["seconds"],
        "steps": training["step"],
        "final_loss_mean50": float(losses.mean()),
        "parameters": cfg["parameters"],
        "preset": cfg["preset"]["name"],
        "data_sha256": cfg["data"]["sha256"],
        "data_head": cfg["data"].get("head"),  # hamcheck.files.data_head_sha256
        "data": {k: data_meta.get(k) for k in ("arm", "policy", "seed", "integrator")}
        | {"n": cfg["data"]["n"], "length": cfg["data"]["length"]},
        "torch_threads": training["torch_threads"],
        "throughput": training.get("throughput"),
        "machine": machine(),
    }
    return atomic_write_text(record_path(checkpoint), json.dumps(record, indent=2) + "\n")


def summary(result: DiffusionTrainResult) -> str:
    losses = np.asarray(result.losses[-50:]) if result.losses else np.asarray([np.nan])
    return (
        f"{result.config['model']['network']} ({result.config['parameters']:,} parameters), "
        f"{result.config['training']['step']} steps, final loss {losses.mean():.4f}; "
        f"{describe(result.config['training'].get('throughput'), 'trajectories')}"
    )
