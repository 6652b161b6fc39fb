"""Can the simplest diffusion model learn the motion in minutes? A per-row MLP denoiser.

CPU-scale feasibility check for the diffusion generators. Each row t of a trajectory is
denoised on its own: an MLP (3 hidden layers of 256, SiLU) sees that row's noisy latent, the
diffusion step encoding, s_0, t/T, τ_0 and τ_t (all normalised) and predicts v (cosine schedule,
K = 1000). The clean latent is the average velocity (s_t - s_0) / (t·Δt), s = [q, p], normalised
per dimension over the training set, so s_t = s_0 + t·Δt·velocity and row 0 is s_0 exactly.
Training draws random (trajectory, row t >= 1) pairs for ``--seconds`` of wall time (or
``--steps``); sampling is DDIM 20 steps, η = 0, with each row's own noise. It prints median
NMSE_q and NMSE_p on the sinusoidal test set (16 trajectories, seed 1000, as ``hamcheck eval``
draws it) over the first L rows, beside holding the first state still.

    python scripts/pointwise_diffusion_check.py --data train.h5 [--seconds 180 | --steps N]
        [--batch 4096] [--threads 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch
from torch import nn

import hamcheck.data
from hamcheck.metrics import nmse
from hamcheck.nn.diffusion_core import CosineSchedule, StateNormaliser, fourier_step_encoding
from hamcheck.types import Trajectories

LENGTHS = (50, 100, 250, 500, 1000)
DDIM_STEPS = 20
HIDDEN = 256


def average_velocity(s: np.ndarray, dt: float) -> np.ndarray:
    """(s_t - s_0) / (t·Δt) for rows t >= 1, in float64: s_1 - s_0 is tiny beside s."""
    t = np.arange(1, s.shape[1], dtype=np.float64)[None, :, None]
    return (s[:, 1:] - s[:, :1]) / (t * dt)


class Denoiser(nn.Module):
    def __init__(self, state_dim: int, tau_dim: int) -> None:
        super().__init__()
        width = state_dim + 128 + state_dim + 1 + 2 * tau_dim  # latent, step, s0, t/T, τ0, τt
        layers: list[nn.Module] = []
        for i in range(3):
            layers += [nn.Linear(width if i == 0 else HIDDEN, HIDDEN), nn.SiLU()]
        self.net = nn.Sequential(*layers, nn.Linear(HIDDEN, state_dim))

    def forward(self, x: torch.Tensor, k: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([x, fourier_step_encoding(k), cond], dim=-1))


def conditions(s0, tau0, taut, t, horizon, norms) -> torch.Tensor:
    """Per-row conditioning [B, ...]: s_0, t/T, τ_0, τ_t (normalised)."""
    state, torque = norms
    frac = (t.to(torch.float32) / horizon).unsqueeze(-1)
    return torch.cat(
        [state.normalise(s0), frac, torque.normalise(tau0), torque.normalise(taut)], -1
    )


@torch.no_grad()
def ddim(model, schedule, cond, generator) -> torch.Tensor:
    """DDIM, η = 0, from each row's own noise; v -> (x0, ε) by the v-parametrisation."""
    x = torch.randn(cond.shape[0], model.net[-1].out_features, generator=generator)
    ks = torch.linspace(schedule.steps - 1, 0, DDIM_STEPS).round().long()
    for i, k in enumerate(ks.tolist()):
        alpha_bar = schedule.alpha_bar(k).float()
        alpha_bar_next = schedule.alpha_bar(ks[i + 1] if i + 1 < len(ks) else -1).float()
        v = model(x, torch.full((x.shape[0],), k), cond)
        x0 = alpha_bar.sqrt() * x - (1 - alpha_bar).sqrt() * v
        eps = (1 - alpha_bar).sqrt() * x + alpha_bar.sqrt() * v
        x = alpha_bar_next.sqrt() * x0 + (1 - alpha_bar_next).sqrt() * eps
    return x


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="training HDF5 from `hamcheck simulate`")
    parser.add_argument("--seconds", type=float, default=180.0, help="training wall-time budget")
    parser.add_argument("--steps", type=int, help="train this many steps instead of --seconds")
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)

    train = hamcheck.data.load(args.data)
    arm, dt, horizon = train.meta["arm"], train.dt, train.length
    s = np.concatenate([train.q, train.p], axis=-1)
    vel = torch.from_numpy(average_velocity(s, dt)).float()  # [N, T-1, 2d]
    s0 = torch.from_numpy(s[:, 0]).float()
    tau = torch.from_numpy(train.tau).float()
    norms = (StateNormaliser(s.shape[-1]), StateNormaliser(tau.shape[-1]))
    norms[0].fit(torch.from_numpy(s).float())
    norms[1].fit(tau)
    vel_norm = StateNormaliser(s.shape[-1])
    vel_norm.fit(vel)
    x0_all = vel_norm.normalise(vel)

    schedule = CosineSchedule()
    model = Denoiser(s.shape[-1], tau.shape[-1])
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr)
    step, losses, start = 0, [], time.perf_counter()
    while True:
        elapsed = time.perf_counter() - start
        # Cosine decay over whichever budget ends training: steps or wall time.
        frac = step / args.steps if args.steps else elapsed / args.seconds
        if frac >= 1:
            break
        for group in opt.param_groups:
            group["lr"] = args.lr * 0.5 * (1 + math.cos(math.pi * frac))
        n = torch.randint(train.n, (args.batch,))
        t = torch.randint(1, horizon, (args.batch,))
        x0 = x0_all[n, t - 1]
        k = torch.randint(schedule.steps, (args.batch,))
        noise = torch.randn_like(x0)
        alpha_bar = schedule.alpha_bar(k, like=x0).unsqueeze(-1)
        target = alpha_bar.sqrt() * noise - (1 - alpha_bar).sqrt() * x0
        cond = conditions(s0[n], tau[n, 0], tau[n, t], t, horizon, norms)
        loss = (model(schedule.add_noise(x0, noise, k), k, cond) - target).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
        step += 1
    wall = time.perf_counter() - start

    test = hamcheck.data.simulate(arm, "sinusoidal", n=16, length=1000, seed=1000, progress=False)
    if not math.isclose(test.dt, dt):
        raise SystemExit(f"test dt {test.dt} differs from training dt {dt}")
    n_test, length, d = test.n, test.length, test.dof
    s_test = np.concatenate([test.q, test.p], axis=-1)
    rows = torch.arange(1, length).repeat(n_test)  # rows 1..T-1 of each trajectory
    traj = torch.arange(n_test).repeat_interleave(length - 1)
    ts0, ttau = torch.from_numpy(s_test[:, 0]).float(), torch.from_numpy(test.tau).float()
    cond = conditions(ts0[traj], ttau[traj, 0], ttau[traj, rows], rows, horizon, norms)
    generator = torch.Generator().manual_seed(args.seed + 1)
    vel_hat = vel_norm.unnormalise(ddim(model, schedule, cond, generator)).double().numpy()
    t_dt = np.arange(1, length)[None, :, None] * test.dt
    pred_s = np.concatenate(
        [s_test[:, :1], s_test[:, :1] + t_dt * vel_hat.reshape(n_test, length - 1, -1)], axis=1
    )
    pred = Trajectories(pred_s[..., :d], pred_s[..., d:], test.tau, test.dt)
    held = Trajectories(*(np.repeat(x[:, :1], length, axis=1) for x in (test.q, test.p)),
                        test.tau, test.dt)  # fmt: skip

    print(f"arm {arm}, {train.n} training trajectories x {horizon} rows, batch {args.batch}")
    print(f"trained {step} steps in {wall:.1f} s ({step / wall:.1f} steps/s), "
          f"final loss (mean of last 50) {np.mean(losses[-50:]):.4f}")  # fmt: skip
    print("\n| L | NMSE_q | NMSE_p | hold NMSE_q | hold NMSE_p |\n|---|---|---|---|---|")
    for L in LENGTHS:
        ours, still = nmse(pred.window(L), test.window(L)), nmse(held.window(L), test.window(L))
        print(f"| {L} | {np.median(ours['q']):.4f} | {np.median(ours['p']):.4f} "
              f"| {np.median(still['q']):.4f} | {np.median(still['p']):.4f} |")  # fmt: skip


if __name__ == "__main__":
    main()
