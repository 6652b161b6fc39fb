"""Fitting :class:`hamcheck.nn.velocity_prior.VelocityPrior` to training trajectories.

The targets are the data's own velocities: central differences (q_{t+1} - q_{t-1}) / 2Δt at
rows 1..T-2 of every trajectory (error O(Δt²), 1e-8 rad/s on the shipped sets), against the
momenta p_t recorded at those rows. No mass matrix of the arm is used. Minibatches of
``batch`` rows from every trajectory, AdamW with a cosine decay, a generator of its own: the
fit is a function of the data and the seed only.
"""

from __future__ import annotations

import sys

import torch
from tqdm import tqdm

from hamcheck.nn.velocity_prior import VelocityPrior
from hamcheck.train.schedule import warmup_cosine_lr

PRIOR_BATCH = 4096
PRIOR_LR = 1e-3


def finite_difference_pairs(
    q: torch.Tensor, p: torch.Tensor, dt: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(q, p, q̇) at rows 1..T-2 of trajectories q, p [N, T, d], flattened to [N·(T-2), d]."""
    if q.shape[1] < 3:
        raise ValueError("the velocity prior needs trajectories of at least 3 rows")
    qdot = (q[:, 2:].double() - q[:, :-2].double()) / (2 * dt)
    d = q.shape[-1]
    return (
        q[:, 1:-1].reshape(-1, d).float(),
        p[:, 1:-1].reshape(-1, d).float(),
        qdot.reshape(-1, d).float(),
    )


def fit_velocity_prior(
    prior: VelocityPrior,
    q: torch.Tensor,
    p: torch.Tensor,
    dt: float,
    steps: int,
    *,
    seed: int = 0,
    batch: int = PRIOR_BATCH,
    lr: float = PRIOR_LR,
    progress: bool = True,
) -> list[float]:
    """Fit ``prior`` to the velocities of trajectories q, p [N, T, d] at spacing ``dt`` for
    ``steps`` AdamW steps; returns the loss (mean squared error in units of std(q̇)) per step.
    The prior is left in eval mode with its parameters frozen."""
    qs, ps, vs = finite_difference_pairs(q, p, dt)
    prior.fit_scales(qs, ps, vs)
    prior.train().requires_grad_(True)
    optimizer = torch.optim.AdamW(prior.parameters(), lr=lr, weight_decay=0.0)
    gen = torch.Generator().manual_seed(seed * 7919 + 17)
    losses: list[float] = []
    bar = tqdm(range(steps), desc="fit velocity prior", unit="step", disable=not progress,
               file=sys.stderr)  # fmt: skip
    for step in bar:
        for group in optimizer.param_groups:
            group["lr"] = warmup_cosine_lr(step, steps, lr, lr * 0.01)
        rows = torch.randint(qs.shape[0], (min(batch, qs.shape[0]),), generator=gen)
        err = (prior(qs[rows], ps[rows]) - vs[rows]) / prior.v_std
        loss = err.pow(2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
        if step % 50 == 0:
            bar.set_postfix(loss=f"{losses[-1]:.2e}")
    prior.eval().requires_grad_(False)
    return losses


@torch.no_grad()
def relative_error(prior: VelocityPrior, q: torch.Tensor, p: torch.Tensor, dt: float) -> float:
    """Median over rows of |q̇_prior - q̇| / |q̇| on trajectories q, p [N, T, d]."""
    qs, ps, vs = finite_difference_pairs(q, p, dt)
    err = (prior(qs, ps) - vs).norm(dim=-1) / vs.norm(dim=-1).clamp(min=1e-12)
    return float(err.median())
