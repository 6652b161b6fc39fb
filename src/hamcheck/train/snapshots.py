"""Checkpoints saved along one training run (``hamcheck train dpf|transformer --save-at``).

One run of a recipe gives base models of graded quality: the same data, seed and schedule,
stopped at several steps. A snapshot is a whole checkpoint (weights, EMA, optimiser, record)
of the state after its step, written beside ``--out`` as ``<stem>.step<N><suffix>`` with its
loss CSV; it loads, samples and resumes like the final one. The learning-rate schedule is the
whole run's, so the snapshot at step N is not a run of N steps.
"""

from __future__ import annotations

from pathlib import Path

from hamcheck.errors import InputError


def parse_save_at(text: str | None, total: int) -> tuple[int, ...]:
    """The steps of ``--save-at``: a comma-separated list of steps (``500,2000``) or of
    percentages of the run's ``total`` steps (``1%,10%``), rounded to a step and at least 1.
    Each must come before the last step (the checkpoint at --out holds that one)."""
    if text is None or not text.strip():
        return ()
    steps = set()
    for item in text.split(","):
        item = item.strip()
        try:
            step = (
                max(1, round(float(item[:-1]) * total / 100)) if item.endswith("%") else int(item)
            )
        except (ValueError, OverflowError):  # 'abc', 'nan%', 'inf%'
            raise InputError(
                f"--save-at {text!r}: {item!r} is neither a step nor a percentage (500 or 10%)"
            ) from None
        if not 1 <= step < total:
            raise InputError(
                f"--save-at {text!r}: {item} is step {step}, outside 1 .. {total - 1} (the run "
                f"has {total} steps; the checkpoint at --out holds the last)"
            )
        steps.add(step)
    return tuple(sorted(steps))


def snapshot_path(out: str | Path, step: int) -> Path:
    """Where the snapshot of ``step`` goes: beside ``out``, ``dpf.pt`` -> ``dpf.step500.pt``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.step{step}{out.suffix}")


def check_snapshots(
    out: str | Path, steps: tuple[int, ...], *, overwrite: bool, resume: bool
) -> None:
    """Refuse to replace a snapshot that exists, unless ``overwrite``. A resumed run writes
    the snapshots after its checkpoint's step again: the same state, as the run resumes
    exactly, so ``resume`` lets them be."""
    if overwrite or resume:
        return
    for step in steps:
        path = snapshot_path(out, step)
        if path.exists():
            raise InputError(f"--save-at: {path} already exists; pass --overwrite to replace it")
