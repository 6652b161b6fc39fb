"""The one learning-rate schedule (hamcheck.train.schedule) gives, bit for bit, the rates the
HNN's and the diffusion models' own schedules gave before they were merged."""

import itertools
import math

import pytest

from hamcheck.train.schedule import warmup_cosine_lr


def old_hnn_cosine_lr(step, total, lr, min_lr):
    """train/hnn.py::cosine_lr as it was."""
    frac = min(step, total) / max(total, 1)
    return min_lr + 0.5 * (lr - min_lr) * (1.0 + math.cos(math.pi * frac))


def old_diffusion_lr_at(step, total, lr, warmup, min_lr):
    """train/diffusion_training.py::lr_at as it was."""
    if warmup > 0 and step < warmup:
        return lr * (step + 1) / warmup
    frac = (step - warmup) / max(total - warmup, 1)
    return min_lr + 0.5 * (lr - min_lr) * (1 + math.cos(math.pi * min(frac, 1.0)))


RATES = [(1e-3, 1e-6), (2e-3, 1e-6), (1e-4, 1e-6), (3e-4, 0.0), (1e-2, 1e-5), (0.1, 0.1)]
TOTALS = [1, 2, 3, 7, 20, 97, 1000, 6000, 12_345]


def _steps(total):
    """Every step of a short schedule; the ends, the middle and a spread of a long one; and
    steps past the end (a resumed run's schedule is laid over its own total)."""
    some = range(total + 3) if total <= 100 else range(0, total + 3, max(1, total // 211))
    return sorted({*some, 0, 1, total // 2, total - 2, total - 1, total, total + 1, 3 * total})


@pytest.mark.parametrize("lr,min_lr", RATES)
def test_without_warmup_it_is_the_hnn_schedule(lr, min_lr):
    for total in TOTALS:
        for step in _steps(total):
            new = warmup_cosine_lr(step, total, lr, min_lr)
            assert new == old_hnn_cosine_lr(step, total, lr, min_lr), (step, total)
    # The one point where the two old schedules disagreed: steps past the end of a 0-step
    # schedule (the HNN's stayed at lr, the diffusion's went to min_lr, as every schedule of
    # total >= 1 does). No training loop asks for it: the HNN's total is >= 1 when it runs a step.
    assert warmup_cosine_lr(0, 0, 1e-3, 1e-6) == old_hnn_cosine_lr(0, 0, 1e-3, 1e-6)


@pytest.mark.parametrize("lr,min_lr", RATES)
@pytest.mark.parametrize("warmup", [0, 1, 2, 5, 300, 1000])
def test_with_warmup_it_is_the_diffusion_schedule(lr, min_lr, warmup):
    for total in [*TOTALS, warmup, warmup + 1, max(warmup - 1, 0), 0]:
        for step in {*_steps(total), *range(warmup + 3)}:
            if step < 0:
                continue
            new = warmup_cosine_lr(step, total, lr, min_lr, warmup)
            assert new == old_diffusion_lr_at(step, total, lr, warmup, min_lr), (step, total)


def test_the_presets_schedules_are_unchanged():
    from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS
    from hamcheck.train.presets import HNN_PRESETS

    for preset in [*DPF_PRESETS.values(), *TRANSFORMER_PRESETS.values()]:
        t = preset.training
        steps = min(t.steps, 20_000)
        for step in {*range(0, steps, max(1, steps // 500)), *range(t.warmup + 2), steps - 1}:
            assert warmup_cosine_lr(step, t.steps, t.lr, t.min_lr, t.warmup) == (
                old_diffusion_lr_at(step, t.steps, t.lr, t.warmup, t.min_lr)
            )
    for preset in HNN_PRESETS.values():
        for total in (1, 50, 4321):
            for step in range(total):
                assert warmup_cosine_lr(step, total, preset.lr, preset.min_lr) == (
                    old_hnn_cosine_lr(step, total, preset.lr, preset.min_lr)
                )


def test_shape():
    lr, min_lr = 1e-3, 1e-6
    assert warmup_cosine_lr(0, 100, lr, min_lr, warmup=10) == lr / 10
    assert warmup_cosine_lr(9, 100, lr, min_lr, warmup=10) == lr
    assert warmup_cosine_lr(10, 100, lr, min_lr, warmup=10) == lr  # the cosine's start
    assert warmup_cosine_lr(0, 100, lr, min_lr) == lr
    assert warmup_cosine_lr(100, 100, lr, min_lr) == pytest.approx(min_lr, abs=1e-18)
    assert warmup_cosine_lr(10_000, 100, lr, min_lr) == warmup_cosine_lr(100, 100, lr, min_lr)
    rates = [warmup_cosine_lr(s, 100, lr, min_lr, warmup=10) for s in range(10, 101)]
    assert all(a >= b for a, b in itertools.pairwise(rates))
