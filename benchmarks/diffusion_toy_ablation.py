"""Toy check of two diffusion design choices (docs/diffusion.md): row-0 conditioning, clip.

Trains the tiny DPF for 1500 steps (batch 32) on exact oscillator trajectories
(tests/diffusion_helpers.py) with and without clean observed rows, then samples 32 held-out
trajectories with clip="data" and clip=5, unguided and guided by the true Hamiltonian;
prints the q RMSE to the true trajectories. ~3 min on one CPU thread.

    python benchmarks/diffusion_toy_ablation.py
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src"), str(ROOT / "tests")]


def main() -> None:
    from diffusion_helpers import oscillator_data, quadratic_h, request_from
    from hamcheck.generators.dpf import DPF
    from hamcheck.guidance.gradient import GradientGuidance
    from hamcheck.guidance.snis import SNISGuidance
    from hamcheck.train.diffusion_presets import DPF_PRESETS
    from hamcheck.train.diffusion_training import train_diffusion

    torch.set_num_threads(1)
    train, test = oscillator_data(n=512, seed=0), oscillator_data(n=32, seed=1)
    request = request_from(test, n=32, length=40, seed=0)
    guidance = {
        "none": lambda: None,
        "gradient": lambda: GradientGuidance(quadratic_h, eta=0.05, inner_steps=5),
        "snis": lambda: SNISGuidance(quadratic_h, m=4),
    }
    base = DPF_PRESETS["tiny"]
    with tempfile.TemporaryDirectory() as tmp:
        for clean in (True, False):
            preset = dataclasses.replace(
                base, training=dataclasses.replace(base.training, clean_observed=clean)
            )
            out = Path(tmp) / f"toy_{clean}.pt"
            train_diffusion(train, preset, out, steps=1500, batch_size=32, progress=False)
            for clip in ("data", 5.0):
                gen = DPF.load(None, out, clip=clip)
                for name, make in guidance.items():
                    traj = gen.sample(request, make())
                    rmse = np.sqrt(((traj.q - test.q) ** 2).mean())
                    print(f"clean_observed={clean} clip={clip} {name:8} rmse_q {rmse:.4f}")


if __name__ == "__main__":
    main()
