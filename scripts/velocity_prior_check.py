"""How well can the initial velocity q̇0 = M(q0)⁻¹p0 be learnt from data in minutes?

CPU-scale feasibility check behind the diffusion models' velocity prior. Two regressions of
q̇ on (q, p), each trained for ``--seconds`` of wall time on every row of a training file
(targets: central differences of the data's q; no mass matrix):

- ``plain``: an MLP (3 x 256 SiLU) of the normalised (q, p), the way a network with no
  structure sees the initial state;
- ``product``: :class:`hamcheck.nn.velocity_prior.VelocityPrior`, q̇ = A(q) p with A an MLP of
  (q, sin q, cos q), fitted by :func:`hamcheck.train.velocity_prior.fit_velocity_prior`.

On fresh sinusoidal test sets (eval's ``--seeds`` values ``--seeds``, 16 trajectories) it
prints the median relative error of q̇0 and the median NMSE_q of constant-velocity rollouts
q0 + t·q̇0 at 50 / 100 / 250 / 500 rows, beside the same rollout at the data's own first
velocity (q1 - q0)/Δt.

    python scripts/velocity_prior_check.py --data train.h5 [--seconds 90] [--seeds 10,11]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch
from torch import nn

import hamcheck.data
from hamcheck.evaluate.seeds import policy_test_seed
from hamcheck.metrics import nmse
from hamcheck.nn.velocity_prior import VelocityPrior
from hamcheck.train.velocity_prior import finite_difference_pairs, fit_velocity_prior
from hamcheck.types import Trajectories

LENGTHS = (50, 100, 250, 500)


class Plain(nn.Module):
    def __init__(self, q: torch.Tensor, p: torch.Tensor, qdot: torch.Tensor) -> None:
        super().__init__()
        d = q.shape[-1]
        self.stats = [(x.mean(0), x.std(0)) for x in (q, p, qdot)]
        layers: list[nn.Module] = [nn.Linear(2 * d, 256), nn.SiLU()]
        layers += [nn.Linear(256, 256), nn.SiLU(), nn.Linear(256, 256), nn.SiLU()]
        self.net = nn.Sequential(*layers, nn.Linear(256, d))

    def forward(self, q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        (qm, qs), (pm, ps), (vm, vs) = self.stats
        return self.net(torch.cat([(q - qm) / qs, (p - pm) / ps], -1)) * vs + vm


def fit_plain(q, p, dt, seconds: float) -> tuple[Plain, int]:
    qs, ps, vs = finite_difference_pairs(q, p, dt)
    model = Plain(qs, ps, vs)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    start, step = time.perf_counter(), 0
    while (frac := (time.perf_counter() - start) / seconds) < 1:
        for group in opt.param_groups:
            group["lr"] = 1e-3 * 0.5 * (1 + math.cos(math.pi * frac))
        rows = torch.randint(qs.shape[0], (4096,), generator=gen)
        loss = ((model(qs[rows], ps[rows]) - vs[rows]) / model.stats[2][1]).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
    return model.eval(), step


def fit_product(q, p, dt, seconds: float) -> tuple[VelocityPrior, int]:
    """The library's fit, its step count calibrated to ``seconds`` by a short timed run."""
    probe = VelocityPrior(q.shape[-1])
    clock = time.perf_counter()
    fit_velocity_prior(probe, q, p, dt, 50, progress=False)
    steps = max(50, int(50 * seconds / (time.perf_counter() - clock)))
    torch.manual_seed(0)
    prior = VelocityPrior(q.shape[-1])
    fit_velocity_prior(prior, q, p, dt, steps, progress=False)
    return prior, steps


def report(name: str, model, arm: str, seeds: list[int]) -> None:
    for seed in seeds:
        test = hamcheck.data.simulate(
            arm, "sinusoidal", n=16, length=max(LENGTHS),
            seed=policy_test_seed(seed, "sinusoidal"), progress=False,
        )  # fmt: skip
        with torch.no_grad():
            q0, p0 = (torch.as_tensor(x[:, 0], dtype=torch.float32) for x in (test.q, test.p))
            learnt = model(q0, p0).double().numpy()
        own = (test.q[:, 1] - test.q[:, 0]) / test.dt
        rel = np.linalg.norm(learnt - own, axis=1) / np.linalg.norm(own, axis=1)
        cells = []
        for length in LENGTHS:
            ref = test.window(length)
            t = np.arange(length)[None, :, None] * test.dt
            row = []
            for v0 in (learnt, own):
                pred = Trajectories(ref.q[:, :1] + t * v0[:, None], ref.p, ref.tau, ref.dt)
                row.append(np.median(nmse(pred, ref)["q"]))
            cells.append(f"{row[0]:.3g} ({row[1]:.3g})")
        print(f"| {name} | {seed} | {np.median(rel):.3g} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="training HDF5 from `hamcheck simulate`")
    parser.add_argument("--seconds", type=float, default=90.0, help="training time per model")
    parser.add_argument("--seeds", default="10,11", help="eval --seeds values of the test sets")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    data = hamcheck.data.load(args.data)
    q, p = torch.as_tensor(data.q), torch.as_tensor(data.p)
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"{data.meta['arm']}, {args.seconds:g} s per model; NMSE_q of q0 + t·q̇0 (at the "
          "data's own q̇0 in brackets)\n")  # fmt: skip
    print("| model | seed | median rel. error of q̇0 | " + " | ".join(map(str, LENGTHS)) + " |")
    print("|---" * (3 + len(LENGTHS)) + "|")
    plain, steps = fit_plain(q, p, data.dt, args.seconds)
    report(f"plain MLP ({steps} steps)", plain, data.meta["arm"], seeds)
    product, steps = fit_product(q, p, data.dt, args.seconds)
    report(f"A(q)·p ({steps} steps)", product, data.meta["arm"], seeds)


if __name__ == "__main__":
    main()
