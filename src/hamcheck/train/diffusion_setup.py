"""What a diffusion training starts from: the untrained model of a preset, its velocity prior
fitted on the data, and the normalisation statistics its checkpoint records
(:mod:`hamcheck.train.diffusion_training` runs the steps)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from hamcheck.nn.diffusion_model import DiffusionModel
from hamcheck.train.diffusion_presets import DPFPreset, TransformerPreset


def new_model(preset: DPFPreset | TransformerPreset, traj: Any, seed: int) -> DiffusionModel:
    """The untrained model of ``preset`` for ``traj``'s arm and time step: the same initial
    weights on every rank (a function of ``seed``), the caller's RNG left as it was."""
    cfg_t = preset.training
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return DiffusionModel(
            preset.kind,
            preset.architecture(traj.dof, traj.tau.shape[2]),
            traj.dof,
            traj.dt,
            clean_observed=cfg_t.clean_observed,
            representation=cfg_t.representation,
            prediction=cfg_t.prediction,
            velocity_prior=cfg_t.velocity_prior_steps > 0,
        )


def normalisation_record(core: DiffusionModel) -> dict[str, Any]:
    """The normalisation statistics a checkpoint records (also kept as buffers)."""
    stats = {
        "state_mean": core.states.mean.tolist(),
        "state_std": core.states.std.tolist(),
        "tau_mean": core.torques.mean.tolist(),
        "tau_std": core.torques.std.tolist(),
    }
    if core.representation == "offset":
        stats["offset_scale"] = core.offsets.std.tolist()
    return stats


def fit_prior(
    core: DiffusionModel, traj: Any, seed: int, steps: int, progress: bool
) -> dict[str, Any]:
    """Fit ``core``'s velocity prior on the float64 trajectories (the finite differences of
    float32 angles would lose the velocity) and measure it on the training rows."""
    from hamcheck.train.velocity_prior import fit_velocity_prior, relative_error

    q, p = torch.as_tensor(traj.q), torch.as_tensor(traj.p)
    clock = time.perf_counter()
    with torch.random.fork_rng(devices=[]):
        losses = fit_velocity_prior(core.prior, q, p, traj.dt, steps, seed=seed, progress=progress)
    return {
        "steps": steps,
        "seconds": round(time.perf_counter() - clock, 3),
        "final_loss": float(np.mean(losses[-50:])),
        "median_relative_error": relative_error(core.prior, q[:64], p[:64], traj.dt),
    }
