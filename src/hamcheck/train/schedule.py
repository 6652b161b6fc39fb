"""The learning-rate schedule of every hamcheck training loop: an optional linear warmup, then
a cosine decay from ``lr`` to ``min_lr``.

The HNN (:mod:`hamcheck.train.hnn`) uses no warmup; the diffusion models
(:mod:`hamcheck.train.diffusion_training`) warm up over ``training.warmup`` steps. The rate is a
function of the step alone, which is what lets a resumed run continue bit for bit.
"""

from __future__ import annotations

import math


def warmup_cosine_lr(step: int, total: int, lr: float, min_lr: float, warmup: int = 0) -> float:
    """The learning rate of optimiser step ``step`` (0-based) of ``total``.

    Steps ``0 .. warmup - 1`` rise linearly to ``lr`` (step ``i`` gets ``lr * (i + 1) /
    warmup``); the next ``total - warmup`` steps follow half a cosine from ``lr`` down to
    ``min_lr``, which every later step keeps. ``warmup=0`` is the plain cosine schedule.
    """
    if warmup > 0 and step < warmup:
        return lr * (step + 1) / warmup
    span = max(total - warmup, 1)
    frac = min(step - warmup, span) / span
    return min_lr + 0.5 * (lr - min_lr) * (1 + math.cos(math.pi * frac))
